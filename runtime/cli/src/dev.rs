//! `drom dev`: a long-running session that keeps answering requests while its skills,
//! scripts and robots change on disk.
//!
//! One tokio task reads requests and answers each on a snapshot of the current
//! [`Generation`] (a request in flight finishes on the version it started with); another
//! collects file events, waits until the disk has been quiet for the debounce time, rebuilds
//! in a blocking task and swaps the new generation in. A folder that stops validating keeps
//! serving its last good version until it is fixed.

use std::collections::BTreeSet;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use drom_core::SceneFile;
use drom_dataset::drom_home;
use drom_language::{ConformalOptions, Encoder};
use drom_script::{Script, ScriptHost};
use drom_session::{
    DATA_SEED, FineTune, Generation, LazyPlanner, Pipeline, Progress, Route, rebuild, sibling,
    swap_in, untrained_skills,
};
use notify::{RecursiveMode, Watcher};
use serde_json::{Value, json};
use tokio::io::AsyncBufReadExt;
use tokio::sync::mpsc;

use crate::Cli;
use crate::language::{RouterArgs, args_json};
use crate::tasks::{LlmArgs, load_scene};

#[derive(clap::Args)]
pub struct DevArgs {
    /// Scene file: objects with poses, and the facts true at the start.
    #[arg(long, default_value = "scenes/lab.yaml", env = "DROM_SCENE")]
    scene: PathBuf,
    /// Folder of task scripts; an edited script is checked and rerun (dry run).
    #[arg(long, default_value = "scripts")]
    scripts: PathBuf,
    /// Quiet time after the last file event before one rebuild, so a burst of saves is one.
    #[arg(long, default_value_t = 200)]
    debounce_ms: u64,
    /// Watch nothing; rebuild on `:reload` only.
    #[arg(long)]
    no_watch: bool,
    /// Wall-time budget of a fine-tune started by `:train` or by a new skill.
    #[arg(long, default_value = "10m", value_parser = crate::diffusion::parse_duration)]
    train_budget: Duration,
    /// Do not fine-tune on its own when a skill the checkpoint does not know appears.
    #[arg(long)]
    no_train: bool,
    /// Peak learning rate of those fine-tunes (default: the checkpoint's own). Ten
    /// minutes at 2e-4 cost pick_cube 30 mm of goal error when a similar skill was added.
    #[arg(long, value_parser = crate::diffusion::parse_learning_rate)]
    train_learning_rate: Option<f64>,
    /// Fine-tune on datasets built without the simulator replay (as `drom augment --no-replay`).
    #[arg(long)]
    no_replay: bool,
    /// Run each request on this robot's driver (`panda`: the MuJoCo simulator, reset to
    /// the scene file before every request) instead of a dry run.
    #[arg(long)]
    robot: Option<String>,
    /// With `--robot`: record every request's run, or stream it to a viewer.
    #[command(flatten)]
    view: crate::view::ViewArgs,
    #[command(flatten)]
    llm: LlmArgs,
    #[command(flatten)]
    router: RouterArgs,
}

/// The checkpoint the session fine-tunes and reports on.
fn model_dir() -> PathBuf {
    drom_session::Home::from_env().default_model_dir()
}

struct Session {
    skills_dir: PathBuf,
    robots_dir: PathBuf,
    scripts_dir: PathBuf,
    scene: SceneFile,
    encoder: Arc<Encoder>,
    options: ConformalOptions,
    json: bool,
    current: RwLock<Arc<Generation>>,
    /// The LLM loads on the first request that needs it, then stays.
    planner: LazyPlanner,
    last_reload: Mutex<Option<Value>>,
    /// Serialises rebuilds: a `:reload` and a file event never rebuild at once.
    rebuilding: Mutex<()>,
    /// The fine-tune running or last run, shared with its thread.
    training: Arc<Mutex<Option<FineTune>>>,
    train_budget: Duration,
    train_learning_rate: Option<f64>,
    auto_train: bool,
    train_replay: bool,
    /// The robot requests run on, when the session has one.
    robot: Option<Mutex<Attached>>,
}

/// A robot a session drives, with the model its candidates come from.
struct Attached {
    id: String,
    /// `None` while an executor holds it.
    robot: Option<drom_host::robot::Robot>,
    /// The candidate source, with the checkpoint manifest's modification time and the
    /// generation it was loaded for: a swapped checkpoint or a reloaded skill is picked up
    /// on the next request.
    source: Option<(
        drom_host::executor::CandidateSource,
        std::time::SystemTime,
        u64,
    )>,
    /// The rerun recording every request's run goes to, when one was asked for.
    recorder: Option<Box<dyn drom_host::executor::Observer>>,
}

pub fn run(cli: &Cli, args: &DevArgs) -> anyhow::Result<ExitCode> {
    if !cli.skills.is_dir() {
        anyhow::bail!(
            "skills folder {} does not exist (pass --skills DIR or run from the project root)",
            cli.skills.display()
        );
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the session's runtime")?;
    runtime.block_on(session(cli, args))
}

async fn session(cli: &Cli, args: &DevArgs) -> anyhow::Result<ExitCode> {
    let home = drom_home();
    let encoder = Arc::new(Encoder::load(
        &drom_language::default_model_dir(&home),
        &burn::prelude::Device::flex(),
    )?);
    let scene = load_scene(&args.scene)?;
    let options = args.router.options();
    let started = Instant::now();
    let first = rebuild(
        None,
        &cli.skills,
        &cli.robots,
        &encoder,
        &options,
        &drom_session::Home::from_env(),
    )?;
    let robot = match &args.robot {
        Some(id) => {
            let spec = first
                .generation
                .registry
                .robots
                .get(id)
                .with_context(|| format!("no robot `{id}` in {}", cli.robots.display()))?;
            let recorder = args
                .view
                .open("drom dev", None, cli.json)?
                .map(|r| Box::new(r) as Box<dyn drom_host::executor::Observer>);
            Some(Mutex::new(Attached {
                id: id.clone(),
                robot: Some(drom_session::open_robot(spec)?),
                source: None,
                recorder,
            }))
        }
        None => None,
    };
    let session = Arc::new(Session {
        skills_dir: cli.skills.clone(),
        robots_dir: cli.robots.clone(),
        scripts_dir: args.scripts.clone(),
        scene,
        encoder,
        options,
        json: cli.json,
        current: RwLock::new(Arc::new(first.generation)),
        planner: LazyPlanner::new(args.llm.options()),
        last_reload: Mutex::new(None),
        rebuilding: Mutex::new(()),
        training: Arc::new(Mutex::new(None)),
        train_budget: args.train_budget,
        train_learning_rate: args.train_learning_rate,
        auto_train: !args.no_train,
        train_replay: !args.no_replay,
        robot,
    });
    {
        let generation = session.snapshot();
        let ready = json!({
            "event": "ready",
            "version": generation.version,
            "skills": generation.registry.skills.skills.len(),
            "errors": generation.errors,
            "elapsed_ms": ms(started.elapsed()),
            "watching": if args.no_watch { Vec::new() } else { watched(&session) },
        });
        session.emit(&ready, || {
            format!(
                "drom dev: {} skills loaded in {:.0} ms{}; type a request, or :help",
                generation.registry.skills.skills.len(),
                ms(started.elapsed()),
                if generation.errors.is_empty() {
                    String::new()
                } else {
                    format!(
                        " ({} folders with errors: :status)",
                        generation.errors.len()
                    )
                }
            )
        });
    }

    let (events_tx, events_rx) = mpsc::unbounded_channel::<PathBuf>();
    // The watcher lives as long as the session; dropping it stops the events.
    let _watcher = if args.no_watch {
        None
    } else {
        Some(watch(&session, events_tx.clone())?)
    };
    let (reload_tx, reload_rx) = mpsc::unbounded_channel::<&'static str>();
    let debounce = Duration::from_millis(args.debounce_ms);
    let watcher_task = tokio::spawn(changes(session.clone(), events_rx, reload_rx, debounce));

    // At a terminal, rustyline gives line editing and a history kept across sessions; a
    // pipe is read line by line.
    let interactive = std::io::stdin().is_terminal() && !cli.json;
    let (lines_tx, mut lines) = mpsc::unbounded_channel::<String>();
    // The prompt comes back once the answer is printed.
    let (answered_tx, answered_rx) = std::sync::mpsc::channel::<()>();
    if interactive {
        let history = home.join("dev_history.txt");
        std::thread::spawn(move || read_terminal(&lines_tx, &answered_rx, &history));
    } else {
        tokio::spawn(async move {
            let mut stdin = tokio::io::BufReader::new(tokio::io::stdin()).lines();
            while let Ok(Some(line)) = stdin.next_line().await {
                if lines_tx.send(line).is_err() {
                    break;
                }
            }
        });
    }
    while let Some(line) = lines.recv().await {
        let line = line.trim().to_string();
        if matches!(line.as_str(), ":quit" | ":q" | ":exit") {
            break;
        }
        if line == ":reload" {
            // Answered by the rebuild's own event.
            let _ = reload_tx.send("command");
        } else if !line.is_empty() {
            let worker = session.clone();
            let answer = tokio::task::spawn_blocking(move || worker.answer(&line)).await?;
            session.emit(&answer, || render(&answer));
        }
        let _ = answered_tx.send(());
    }
    drop(events_tx);
    drop(reload_tx);
    // A rebuild under way finishes (its event is printed) before the session ends.
    let _ = watcher_task.await;
    Ok(ExitCode::SUCCESS)
}

/// Reads lines at a terminal with editing and history until end of input or Ctrl-D.
fn read_terminal(
    lines: &mpsc::UnboundedSender<String>,
    answered: &std::sync::mpsc::Receiver<()>,
    history: &Path,
) {
    let Ok(mut editor) = rustyline::DefaultEditor::new() else {
        return;
    };
    let _ = editor.load_history(history);
    loop {
        match editor.readline("drom> ") {
            Ok(line) => {
                let _ = editor.add_history_entry(line.as_str());
                let _ = editor.save_history(history);
                let quit = matches!(line.trim(), ":quit" | ":q" | ":exit");
                if lines.send(line).is_err() || quit || answered.recv().is_err() {
                    return;
                }
            }
            // Ctrl-C clears the line, as in a shell; Ctrl-D ends the session.
            Err(rustyline::error::ReadlineError::Interrupted) => {}
            Err(_) => return,
        }
    }
}

fn watched(session: &Session) -> Vec<String> {
    [
        &session.skills_dir,
        &session.scripts_dir,
        &session.robots_dir,
    ]
    .into_iter()
    .filter(|d| d.is_dir())
    .map(|d| d.display().to_string())
    .collect()
}

fn watch(
    session: &Session,
    events: mpsc::UnboundedSender<PathBuf>,
) -> anyhow::Result<notify::RecommendedWatcher> {
    let mut watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
        if let Ok(event) = event
            && !matches!(event.kind, notify::EventKind::Access(_))
        {
            for path in event.paths {
                let _ = events.send(path);
            }
        }
    })
    .context("cannot start watching files")?;
    for dir in [
        &session.skills_dir,
        &session.scripts_dir,
        &session.robots_dir,
    ] {
        if dir.is_dir() {
            watcher
                .watch(dir, RecursiveMode::Recursive)
                .with_context(|| format!("cannot watch {}", dir.display()))?;
        }
    }
    Ok(watcher)
}

/// Collects file events until the disk is quiet for `debounce`, then acts once on the burst:
/// a rebuild when anything under skills/ or robots/ changed, a rerun of each changed script.
async fn changes(
    session: Arc<Session>,
    mut events: mpsc::UnboundedReceiver<PathBuf>,
    mut reloads: mpsc::UnboundedReceiver<&'static str>,
    debounce: Duration,
) {
    let mut pending: BTreeSet<PathBuf> = BTreeSet::new();
    let mut events_open = true;
    loop {
        let quiet = tokio::time::sleep(debounce);
        tokio::select! {
            event = events.recv(), if events_open => match event {
                Some(path) => {
                    pending.insert(path);
                    continue;
                }
                None => events_open = false,
            },
            reload = reloads.recv() => match reload {
                Some(trigger) => {
                    let worker = session.clone();
                    let event = tokio::task::spawn_blocking(move || worker.reload(trigger, &[])).await;
                    if let Ok(event) = event {
                        session.emit(&event, || render_event(&event));
                    }
                    continue;
                }
                None => {
                    if pending.is_empty() {
                        return;
                    }
                }
            },
            () = quiet, if !pending.is_empty() => {}
        }
        if pending.is_empty() {
            continue;
        }
        let burst: Vec<PathBuf> = std::mem::take(&mut pending).into_iter().collect();
        let (rebuild, scripts) = session.classify_paths(&burst);
        if !rebuild.is_empty() {
            let worker = session.clone();
            let event = tokio::task::spawn_blocking(move || worker.reload("watch", &rebuild)).await;
            if let Ok(event) = event {
                session.emit(&event, || render_event(&event));
            }
        }
        for script in scripts {
            let worker = session.clone();
            let event = tokio::task::spawn_blocking(move || worker.rerun(&script)).await;
            if let Ok(event) = event {
                session.emit(&event, || render_event(&event));
            }
        }
    }
}

impl Session {
    fn snapshot(&self) -> Arc<Generation> {
        self.current
            .read()
            .unwrap_or_else(|poison| poison.into_inner())
            .clone()
    }

    /// One JSON line with `--json`, else the text for people.
    fn emit(&self, value: &Value, text: impl FnOnce() -> String) {
        emit(self.json, value, text);
    }

    /// Starts fine-tuning the checkpoint on the skills it does not know, in a thread of
    /// its own; its end is reported as an event. The new skills' data with every other
    /// skill's (a replay of what the model knew), from the current weights.
    fn start_training(&self, generation: Arc<Generation>, trigger: &str) -> anyhow::Result<Value> {
        let model = model_dir();
        let untrained = untrained_skills(&generation.registry, &model).ok_or_else(|| {
            anyhow!(
                "no checkpoint in {} to learn from: train one with `drom train` first",
                model.display()
            )
        })?;
        let mut slot = self
            .training
            .lock()
            .unwrap_or_else(|poison| poison.into_inner());
        if let Some(running) = slot.as_ref().filter(|t| !t.finished) {
            return Err(anyhow!(
                "already learning {} (about {:.0} s left)",
                running.skills.join(", "),
                running.eta_s()
            ));
        }
        *slot = Some(FineTune::new(untrained.clone(), self.train_budget));
        drop(slot);
        let state = self.training.clone();
        let (json, budget, replay, learning_rate) = (
            self.json,
            self.train_budget,
            self.train_replay,
            self.train_learning_rate,
        );
        let skills = untrained.clone();
        std::thread::Builder::new()
            .name("drom-dev-train".into())
            .spawn(move || {
                let staging = sibling(&model, "next");
                let _ = std::fs::remove_dir_all(&staging);
                let job = drom_session::TrainJob {
                    dir: staging.clone(),
                    device: burn::prelude::Device::flex(),
                    config: None,
                    epochs: None,
                    time_budget: Some(budget),
                    resume: false,
                    seed: None,
                    data_seed: DATA_SEED,
                    replay,
                    init_from: Some(model.clone()),
                    learning_rate,
                    ema_decay: None,
                    known: drom_session::Known::Served,
                };
                let note = |text: &str| eprintln!("{text}");
                let events = drom_session::TrainEvents {
                    augmented: &|_| {},
                    note: &note,
                };
                let result = drom_session::run_training(
                    &drom_session::Home::from_env(),
                    &generation.registry,
                    &job,
                    &mut Progress(state.clone()),
                    &events,
                )
                .map_err(anyhow::Error::from)
                .and_then(|trained| {
                    let png = staging.join("loss.png");
                    crate::diffusion::draw_losses(&png, &trained.history)
                        .map_err(|e| anyhow!("cannot draw {}: {e}", png.display()))?;
                    swap_in(&staging, &model)?;
                    Ok(trained)
                });
                if let Some(training) = state
                    .lock()
                    .unwrap_or_else(|poison| poison.into_inner())
                    .as_mut()
                {
                    training.finished = true;
                }
                let event = match result {
                    Ok(trained) => json!({
                        "event": "trained",
                        "skills": skills,
                        "model": model.display().to_string(),
                        "steps": trained.manifest.steps,
                        "elapsed_s": trained.manifest.elapsed_s,
                        "val_loss": trained.manifest.final_val_loss,
                        "best_loss": trained.best_loss,
                    }),
                    Err(error) => json!({
                        "event": "training_failed",
                        "skills": skills,
                        "error": format!("{error:#}"),
                    }),
                };
                emit(json, &event, || render_event(&event));
            })
            .context("cannot start the training thread")?;
        Ok(json!({
            "event": "training",
            "trigger": trigger,
            "skills": untrained,
            "budget_s": budget.as_secs_f64(),
        }))
    }

    /// What a request calling `skills` should know about the model: those of them the
    /// checkpoint does not know, being learned (with the time left) or not.
    fn model_note(&self, generation: &Generation, skills: &[String]) -> Option<Value> {
        let untrained = untrained_skills(&generation.registry, &model_dir())?;
        let missing: Vec<&String> = skills.iter().filter(|s| untrained.contains(s)).collect();
        if missing.is_empty() {
            return None;
        }
        let training = self
            .training
            .lock()
            .unwrap_or_else(|poison| poison.into_inner())
            .clone();
        Some(match training.filter(|t| !t.finished) {
            Some(t) if missing.iter().all(|m| t.skills.contains(m)) => json!({
                "status": "being learned",
                "skills": missing,
                "eta_s": t.eta_s(),
            }),
            _ => json!({
                "status": "untrained",
                "skills": missing,
                "hint": ":train fine-tunes the checkpoint on them",
            }),
        })
    }

    /// Paths under skills/ or robots/ (the rebuild's cause) and changed `.rhai` scripts.
    fn classify_paths(&self, paths: &[PathBuf]) -> (Vec<String>, Vec<PathBuf>) {
        let absolute = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let (skills, robots, scripts) = (
            absolute(&self.skills_dir),
            absolute(&self.robots_dir),
            absolute(&self.scripts_dir),
        );
        let mut rebuild = Vec::new();
        let mut changed_scripts = Vec::new();
        for path in paths {
            // A deleted file cannot be canonicalised: its folder still can.
            let full = match (path.parent(), path.file_name()) {
                (Some(parent), Some(name)) if !path.exists() => absolute(parent).join(name),
                _ => absolute(path),
            };
            if full.starts_with(&skills) || full.starts_with(&robots) {
                rebuild.push(path.display().to_string());
            } else if full.starts_with(&scripts)
                && full.extension().is_some_and(|e| e == "rhai")
                && full.is_file()
            {
                changed_scripts.push(path.clone());
            }
        }
        (rebuild, changed_scripts)
    }

    /// Rebuilds from disk and swaps the result in; the event says what changed.
    fn reload(&self, trigger: &str, paths: &[String]) -> Value {
        let _serial = self
            .rebuilding
            .lock()
            .unwrap_or_else(|poison| poison.into_inner());
        let previous = self.snapshot();
        let result = rebuild(
            Some(&previous),
            &self.skills_dir,
            &self.robots_dir,
            &self.encoder,
            &self.options,
            &drom_session::Home::from_env(),
        );
        let event = match result {
            Ok(rebuilt) => {
                let swap_started = Instant::now();
                let generation = Arc::new(rebuilt.generation);
                *self
                    .current
                    .write()
                    .unwrap_or_else(|poison| poison.into_inner()) = generation.clone();
                let swap = swap_started.elapsed();
                let learn_new = self.auto_train
                    && (!rebuilt.added.is_empty() || !rebuilt.changed.is_empty())
                    && untrained_skills(&generation.registry, &model_dir()).is_some_and(|u| {
                        u.iter()
                            .any(|s| rebuilt.added.contains(s) || rebuilt.changed.contains(s))
                    });
                let training = if learn_new {
                    match self.start_training(generation.clone(), "reload") {
                        Ok(started) => started,
                        Err(error) => json!({"error": format!("{error:#}")}),
                    }
                } else {
                    Value::Null
                };
                json!({
                    "training": training,
                    "event": "reload",
                    "trigger": trigger,
                    "version": generation.version,
                    "paths": paths.len(),
                    "added": rebuilt.added,
                    "removed": rebuilt.removed,
                    "changed": rebuilt.changed,
                    "augmented": rebuilt.augmented,
                    "kept": generation.kept,
                    "errors": generation.errors,
                    "timings_ms": {
                        "parse": ms(rebuilt.parse),
                        "augment": ms(rebuilt.augment),
                        "calibrate": ms(rebuilt.calibrate),
                        "swap": ms(swap),
                    },
                })
            }
            // Nothing is swapped: the last generation keeps serving.
            Err(error) => json!({
                "event": "reload",
                "trigger": trigger,
                "version": previous.version,
                "failed": format!("{error:#}"),
            }),
        };
        *self
            .last_reload
            .lock()
            .unwrap_or_else(|poison| poison.into_inner()) = Some(event.clone());
        event
    }

    /// Checks a changed script against the current skills and dry-runs it.
    fn rerun(&self, path: &Path) -> Value {
        let generation = self.snapshot();
        let mut event = self.run_script(&generation, path);
        event["event"] = json!("script");
        event
    }

    fn run_script(&self, generation: &Generation, path: &Path) -> Value {
        let name = path.display().to_string();
        let source = match std::fs::read_to_string(path) {
            Ok(source) => source,
            Err(e) => {
                return json!({"script": name, "ok": false, "error": format!("cannot read {name}: {e}")});
            }
        };
        let (mut value, _) = self.check_and_dry_run(generation, &name, &source);
        value["script"] = json!(name);
        value
    }

    /// The report of checking and dry-running a script, and the host with the checked
    /// script when both passed (for a run on the robot).
    fn check_and_dry_run(
        &self,
        generation: &Generation,
        name: &str,
        source: &str,
    ) -> (Value, Option<(ScriptHost, Script)>) {
        let host = generation.registry.script_host(None);
        let script = match host.check(name, source, &self.scene.scene) {
            Ok(script) => script,
            Err(failed) => {
                let report = json!({
                    "version": generation.version,
                    "ok": false,
                    "error": failed.to_string(),
                    "lines": failed.0.iter().map(|e| e.line).collect::<Vec<_>>(),
                });
                return (report, None);
            }
        };
        let outcome = drom_session::dry_run(
            &host,
            &script,
            &self.scene.scene,
            generation.registry.home_pose(None),
            None,
        );
        let mut report = json!({
            "version": generation.version,
            "ok": outcome.ok,
            "calls": outcome.calls,
            "output": outcome.output,
        });
        if let Some(error) = &outcome.error {
            report["error"] = json!(error);
            report["lines"] = json!([outcome.line]);
        }
        let checked = outcome.ok.then_some((host, script));
        (report, checked)
    }

    /// A request or a `:command`, on the generation current when it arrives.
    fn answer(&self, line: &str) -> Value {
        let generation = self.snapshot();
        let result = match line.strip_prefix(':') {
            Some(command) => self.command(&generation, command),
            None => self.request(&generation, line),
        };
        result.unwrap_or_else(|error| {
            json!({"input": line, "version": generation.version, "ok": false, "error": format!("{error:#}")})
        })
    }

    fn command(&self, generation: &Generation, command: &str) -> anyhow::Result<Value> {
        let (name, rest) = command
            .split_once(char::is_whitespace)
            .map_or((command, ""), |(n, r)| (n, r.trim()));
        match name {
            "help" => Ok(json!({"command": "help", "text": HELP})),
            "skills" => {
                let world = generation.registry.world(&self.scene);
                let skills: Vec<Value> = generation
                    .registry
                    .skills
                    .skills
                    .iter()
                    .map(|s| {
                        let id = &s.spec.id.0;
                        json!({
                            "id": id,
                            "robot": s.spec.robot,
                            "description": s.spec.description,
                            "routable": generation.language.router.skills.iter().any(|r| &r.id == id),
                            "plannable": world.skill(id).is_some(),
                            "kept": generation.kept.get(id),
                        })
                    })
                    .collect();
                Ok(json!({"command": "skills", "version": generation.version, "skills": skills}))
            }
            "status" => {
                let planner = self.planner.describe();
                let model = model_dir();
                let stale_model = untrained_skills(&generation.registry, &model);
                let training = self
                    .training
                    .lock()
                    .map(|t| t.as_ref().map(|t| json!(t.report())))
                    .unwrap_or(None);
                let last_reload = self.last_reload.lock().map(|r| r.clone()).unwrap_or(None);
                Ok(json!({
                    "command": "status",
                    "version": generation.version,
                    "skills": generation.registry.skills.skills.len(),
                    "robots": generation.registry.robots.robots.iter().map(|r| r.id.clone()).collect::<Vec<_>>(),
                    "errors": generation.errors,
                    "kept": generation.kept,
                    "planner": planner,
                    "model": model.display().to_string(),
                    // Skills the checkpoint was not trained on as they are now.
                    "untrained": stale_model,
                    "training": training,
                    "last_reload": last_reload,
                }))
            }
            "run" => {
                if rest.is_empty() {
                    return Err(anyhow!(":run needs a script path"));
                }
                let mut value = self.run_script(generation, Path::new(rest));
                value["command"] = json!("run");
                Ok(value)
            }
            "train" => {
                let mut started = self.start_training(self.snapshot(), "command")?;
                started["command"] = json!("train");
                Ok(started)
            }
            _ => Err(anyhow!("unknown command `:{name}` (:help lists them)")),
        }
    }

    fn request(&self, generation: &Generation, text: &str) -> anyhow::Result<Value> {
        let started = Instant::now();
        let pipeline = Pipeline {
            registry: &generation.registry,
            language: &generation.language,
            planner: &self.planner,
        };
        let world = generation.registry.world(&self.scene);
        let scripted = pipeline.script_for(text, &world)?;
        let mut answer = json!({
            "request": text,
            "version": generation.version,
            "set": scripted.set,
            "args": args_json(&scripted.args),
            "plan": scripted.plan,
        });
        match &scripted.route {
            Route::Skill { step } => {
                answer["route"] = json!("skill");
                answer["skill"] = json!(step.action);
            }
            Route::Planner { why } => {
                answer["route"] = json!("planner");
                answer["why"] = json!(why);
                answer["deferred"] = json!(crate::tasks::route_text(&scripted));
            }
        }
        if let Some(planner) = &scripted.planner {
            answer["planner"] = json!(planner);
        }
        let Some(script) = scripted.script else {
            if let Some(refusal) = &scripted.refusal {
                answer["refused"] = json!(refusal.reason);
            }
            answer["ok"] = json!(false);
            answer["elapsed_ms"] = json!(ms(started.elapsed()));
            return Ok(answer);
        };
        let (outcome, checked) = self.check_and_dry_run(generation, "request", &script);
        answer["script"] = json!(script);
        for key in ["ok", "calls", "error", "output"] {
            if let Some(v) = outcome.get(key) {
                answer[key] = v.clone();
            }
        }
        let called: Vec<String> = outcome["calls"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|c| c["call"].as_str())
            .map(|c| c.split('(').next().unwrap_or(c).trim().to_string())
            .collect();
        let note = self.model_note(generation, &called);
        // A skill the model does not know yet gets "being learned", not a bad trajectory.
        if let Some(attached) = &self.robot
            && note.is_none()
            && let Some((host, checked)) = checked
        {
            let executed = self.run_on_robot(generation, attached, &host, &checked)?;
            for key in ["robot", "ok", "calls", "error"] {
                answer[key] = executed[key].clone();
            }
        }
        if let Some(note) = note {
            answer["model"] = note;
        }
        answer["elapsed_ms"] = json!(ms(started.elapsed()));
        Ok(answer)
    }
}

impl Session {
    /// Runs a checked request script on the attached robot, the simulator reset to the
    /// session's scene first, every call judged by its skill's `success.rhai` there.
    fn run_on_robot(
        &self,
        generation: &Generation,
        attached: &Mutex<Attached>,
        host: &ScriptHost,
        checked: &Script,
    ) -> anyhow::Result<Value> {
        let mut attached = attached.lock().unwrap_or_else(|poison| poison.into_inner());
        let stamp = std::fs::metadata(model_dir().join("manifest.json"))
            .and_then(|m| m.modified())
            .context("running on a robot needs a trained diffusion model (`drom train`)")?;
        let source = match attached.source.take() {
            Some((source, loaded_at, version))
                if loaded_at == stamp && version == generation.version =>
            {
                source
            }
            _ => {
                // The generation's skills and robots, as requests see them (a folder that
                // broke serves its last good version here too).
                let loaded = generation.registry.loaded();
                let ready = crate::diffusion::ready_from(
                    loaded,
                    &model_dir(),
                    burn::prelude::Device::flex(),
                    self.encoder.clone(),
                    false,
                )
                .context("running on a robot needs a trained diffusion model (`drom train`)")?;
                ready.candidate_source(10)
            }
        };
        let robot = attached
            .robot
            .take()
            .ok_or_else(|| anyhow!("the robot was lost by an earlier request"))?;
        let run = match drom_session::run_on_robot(
            host,
            checked,
            generation.registry.skills.skills.clone(),
            robot,
            source,
            drom_session::RobotRunOptions {
                scene: Some(self.scene.clone()),
                frames: None,
                observer: attached.recorder.take(),
            },
        ) {
            Ok(run) => run,
            Err(failed) => {
                let failed = *failed;
                attached.recorder = failed.observer;
                if let Some((robot, source)) = failed.kept {
                    attached.robot = Some(robot);
                    attached.source = Some((source, stamp, generation.version));
                }
                return Err(failed.error.into());
            }
        };
        attached.recorder = run.observer;
        attached.robot = Some(run.robot);
        attached.source = Some((run.source, stamp, generation.version));
        Ok(json!({
            "robot": attached.id,
            "ok": run.outcome.ok,
            "calls": run.outcome.calls,
            "error": run.outcome.error,
        }))
    }
}

fn ms(d: Duration) -> f64 {
    (d.as_secs_f64() * 1e4).round() / 10.0
}

const HELP: &str = "\
Type a request in plain words: it is routed (one skill, or the planner), compiled to a
script, checked and dry-run. Commands:
  :skills        the skills being served (routable, plannable, kept at a last good version)
  :status        version, folders with errors, the planner, skills the model is not trained
                 on, the training under way
  :reload        rebuild from disk now (the watcher does this on every save)
  :run SCRIPT    check and dry-run a rhai script
  :train         fine-tune the checkpoint on the skills it does not know, in the background
                 (a new skill starts this by itself unless --no-train); requests calling
                 them say \"being learned\" with the time left until the checkpoint is swapped
  :help          this text
  :quit          end the session";

/// One JSON line with `--json`, else the text for people; from any thread.
fn emit(json: bool, value: &Value, text: impl FnOnce() -> String) {
    let mut out = std::io::stdout().lock();
    let _ = if json {
        writeln!(out, "{value}")
    } else {
        writeln!(out, "{}", text())
    };
    let _ = out.flush();
}

fn render_training(training: &Value) -> String {
    if let Some(error) = training["error"].as_str() {
        return format!("not learning the new skills: {error}");
    }
    format!(
        "learning {} in the background (fine-tuning the checkpoint, {:.0} s budget)",
        render_list(&training["skills"]),
        training["budget_s"].as_f64().unwrap_or(0.0)
    )
}

fn render_list(items: &Value) -> String {
    items
        .as_array()
        .map(|a| {
            a.iter()
                .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default()
}

fn render(answer: &Value) -> String {
    let mut out = String::new();
    if let Some(text) = answer["text"].as_str() {
        return text.to_string();
    }
    match answer["command"].as_str() {
        Some("skills") => {
            for s in answer["skills"].as_array().into_iter().flatten() {
                out.push_str(&format!(
                    "{:<16} {:<8} {}{}\n",
                    s["id"].as_str().unwrap_or(""),
                    s["robot"].as_str().unwrap_or(""),
                    s["description"].as_str().unwrap_or(""),
                    s["kept"]
                        .as_str()
                        .map(|e| format!("\n    (serving its last good version: {e})"))
                        .unwrap_or_default()
                ));
            }
            return out.trim_end().to_string();
        }
        Some("status") => {
            return serde_json::to_string_pretty(answer).unwrap_or_default();
        }
        _ => {}
    }
    if let Some(route) = answer["route"].as_str() {
        match route {
            "skill" => out.push_str(&format!(
                "route: skill `{}`\n",
                answer["skill"].as_str().unwrap_or("")
            )),
            _ => out.push_str(&format!(
                "route: planner (prediction set {{{}}}){}\n",
                render_list(&answer["set"]),
                answer["unmet"]
                    .as_str()
                    .map(|u| format!(": {u}"))
                    .unwrap_or_default()
            )),
        }
    }
    if let Some(script) = answer["script"].as_str() {
        out.push_str(script);
    }
    if let Some(reason) = answer["refused"].as_str() {
        out.push_str(&format!("refused: {reason}\n"));
    }
    for call in answer["calls"].as_array().into_iter().flatten() {
        out.push_str(&format!(
            "step {} (line {}): {}  {}\n",
            call["step"],
            call["line"],
            call["call"].as_str().unwrap_or(""),
            call["detail"].as_str().unwrap_or("")
        ));
    }
    match answer["model"]["status"].as_str() {
        Some("being learned") => out.push_str(&format!(
            "model: {} is being learned (about {:.0} s left); no trajectory until then\n",
            render_list(&answer["model"]["skills"]),
            answer["model"]["eta_s"].as_f64().unwrap_or(0.0)
        )),
        Some(_) => out.push_str(&format!(
            "model: the checkpoint does not know {} yet (:train)\n",
            render_list(&answer["model"]["skills"])
        )),
        None => {}
    }
    if answer["command"] == json!("train") {
        out.push_str(&render_training(answer));
        out.push('\n');
    }
    if let Some(error) = answer["error"].as_str() {
        out.push_str(&format!("error: {error}\n"));
    } else if answer["ok"] == json!(true) {
        out.push_str(&format!(
            "ok (dry run, version {}, {} ms)\n",
            answer["version"], answer["elapsed_ms"]
        ));
    }
    out.trim_end().to_string()
}

fn render_event(event: &Value) -> String {
    match event["event"].as_str() {
        Some("reload") => {
            if let Some(failed) = event["failed"].as_str() {
                return format!(
                    "reload failed, still serving version {}: {failed}",
                    event["version"]
                );
            }
            let mut out = format!(
                "reloaded → version {} (parse {} ms, augment {} ms, calibrate {} ms, swap {} ms)",
                event["version"],
                event["timings_ms"]["parse"],
                event["timings_ms"]["augment"],
                event["timings_ms"]["calibrate"],
                event["timings_ms"]["swap"]
            );
            for key in ["added", "removed", "changed", "augmented"] {
                let list = render_list(&event[key]);
                if !list.is_empty() {
                    out.push_str(&format!("\n  {key}: {list}"));
                }
            }
            for error in event["errors"].as_array().into_iter().flatten() {
                out.push_str(&format!("\n  error: {}", error.as_str().unwrap_or("")));
            }
            if !event["training"].is_null() {
                out.push_str(&format!("\n  {}", render_training(&event["training"])));
            }
            if let Some(kept) = event["kept"].as_object() {
                for id in kept.keys() {
                    out.push_str(&format!("\n  `{id}` keeps serving its last good version"));
                }
            }
            out
        }
        Some("trained") => format!(
            "learned {}: {} steps in {:.0} s (validation loss {}); the checkpoint is swapped in",
            render_list(&event["skills"]),
            event["steps"],
            event["elapsed_s"].as_f64().unwrap_or(0.0),
            event["val_loss"]
        ),
        Some("training_failed") => format!(
            "learning {} failed: {}",
            render_list(&event["skills"]),
            event["error"].as_str().unwrap_or("")
        ),
        Some("script") => match event["error"].as_str() {
            Some(error) => format!(
                "{} changed: {error}",
                event["script"].as_str().unwrap_or("")
            ),
            None => format!(
                "{} changed: rerun, {} skill calls ok (dry run)",
                event["script"].as_str().unwrap_or(""),
                event["calls"].as_array().map_or(0, Vec::len)
            ),
        },
        _ => event.to_string(),
    }
}
