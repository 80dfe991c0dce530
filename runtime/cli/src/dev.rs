//! `drom dev`: the terminal and the file watcher of a [`drom_session::Session`].
//!
//! One tokio task reads requests and has the session answer each on a snapshot of its
//! current generation (a request in flight finishes on the version it started with);
//! another collects file events, waits until the disk has been quiet for the debounce
//! time and hands the burst to the session, which rebuilds and swaps the new generation
//! in. What the session says is rendered here: one JSON line with `--json`, text else.

use std::collections::BTreeSet;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use drom_language::Encoder;
use drom_session::{
    Answer, Command, Event, EventSink, FineTuneConfig, Home, ModelNote, Reload, RobotAttachment,
    ScriptReport, Session, SessionConfig, TrainingStart, TrainingStarted,
};
use notify::{RecursiveMode, Watcher};
use tokio::io::AsyncBufReadExt;
use tokio::sync::mpsc;

use crate::Cli;
use crate::language::RouterArgs;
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

/// Prints what the session says on its own, draws fine-tunes' loss curves.
struct Printer {
    json: bool,
}

impl EventSink for Printer {
    fn event(&self, event: &Event) {
        emit(self.json, event, || render_event(event));
    }

    fn loss_curve(
        &self,
        dir: &Path,
        history: &[drom_diffusion::EpochRecord],
    ) -> Result<(), String> {
        crate::diffusion::draw_losses(&dir.join("loss.png"), history)
    }

    fn note(&self, text: &str) {
        eprintln!("{text}");
    }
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
    let home = Home::from_env();
    let encoder = Arc::new(Encoder::load(
        &home.minilm_dir(),
        &burn::prelude::Device::flex(),
    )?);
    let config = SessionConfig {
        skills_dir: cli.skills.clone(),
        robots_dir: cli.robots.clone(),
        scripts_dir: args.scripts.clone(),
        scene: load_scene(&args.scene)?,
        home: home.clone(),
        router: args.router.options(),
        planner: args.llm.options(),
        fine_tune: FineTuneConfig {
            budget: args.train_budget,
            learning_rate: args.train_learning_rate,
            automatic: !args.no_train,
            replay: !args.no_replay,
        },
    };
    let robot = match &args.robot {
        Some(id) => Some(RobotAttachment {
            id: id.clone(),
            recorder: args
                .view
                .open("drom dev", None, cli.json)?
                .map(|r| Box::new(r) as Box<dyn drom_host::executor::Observer>),
        }),
        None => None,
    };
    let printer = Arc::new(Printer { json: cli.json });
    let (session, mut ready) = Session::start(config, encoder, robot, printer.clone())?;
    if !args.no_watch {
        ready.watching = session.watched();
    }
    printer.event(&Event::Ready(ready));

    let (events_tx, events_rx) = mpsc::unbounded_channel::<PathBuf>();
    // The watcher lives as long as the session; dropping it stops the events.
    let _watcher = if args.no_watch {
        None
    } else {
        Some(watch(&session.watched(), events_tx.clone())?)
    };
    let (reload_tx, reload_rx) = mpsc::unbounded_channel::<()>();
    let debounce = Duration::from_millis(args.debounce_ms);
    let watcher_task = tokio::spawn(changes(
        session.clone(),
        printer.clone(),
        events_rx,
        reload_rx,
        debounce,
    ));

    // At a terminal, rustyline gives line editing and a history kept across sessions; a
    // pipe is read line by line.
    let interactive = std::io::stdin().is_terminal() && !cli.json;
    let (lines_tx, mut lines) = mpsc::unbounded_channel::<String>();
    // The prompt comes back once the answer is printed.
    let (answered_tx, answered_rx) = std::sync::mpsc::channel::<()>();
    let robot_attached = session.stopper().is_some();
    if let Some(stopper) = session.stopper() {
        // Ctrl-C while a request runs stops the arm (at the prompt it clears the line);
        // a second Ctrl-C before the next request quits.
        crate::interrupt::stop_robot_on_ctrl_c(stopper)?;
    }
    if interactive {
        let history = home.path().join("dev_history.txt");
        std::thread::spawn(move || {
            read_terminal(&lines_tx, &answered_rx, &history, robot_attached)
        });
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
    // One request runs at a time; lines typed meanwhile wait their turn, except `:stop`,
    // answered at once. With a robot attached the prompt comes back as soon as a request
    // starts, so that `:stop` can be typed while the arm moves.
    let mut running: Option<tokio::task::JoinHandle<drom_session::Answer>> = None;
    let mut waiting: std::collections::VecDeque<String> = std::collections::VecDeque::new();
    let mut input_open = true;
    loop {
        if running.is_none() {
            // Start the next waiting line, if any.
            while let Some(line) = waiting.pop_front() {
                if matches!(line.as_str(), ":quit" | ":q" | ":exit") {
                    input_open = false;
                    waiting.clear();
                    break;
                }
                if line == ":reload" {
                    // Answered by the rebuild's own event.
                    let _ = reload_tx.send(());
                    let _ = answered_tx.send(());
                    continue;
                }
                let worker = session.clone();
                running = Some(tokio::task::spawn_blocking(move || worker.answer(&line)));
                if robot_attached {
                    let _ = answered_tx.send(());
                }
                break;
            }
            if running.is_none() && !input_open {
                break;
            }
        }
        tokio::select! {
            line = lines.recv(), if input_open => match line {
                None => input_open = false,
                Some(line) => {
                    let line = line.trim().to_string();
                    if line == ":stop" {
                        let answer = session.answer(&line);
                        emit(cli.json, &answer, || render(&answer));
                        let _ = answered_tx.send(());
                    } else if line.is_empty() {
                        let _ = answered_tx.send(());
                    } else {
                        waiting.push_back(line);
                    }
                }
            },
            answer = async {
                match running.as_mut() {
                    Some(request) => request.await,
                    None => std::future::pending().await,
                }
            },
                if running.is_some() => {
                running = None;
                let answer = answer?;
                emit(cli.json, &answer, || render(&answer));
                if !robot_attached {
                    let _ = answered_tx.send(());
                }
            }
        }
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
    robot_attached: bool,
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
            // Ctrl-C clears the line, as in a shell, and with a robot attached stops it
            // (the prompt is back while a request runs); Ctrl-D ends the session.
            Err(rustyline::error::ReadlineError::Interrupted) => {
                if robot_attached
                    && (lines.send(":stop".to_string()).is_err() || answered.recv().is_err())
                {
                    return;
                }
            }
            Err(_) => return,
        }
    }
}

fn watch(
    folders: &[PathBuf],
    events: mpsc::UnboundedSender<PathBuf>,
) -> anyhow::Result<notify::RecommendedWatcher> {
    let watched: Vec<PathBuf> = folders.to_vec();
    let mut watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
        let changed = match event {
            // The kernel's queue overflowed (or the watcher failed): changes may have been
            // missed, so every watched folder counts as changed and the rebuild rescans.
            Ok(event) if event.need_rescan() => {
                tracing::warn!("file events were dropped; rescanning every watched folder");
                watched.clone()
            }
            Err(error) => {
                tracing::warn!("watching files: {error}; rescanning every watched folder");
                watched.clone()
            }
            Ok(event) if !matches!(event.kind, notify::EventKind::Access(_)) => event.paths,
            Ok(_) => Vec::new(),
        };
        for path in changed {
            let _ = events.send(path);
        }
    })
    .context("cannot start watching files")?;
    for dir in folders {
        watcher
            .watch(dir, RecursiveMode::Recursive)
            .with_context(|| format!("cannot watch {}", dir.display()))?;
    }
    Ok(watcher)
}

/// Collects file events until the disk is quiet for `debounce`, then hands the burst to
/// the session at once (one rebuild, one rerun per changed script).
async fn changes(
    session: Arc<Session>,
    printer: Arc<Printer>,
    mut events: mpsc::UnboundedReceiver<PathBuf>,
    mut reloads: mpsc::UnboundedReceiver<()>,
    debounce: Duration,
) {
    let mut pending: BTreeSet<PathBuf> = BTreeSet::new();
    let mut events_open = true;
    // The session ends by closing `reloads`; a burst still pending is handled first.
    let mut reloads_open = true;
    loop {
        if !reloads_open && pending.is_empty() {
            return;
        }
        let quiet = tokio::time::sleep(debounce);
        tokio::select! {
            event = events.recv(), if events_open => match event {
                Some(path) => {
                    pending.insert(path);
                    continue;
                }
                None => events_open = false,
            },
            reload = reloads.recv(), if reloads_open => match reload {
                Some(()) => {
                    let worker = session.clone();
                    let reload = tokio::task::spawn_blocking(move || worker.reload("command", 0)).await;
                    if let Ok(reload) = reload {
                        printer.event(&Event::Reload(reload));
                    }
                    continue;
                }
                None => reloads_open = false,
            },
            () = quiet, if !pending.is_empty() => {}
        }
        if pending.is_empty() {
            continue;
        }
        let burst: Vec<PathBuf> = std::mem::take(&mut pending).into_iter().collect();
        let worker = session.clone();
        if let Ok(happened) = tokio::task::spawn_blocking(move || worker.on_changes(&burst)).await {
            for event in &happened {
                printer.event(event);
            }
        }
    }
}

/// One JSON line with `--json`, else the text for people; from any thread.
fn emit<T: serde::Serialize>(json: bool, value: &T, text: impl FnOnce() -> String) {
    let mut out = std::io::stdout().lock();
    let _ = if json {
        writeln!(out, "{}", serde_json::to_string(value).unwrap_or_default())
    } else {
        writeln!(out, "{}", text())
    };
    let _ = out.flush();
}

fn render_training(training: &TrainingStart) -> String {
    match training {
        TrainingStart::NotStarted { error } => format!("not learning the new skills: {error}"),
        TrainingStart::Started(started) => render_started(started),
    }
}

fn render_started(started: &TrainingStarted) -> String {
    format!(
        "learning {} in the background (fine-tuning the checkpoint, {:.0} s budget)",
        started.skills.join(", "),
        started.budget_s
    )
}

fn render_calls(out: &mut String, calls: &[drom_session::CallRecord]) {
    for call in calls {
        out.push_str(&format!(
            "step {} (line {}): {}  {}\n",
            call.step, call.line, call.call, call.detail
        ));
    }
}

fn render(answer: &Answer) -> String {
    let answer = match answer {
        Answer::Failed { error, .. } => return format!("error: {error}"),
        Answer::Command(command) => return render_command(command),
        Answer::Request(answer) => answer,
    };
    let scripted = &answer.scripted;
    let mut out = format!("route: {}\n", crate::tasks::route_text(scripted));
    if let Some(script) = &scripted.script {
        out.push_str(script);
    }
    if let Some(refusal) = &scripted.refusal {
        out.push_str(&format!("refused: {}\n", refusal.reason));
    }
    render_calls(&mut out, &answer.calls);
    match &answer.model {
        Some(ModelNote::BeingLearned { skills, eta_s }) => out.push_str(&format!(
            "model: {} is being learned (about {eta_s:.0} s left); no trajectory until then\n",
            skills.join(", ")
        )),
        Some(ModelNote::Untrained { skills, .. }) => out.push_str(&format!(
            "model: the checkpoint does not know {} yet (:train)\n",
            skills.join(", ")
        )),
        None => {}
    }
    match (&answer.error, &answer.robot) {
        (Some(error), _) => out.push_str(&format!("error: {error}\n")),
        (None, _) if !answer.ok => {}
        (None, Some(robot)) => out.push_str(&format!(
            "ok (on {robot}, version {}, {} ms)\n",
            answer.version, answer.elapsed_ms
        )),
        (None, None) => out.push_str(&format!(
            "ok (dry run, version {}, {} ms)\n",
            answer.version, answer.elapsed_ms
        )),
    }
    out.trim_end().to_string()
}

fn render_command(command: &Command) -> String {
    match command {
        Command::Help { text } => (*text).to_string(),
        Command::Skills { skills, .. } => skills
            .iter()
            .map(|s| {
                format!(
                    "{:<16} {:<8} {}{}",
                    s.id,
                    s.robot,
                    s.description,
                    s.kept
                        .as_ref()
                        .map(|e| format!("\n    (serving its last good version: {e})"))
                        .unwrap_or_default()
                )
            })
            .collect::<Vec<_>>()
            .join("\n"),
        Command::Status(status) => serde_json::to_string_pretty(status).unwrap_or_default(),
        Command::Run(report) => render_script(report, "ran:"),
        Command::Train(started) => render_started(started),
        Command::Stop { robot: false, .. } => "no robot attached: nothing to stop".to_string(),
        Command::Stop { running: true, .. } => {
            "stopping the arm: the motion in progress and the rest of the request".to_string()
        }
        Command::Stop { .. } => "nothing is running on the robot".to_string(),
    }
}

fn render_script(report: &ScriptReport, what: &str) -> String {
    match &report.error {
        Some(error) => format!("{}: {error}", report.script),
        None => {
            let mut out = format!(
                "{} {what} {} skill calls ok (dry run)\n",
                report.script,
                report.calls.len()
            );
            render_calls(&mut out, &report.calls);
            out.trim_end().to_string()
        }
    }
}

fn render_event(event: &Event) -> String {
    match event {
        Event::Ready(ready) => format!(
            "drom dev: {} skills loaded in {:.0} ms{}; type a request, or :help",
            ready.skills,
            ready.elapsed_ms,
            if ready.errors.is_empty() {
                String::new()
            } else {
                format!(" ({} folders with errors: :status)", ready.errors.len())
            }
        ),
        Event::Reload(reload) => render_reload(reload),
        Event::Trained(t) => format!(
            "learned {}: {} steps in {:.0} s (validation loss {}); the checkpoint is swapped in",
            t.skills.join(", "),
            t.steps,
            t.elapsed_s,
            t.val_loss.map_or_else(|| "-".into(), |v| format!("{v:.4}"))
        ),
        Event::TrainingFailed { skills, error } => {
            format!("learning {} failed: {error}", skills.join(", "))
        }
        Event::Script(report) => render_script(report, "changed: rerun,"),
    }
}

fn render_reload(reload: &Reload) -> String {
    if let Some(failed) = &reload.failed {
        return format!(
            "reload failed, still serving version {}: {failed}",
            reload.version
        );
    }
    let mut out = format!("reloaded → version {}", reload.version);
    if let Some(t) = &reload.timings_ms {
        out.push_str(&format!(
            " (parse {} ms, augment {} ms, calibrate {} ms, swap {} ms)",
            t.parse, t.augment, t.calibrate, t.swap
        ));
    }
    for (key, list) in [
        ("added", &reload.added),
        ("removed", &reload.removed),
        ("changed", &reload.changed),
        ("augmented", &reload.augmented),
    ] {
        if !list.is_empty() {
            out.push_str(&format!("\n  {key}: {}", list.join(", ")));
        }
    }
    for error in &reload.errors {
        out.push_str(&format!("\n  error: {error}"));
    }
    if let Some(training) = &reload.training {
        out.push_str(&format!("\n  {}", render_training(training)));
    }
    for id in reload.kept.keys() {
        out.push_str(&format!("\n  `{id}` keeps serving its last good version"));
    }
    out
}
