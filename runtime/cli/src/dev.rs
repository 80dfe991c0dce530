//! `drom dev`: a long-running session that keeps answering requests while its skills,
//! scripts and robots change on disk.
//!
//! One tokio task reads requests and answers each on a snapshot of the current
//! [`Generation`] (a request in flight finishes on the version it started with); another
//! collects file events, waits until the disk has been quiet for the debounce time, rebuilds
//! in a blocking task and swaps the new generation in. A folder that stops validating keeps
//! serving its last good version until it is fixed.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use drom_core::SceneFile;
use drom_core::plan::{PlanItem, PlanStep};
use drom_core::robot::load_robots;
use drom_core::skill::load_skills;
use drom_dataset::{BuildOptions, Cache, SkillOutcome, build, drom_home};
use drom_language::{Argument, ConformalOptions, Decision as Route, Encoder, router_for};
use drom_planner::compile::{Body, Header, to_script};
use drom_planner::{Decision, Planner};
use drom_script::DryRun;
use notify::{RecursiveMode, Watcher};
use serde_json::{Value, json};
use tokio::io::AsyncBufReadExt;
use tokio::sync::mpsc;

use crate::Cli;
use crate::language::{RouterArgs, args_json, classify_with};
use crate::load::Loaded;
use crate::tasks::{
    LanguageGuide, LlmArgs, home_pose, load_scene, now_utc, planner, script_host, script_of, world,
};

/// The augmentation seed of `drom augment` and `drom train`, so the session shares their cache.
const DATA_SEED: u64 = 7;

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
    #[command(flatten)]
    llm: LlmArgs,
    #[command(flatten)]
    router: RouterArgs,
}

/// Everything a request is answered with, rebuilt as a whole on every change.
struct Generation {
    version: u64,
    loaded: Loaded,
    guide: LanguageGuide,
    /// Skills served at their last good version, with what is wrong with the folder now.
    kept: BTreeMap<String, String>,
    /// Every folder that does not load now, as `path:line: field: what`.
    errors: Vec<String>,
}

/// What a rebuild changed, and how long each part took.
struct Rebuilt {
    generation: Generation,
    added: Vec<String>,
    removed: Vec<String>,
    changed: Vec<String>,
    augmented: Vec<String>,
    parse: Duration,
    augment: Duration,
    calibrate: Duration,
}

struct Session {
    skills_dir: PathBuf,
    robots_dir: PathBuf,
    scripts_dir: PathBuf,
    scene: SceneFile,
    objects: Vec<String>,
    encoder: Arc<Encoder>,
    options: ConformalOptions,
    llm: LlmArgs,
    json: bool,
    current: RwLock<Arc<Generation>>,
    /// The LLM loads on the first request that needs it, then stays.
    planner: Mutex<Option<Planner>>,
    last_reload: Mutex<Option<Value>>,
    /// Serialises rebuilds: a `:reload` and a file event never rebuild at once.
    rebuilding: Mutex<()>,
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
    let objects = scene.scene.objects.iter().map(|o| o.id.0.clone()).collect();
    let options = args.router.options();
    let started = Instant::now();
    let first = rebuild(None, &cli.skills, &cli.robots, &encoder, &options, &home)?;
    let session = Arc::new(Session {
        skills_dir: cli.skills.clone(),
        robots_dir: cli.robots.clone(),
        scripts_dir: args.scripts.clone(),
        scene,
        objects,
        encoder,
        options,
        llm: args.llm.clone(),
        json: cli.json,
        current: RwLock::new(Arc::new(first.generation)),
        planner: Mutex::new(None),
        last_reload: Mutex::new(None),
        rebuilding: Mutex::new(()),
    });
    {
        let generation = session.snapshot();
        let ready = json!({
            "event": "ready",
            "version": generation.version,
            "skills": generation.loaded.skills.skills.len(),
            "errors": generation.errors,
            "elapsed_ms": ms(started.elapsed()),
            "watching": if args.no_watch { Vec::new() } else { watched(&session) },
        });
        session.emit(&ready, || {
            format!(
                "drom dev: {} skills loaded in {:.0} ms{}; type a request, or :help",
                generation.loaded.skills.skills.len(),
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
        let mut out = std::io::stdout().lock();
        let _ = if self.json {
            writeln!(out, "{value}")
        } else {
            writeln!(out, "{}", text())
        };
        let _ = out.flush();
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
            &drom_home(),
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
                json!({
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
        let mut value = self.check_and_dry_run(generation, &name, &source);
        value["script"] = json!(name);
        value
    }

    fn check_and_dry_run(&self, generation: &Generation, name: &str, source: &str) -> Value {
        let host = script_host(&generation.loaded);
        let script = match host.check(name, source, &self.scene.scene) {
            Ok(script) => script,
            Err(failed) => {
                return json!({
                    "version": generation.version,
                    "ok": false,
                    "error": failed.to_string(),
                    "lines": failed.0.iter().map(|e| e.line).collect::<Vec<_>>(),
                });
            }
        };
        let dry_run = DryRun::new(self.scene.scene.clone(), home_pose(&generation.loaded));
        let (_, result) = host.run(&script, dry_run);
        match result {
            Ok(report) => json!({
                "version": generation.version,
                "ok": true,
                "calls": report.calls.iter().map(|(c, o)| json!({"step": c.step, "line": c.line, "call": c.display(), "success": o.success, "detail": o.detail})).collect::<Vec<_>>(),
                "output": report.output,
            }),
            Err(error) => json!({
                "version": generation.version,
                "ok": false,
                "error": error.to_string(),
                "lines": [error.line],
            }),
        }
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
                let world = world(&generation.loaded, &self.scene);
                let skills: Vec<Value> = generation
                    .loaded
                    .skills
                    .skills
                    .iter()
                    .map(|s| {
                        let id = &s.spec.id.0;
                        json!({
                            "id": id,
                            "robot": s.spec.robot,
                            "description": s.spec.description,
                            "routable": generation.guide.router.skills.iter().any(|r| &r.id == id),
                            "plannable": world.skill(id).is_some(),
                            "kept": generation.kept.get(id),
                        })
                    })
                    .collect();
                Ok(json!({"command": "skills", "version": generation.version, "skills": skills}))
            }
            "status" => {
                let planner = self
                    .planner
                    .lock()
                    .map(|p| p.as_ref().map(Planner::describe))
                    .unwrap_or(None);
                let model = drom_home().join("models").join("diffusion").join("default");
                let stale_model =
                    drom_diffusion::checkpoint::read_manifest(&model)
                        .ok()
                        .map(|manifest| {
                            generation
                                .loaded
                                .skills
                                .skills
                                .iter()
                                .filter(|s| {
                                    !manifest.skills.iter().any(|m| {
                                        m.id == s.spec.id.0 && m.folder_hash == s.content_hash
                                    })
                                })
                                .map(|s| s.spec.id.0.clone())
                                .collect::<Vec<_>>()
                        });
                let last_reload = self.last_reload.lock().map(|r| r.clone()).unwrap_or(None);
                Ok(json!({
                    "command": "status",
                    "version": generation.version,
                    "skills": generation.loaded.skills.skills.len(),
                    "robots": generation.loaded.robots.robots.iter().map(|r| r.id.clone()).collect::<Vec<_>>(),
                    "errors": generation.errors,
                    "kept": generation.kept,
                    "planner": planner,
                    "model": model.display().to_string(),
                    // Skills the checkpoint was not trained on as they are now.
                    "untrained": stale_model,
                    "training": Value::Null,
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
            "train" => Err(anyhow!(
                "training inside the session is not built yet: run `drom train` in another terminal; \
                 :status lists the skills the checkpoint does not know"
            )),
            _ => Err(anyhow!("unknown command `:{name}` (:help lists them)")),
        }
    }

    fn request(&self, generation: &Generation, text: &str) -> anyhow::Result<Value> {
        let started = Instant::now();
        let classified = classify_with(
            &generation.loaded.skills,
            &self.encoder,
            &generation.guide.router,
            &self.objects,
            text,
        )?;
        let mut answer = json!({
            "request": text,
            "version": generation.version,
            "set": classified.routing.set,
            "args": args_json(&classified.args),
        });
        let world = world(&generation.loaded, &self.scene);
        let mut script = None;
        if let Route::Skill { skill } = &classified.routing.decision {
            answer["route"] = json!("skill");
            answer["skill"] = json!(skill);
            let mut call_args = Vec::new();
            for (name, argument) in &classified.args {
                match argument {
                    Argument::Found(id) => call_args.push(id.clone()),
                    Argument::Missing => {
                        answer["ok"] = json!(false);
                        answer["error"] = json!(format!(
                            "`{skill}` needs its {name}, and the request names none of: {}",
                            self.objects.join(", ")
                        ));
                        return Ok(answer);
                    }
                    Argument::Ambiguous(ids) => {
                        answer["ok"] = json!(false);
                        answer["error"] = json!(format!(
                            "`{skill}`'s {name} is ambiguous: the request names {}",
                            ids.join(" and ")
                        ));
                        return Ok(answer);
                    }
                }
            }
            let step = PlanStep {
                action: skill.clone(),
                object: call_args.first().cloned(),
            };
            match drom_planner::semantics::check(&world, std::slice::from_ref(&step)) {
                Ok(_) => {
                    let header = Header {
                        request: text.to_string(),
                        planner: "router (all-MiniLM-L6-v2 + clustered conformal prediction)"
                            .to_string(),
                        thinking: None,
                        planned_at: now_utc(),
                    };
                    script = Some(to_script(&header, &Body::Items(&[PlanItem::Step(step)])));
                }
                Err(unmet) => answer["unmet"] = json!(unmet.to_string()),
            }
        }
        if script.is_none() {
            answer["route"] = json!("planner");
            let mut planner = self
                .planner
                .lock()
                .unwrap_or_else(|poison| poison.into_inner());
            if planner.is_none() {
                *planner = Some(self::planner(&self.llm)?);
            }
            let planner = planner
                .as_ref()
                .ok_or_else(|| anyhow!("the planner did not load"))?;
            let planned = planner.plan(text, &world, Some(&generation.guide))?;
            answer["planner"] = json!(planned.backend);
            match script_of(&planned, text) {
                Some(compiled) => script = Some(compiled),
                None => {
                    if let Decision::Refusal { reason, .. } = &planned.decision {
                        answer["refused"] = json!(reason);
                    }
                    answer["ok"] = json!(false);
                    answer["elapsed_ms"] = json!(ms(started.elapsed()));
                    return Ok(answer);
                }
            }
        }
        let script = script.unwrap_or_default();
        let outcome = self.check_and_dry_run(generation, "request", &script);
        answer["script"] = json!(script);
        for key in ["ok", "calls", "error", "output"] {
            if let Some(v) = outcome.get(key) {
                answer[key] = v.clone();
            }
        }
        answer["elapsed_ms"] = json!(ms(started.elapsed()));
        Ok(answer)
    }
}

/// Loads everything from disk; with a `previous` generation, a folder that no longer loads
/// keeps its last good skill, and only new or changed skills are augmented.
fn rebuild(
    previous: Option<&Generation>,
    skills_dir: &Path,
    robots_dir: &Path,
    encoder: &Arc<Encoder>,
    options: &ConformalOptions,
    home: &Path,
) -> anyhow::Result<Rebuilt> {
    let parse_started = Instant::now();
    let mut robots = load_robots(robots_dir);
    let mut errors: Vec<String> = robots.errors.iter().map(ToString::to_string).collect();
    if let Some(previous) = previous {
        // A robot.yaml that broke keeps its last good description, like a skill.
        for old in &previous.loaded.robots.robots {
            if robots.get(&old.id).is_none()
                && robots_dir.join(&old.id).join("robot.yaml").is_file()
            {
                robots.robots.push(old.clone());
            }
        }
    }
    let mut skills = load_skills(skills_dir, &robots);
    let mut kept = BTreeMap::new();
    for failed in &skills.errors {
        errors.push(failed.error.to_string());
    }
    if let Some(previous) = previous {
        let broken: Vec<(PathBuf, String)> = skills
            .errors
            .iter()
            .map(|f| (f.folder.clone(), f.error.to_string()))
            .collect();
        for (folder, error) in broken {
            if let Some(old) = previous
                .loaded
                .skills
                .skills
                .iter()
                .find(|s| s.folder == folder)
                && skills.get(&old.spec.id.0).is_none()
            {
                kept.insert(old.spec.id.0.clone(), error);
                skills.skills.push(old.clone());
            }
        }
        skills.skills.sort_by(|a, b| a.spec.id.cmp(&b.spec.id));
    }
    let parse = parse_started.elapsed();

    let old: BTreeMap<&str, &str> = previous
        .map(|p| {
            p.loaded
                .skills
                .skills
                .iter()
                .map(|s| (s.spec.id.0.as_str(), s.content_hash.as_str()))
                .collect()
        })
        .unwrap_or_default();
    let new: BTreeMap<&str, &str> = skills
        .skills
        .iter()
        .map(|s| (s.spec.id.0.as_str(), s.content_hash.as_str()))
        .collect();
    let added: Vec<String> = if previous.is_some() {
        new.keys()
            .filter(|id| !old.contains_key(*id))
            .map(|id| id.to_string())
            .collect()
    } else {
        Vec::new()
    };
    let removed: Vec<String> = old
        .keys()
        .filter(|id| !new.contains_key(*id))
        .map(|id| id.to_string())
        .collect();
    let changed: Vec<String> = new
        .iter()
        .filter(|(id, hash)| old.get(*id).is_some_and(|h| h != *hash))
        .map(|(id, _)| id.to_string())
        .collect();

    let augment_started = Instant::now();
    let mut augmented = Vec::new();
    if previous.is_none() || !added.is_empty() || !changed.is_empty() || !removed.is_empty() {
        let report = build(
            &skills,
            &robots,
            &Cache::new(home),
            &BuildOptions {
                seed: DATA_SEED,
                horizon: drom_core::DEFAULT_HORIZON,
                only: Vec::new(),
            },
            &|_| {},
        );
        for skill in report.skills {
            match skill.outcome {
                SkillOutcome::Generated => augmented.push(skill.skill),
                SkillOutcome::Failed(error) => errors.push(format!("{}: {error}", skill.skill)),
                SkillOutcome::Cached | SkillOutcome::Missing => {}
            }
        }
    }
    let augment = augment_started.elapsed();

    let calibrate_started = Instant::now();
    let router = router_for(&skills.skills, encoder, home, options)
        .context("cannot calibrate the router")?;
    let calibrate = calibrate_started.elapsed();
    Ok(Rebuilt {
        generation: Generation {
            version: previous.map_or(1, |p| p.version + 1),
            loaded: Loaded { robots, skills },
            guide: LanguageGuide::new(encoder.clone(), router),
            kept,
            errors,
        },
        added,
        removed,
        changed,
        augmented,
        parse,
        augment,
        calibrate,
    })
}

fn ms(d: Duration) -> f64 {
    (d.as_secs_f64() * 1e4).round() / 10.0
}

const HELP: &str = "\
Type a request in plain words: it is routed (one skill, or the planner), compiled to a
script, checked and dry-run. Commands:
  :skills        the skills being served (routable, plannable, kept at a last good version)
  :status        version, folders with errors, the planner, skills the model is not trained on
  :reload        rebuild from disk now (the watcher does this on every save)
  :run SCRIPT    check and dry-run a rhai script
  :train         (not built yet: run `drom train`)
  :help          this text
  :quit          end the session";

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
            if let Some(kept) = event["kept"].as_object() {
                for id in kept.keys() {
                    out.push_str(&format!("\n  `{id}` keeps serving its last good version"));
                }
            }
            out
        }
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
