//! `drom run`, `drom plan`, `drom ask`, `drom eval planner` and `drom eval system`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, anyhow, bail};
use drom_core::SceneFile;
use drom_dataset::drom_home;
use drom_planner::compile::save;
use drom_planner::{Decision, Planned, Planner};
use drom_script::{ScriptHost, TrajectorySource};
use drom_session::{
    Deferral, LazyPlanner, PlannerChoice, PlannerOptions, Route, Scripted, script_of,
};
use notify::Watcher;
use serde_json::json;

use crate::Cli;
use crate::diffusion::{ModelArgs, ready};
use crate::language::{RouterArgs, prepare};
use crate::load::{Loaded, load_reporting, progress_bar};

#[derive(clap::Args)]
pub struct SceneArgs {
    /// Scene file: objects with poses, and the facts true at the start.
    #[arg(long, default_value = "scenes/lab.yaml", env = "DROM_SCENE")]
    scene: PathBuf,
    /// Run on this robot's driver (`panda`: simulated in MuJoCo, starting from the scene
    /// file's objects) instead of a dry run.
    #[arg(long)]
    robot: Option<String>,
    #[command(flatten)]
    view: crate::view::ViewArgs,
}

#[derive(clap::Args, Clone)]
pub struct LlmArgs {
    /// GGUF model of the embedded planner (default: `$DROM_HOME/models/llm/` + the bundled model).
    #[arg(long, env = "DROM_LLM_MODEL")]
    llm_model: Option<PathBuf>,
    /// Plan with an OpenAI-compatible server instead (base URL, e.g. `http://127.0.0.1:8080/v1`).
    #[arg(long, env = "DROM_LLM_URL")]
    llm_url: Option<String>,
    /// The model name the server knows.
    #[arg(long, env = "DROM_LLM_MODEL_NAME", default_value = "default")]
    llm_name: String,
    /// Seconds before an HTTP request is given up (it is retried twice).
    #[arg(long, default_value_t = 60)]
    llm_timeout_s: u64,
    /// Send the API key (`DROM_LLM_API_KEY`) over plain http to another machine. Without
    /// it a key goes over https, or over http to this machine only.
    #[arg(long)]
    llm_insecure: bool,
    /// Few-shot examples in the prompt: the most similar to the request, by MiniLM.
    #[arg(long, default_value_t = 6)]
    examples: usize,
    /// What the language model writes: `goals` (facts that must hold at the end; the
    /// symbolic search over the skills' requires/effects finds the plan) or `sequence`
    /// (the calls themselves, as in the paper).
    #[arg(long, default_value = "goals")]
    plan_from: drom_planner::PlanMode,
}

#[derive(clap::Args)]
pub struct RunArgs {
    /// The rhai script.
    script: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
    /// Record what would run without moving anything, even with `--robot`.
    #[arg(long)]
    dry_run: bool,
    /// Only check the script; run nothing.
    #[arg(long)]
    check: bool,
    /// Run again every time the script is saved, until interrupted.
    #[arg(long)]
    watch: bool,
    /// With `--watch` and `--robot`: move the robot on every save without asking
    /// (otherwise refused: an edit should not move an arm unasked).
    #[arg(long)]
    yes: bool,
    #[command(flatten)]
    model: ModelArgs,
}

#[derive(clap::Args)]
pub struct PlanArgs {
    /// The request, in plain words.
    request: String,
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    llm: LlmArgs,
    /// Where compiled plans go (`<dir>/plans/<slug>.rhai`).
    #[arg(long, default_value = "scripts")]
    scripts: PathBuf,
    /// Print the script without saving it.
    #[arg(long)]
    no_save: bool,
    /// The router whose calibration the planner's scope check uses.
    #[command(flatten)]
    router: RouterArgs,
}

#[derive(clap::Args)]
pub struct AskArgs {
    /// The request, in plain words.
    request: String,
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    llm: LlmArgs,
    #[command(flatten)]
    router: RouterArgs,
    #[arg(long, default_value = "scripts")]
    scripts: PathBuf,
    /// Route and plan only: print the answer, save and run nothing.
    #[arg(long)]
    no_run: bool,
    #[command(flatten)]
    model: ModelArgs,
}

#[derive(clap::Args)]
pub struct EvalPlannerArgs {
    /// JSONL: {"text", "scene": {"cubes": [...]}, "plans": [[{"action","object"}...]], "task"?} | {"text", "ood": true}.
    #[arg(long)]
    data: PathBuf,
    /// The scene each line's cubes are taken from (other objects stay).
    #[arg(long, default_value = "scenes/lab.yaml")]
    scene: PathBuf,
    #[command(flatten)]
    llm: LlmArgs,
    /// Only the first N lines.
    #[arg(long)]
    limit: Option<usize>,
}

#[derive(clap::Args)]
pub struct EvalSystemArgs {
    /// JSONL with single-skill, multi-step and out-of-scope lines (as `drom eval language`).
    #[arg(long)]
    data: PathBuf,
    /// The scene requests are planned in.
    #[arg(long, default_value = "scenes/lab.yaml")]
    scene: PathBuf,
    #[command(flatten)]
    llm: LlmArgs,
    #[command(flatten)]
    router: RouterArgs,
    #[command(flatten)]
    guards: crate::language::GuardArgs,
    /// Also send every line to the planner alone, for the latency comparison.
    #[arg(long)]
    planner_only: bool,
    /// Only the first N lines.
    #[arg(long)]
    limit: Option<usize>,
}

pub(crate) fn load_scene(path: &Path) -> anyhow::Result<SceneFile> {
    SceneFile::load(path).map_err(|e| anyhow!("{e}"))
}

impl LlmArgs {
    /// The planner these flags choose.
    pub(crate) fn options(&self) -> PlannerOptions {
        let choice = match &self.llm_url {
            Some(url) => PlannerChoice::http_from_env(
                url.clone(),
                self.llm_name.clone(),
                Duration::from_secs(self.llm_timeout_s),
                self.llm_insecure,
            ),
            None => PlannerChoice::Embedded {
                path: self
                    .llm_model
                    .clone()
                    .unwrap_or_else(|| drom_session::Home::from_env().llm_file()),
            },
        };
        PlannerOptions {
            choice,
            examples: self.examples,
            mode: self.plan_from,
        }
    }
}

pub(crate) fn planner(args: &LlmArgs) -> anyhow::Result<Planner> {
    Ok(args.options().load()?)
}

fn print_refusal(planned: &Planned) {
    if let Decision::Refusal { reason, by_model } = &planned.decision {
        println!(
            "refused ({}): {reason}",
            if *by_model {
                "by the model"
            } else {
                "by the planner's checks"
            }
        );
    }
}

pub fn plan(cli: &Cli, args: &PlanArgs) -> anyhow::Result<ExitCode> {
    let loaded = load_reporting(cli)?;
    let scene = load_scene(&args.scene.scene)?;
    let world = loaded.world(&scene);
    let planner = planner(&args.llm)?;
    let guide = drom_session::Language::open(
        &drom_session::Home::from_env(),
        &loaded.skills.skills,
        &args.router.options(),
    )?;
    let request = guide.respell(&loaded.skills, &world.scene.objects, &args.request)?;
    let planned = planner.plan(&request, &world, Some(&guide))?;
    let script = script_of(&planned, &args.request);
    let saved = match (&script, args.no_save) {
        (Some(script), false) => Some(save(&args.scripts, &args.request, script)?),
        _ => None,
    };
    if cli.json {
        println!(
            "{}",
            json!({
                "request": args.request, "planner": planned.backend,
                "latency_ms": planned.latency.as_secs_f64() * 1e3,
                "decision": drom_eval::planner::decision_json(&planned), "outputs": planned.outputs,
                "script": script, "saved": saved,
            })
        );
        return Ok(ExitCode::SUCCESS);
    }
    match &script {
        Some(script) => print!("{script}"),
        None => print_refusal(&planned),
    }
    println!(
        "({:.0} ms, {} model call{})",
        planned.latency.as_secs_f64() * 1e3,
        planned.outputs.len(),
        if planned.outputs.len() == 1 { "" } else { "s" }
    );
    if let Some(path) = saved {
        println!(
            "saved {}; rerun it with `drom run {}`",
            path.display(),
            path.display()
        );
    }
    Ok(crate::load::exit_code(script.is_some()))
}

/// Generates each call's trajectory with the diffusion model, when one is trained.
fn trajectory_source(cli: &Cli, model: &ModelArgs) -> Option<TrajectorySource> {
    match ready(cli, model) {
        Ok(ready) => Some(ready.trajectory_source(10)),
        Err(error) => {
            eprintln!("note: no trajectories in this dry run ({error:#})");
            None
        }
    }
}

/// What `check_and_run` does with a script that passes its checks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RunMode<'a> {
    /// Nothing more.
    Check,
    /// Record the calls (with trajectories when a model is trained); nothing moves.
    DryRun,
    /// Run it on this robot's driver, recorded as asked.
    Robot(&'a str, &'a crate::view::ViewArgs),
}

/// A script checked and, unless only checked, run: what `--json` prints of it.
#[derive(serde::Serialize)]
struct Ran {
    script: String,
    ok: bool,
    /// The robot it ran on; none for a dry run.
    #[serde(skip_serializing_if = "Option::is_none")]
    robot: Option<String>,
    /// Calls the check rehearsed, when it was only checked.
    #[serde(skip_serializing_if = "Option::is_none")]
    rehearsed: Option<usize>,
    /// Why the check failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    rejected: Option<String>,
    #[serde(flatten)]
    outcome: Option<drom_session::RunOutcome>,
}

/// Runs a checked script on a robot: the diffusion model proposes, the host checks and
/// drives; on a simulator every call is judged by its skill's `success.rhai`.
#[allow(clippy::too_many_arguments)]
fn run_on_robot(
    cli: &Cli,
    loaded: &Loaded,
    host: &ScriptHost,
    script: &drom_script::Script,
    name: &str,
    scene: &SceneFile,
    model: &ModelArgs,
    robot_id: &str,
    view: &crate::view::ViewArgs,
) -> anyhow::Result<drom_session::RunOutcome> {
    let spec = loaded
        .robots
        .get(robot_id)
        .with_context(|| format!("no robot `{robot_id}` in {}", cli.robots.display()))?;
    let robot = drom_session::open_robot(spec)?;
    crate::interrupt::stop_robot_on_ctrl_c(robot.stopper())?;
    let source = ready(cli, model)
        .context("running on a robot needs a trained diffusion model (`drom train`)")?
        .candidate_source(10);
    let slug = drom_planner::compile::slug(name);
    let recorder = view.open(
        name,
        Some(crate::view::default_recording(&drom_home(), &slug)),
        cli.json,
    )?;
    let run = drom_session::run_on_robot(
        host,
        script,
        loaded.skills.skills.clone(),
        robot,
        source,
        drom_session::RobotRunOptions {
            scene: Some(scene.clone()),
            frames: Some(drom_session::Home::from_env().frames_dir(&slug)),
            observer: recorder.map(|r| Box::new(r) as Box<dyn drom_host::executor::Observer>),
        },
    )
    .map_err(|failed| failed.error)?;
    if !run.skipped.is_empty() && !cli.json {
        eprintln!(
            "note: the simulator has no {}; left out",
            run.skipped.join(", ")
        );
    }
    Ok(run.outcome)
}

fn check_and_run(
    cli: &Cli,
    loaded: &Loaded,
    name: &str,
    source: &str,
    scene: &SceneFile,
    model: &ModelArgs,
    mode: RunMode<'_>,
) -> anyhow::Result<Ran> {
    let mut ran = Ran {
        script: name.to_string(),
        ok: false,
        robot: None,
        rehearsed: None,
        rejected: None,
        outcome: None,
    };
    let host = loaded.script_host(None);
    let script = match host.check(name, source, &scene.scene) {
        Ok(script) => script,
        Err(failed) => {
            ran.rejected = Some(failed.to_string());
            return Ok(ran);
        }
    };
    let outcome = match mode {
        RunMode::Check => {
            ran.ok = true;
            ran.rehearsed = Some(script.rehearsed.len());
            return Ok(ran);
        }
        RunMode::Robot(robot_id, view) => {
            ran.robot = Some(robot_id.to_string());
            run_on_robot(
                cli, loaded, &host, &script, name, scene, model, robot_id, view,
            )?
        }
        RunMode::DryRun => {
            if !cli.json {
                eprintln!("no --robot given: running as a dry run (nothing moves)");
            }
            drom_session::dry_run(
                &host,
                &script,
                &scene.scene,
                loaded.home_pose(None),
                trajectory_source(cli, model),
            )
        }
    };
    ran.ok = outcome.ok;
    ran.outcome = Some(outcome);
    Ok(ran)
}

/// A run for people (`--json` prints the [`Ran`] instead), and its exit code.
fn render_run(ran: &Ran) -> ExitCode {
    let name = &ran.script;
    if let Some(rejected) = &ran.rejected {
        eprintln!("{rejected}");
    }
    if let Some(n) = ran.rehearsed {
        println!(
            "{name}: ok, {n} skill call{} in a rehearsal",
            if n == 1 { "" } else { "s" }
        );
    }
    if let Some(outcome) = &ran.outcome {
        for line in &outcome.output {
            println!("| {line}");
        }
        for call in &outcome.calls {
            println!(
                "step {} (line {}): {}  {}  {}",
                call.step,
                call.line,
                call.call,
                if call.success { "ok" } else { "FAILED" },
                call.detail
            );
        }
        let on = ran
            .robot
            .as_ref()
            .map(|robot| format!(" on {robot}"))
            .unwrap_or_default();
        match &outcome.error {
            Some(error) => eprintln!("error: {error}"),
            None => println!(
                "{name}: {} skill calls{on}, all succeeded",
                outcome.calls.len()
            ),
        }
    }
    crate::load::exit_code(ran.ok)
}

pub fn run(cli: &Cli, args: &RunArgs) -> anyhow::Result<ExitCode> {
    if !args.watch {
        return run_once(cli, args);
    }
    if let Some(robot) = args.scene.robot.as_deref()
        && !args.dry_run
        && !args.check
        && !args.yes
    {
        anyhow::bail!(
            "`--watch --robot {robot}` would move the robot every time the script is saved; \
             add `--yes` to allow it, or `--dry-run` to rerun without moving"
        );
    }
    let (tx, rx) = std::sync::mpsc::channel();
    let mut watcher = notify::recommended_watcher(tx).context("cannot start watching files")?;
    // Editors often save by writing a new file and renaming it: watch the folder.
    let folder = match args.script.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    watcher
        .watch(&folder, notify::RecursiveMode::NonRecursive)
        .with_context(|| format!("cannot watch {}", folder.display()))?;
    let name = args.script.file_name().map(ToOwned::to_owned);
    loop {
        if let Err(error) = run_once(cli, args) {
            eprintln!("error: {error:#}");
        }
        if !cli.json {
            eprintln!(
                "watching {} for changes (Ctrl-C to stop)",
                args.script.display()
            );
        }
        loop {
            let event: notify::Event = match rx.recv() {
                Ok(Ok(event)) => event,
                Ok(Err(error)) => bail!("watching {}: {error}", folder.display()),
                Err(_) => return Ok(ExitCode::FAILURE),
            };
            let ours = event
                .paths
                .iter()
                .any(|p| p.file_name().map(ToOwned::to_owned) == name);
            if ours && !matches!(event.kind, notify::EventKind::Access(_)) {
                break;
            }
        }
        // One rerun per burst of saves.
        while rx.recv_timeout(Duration::from_millis(200)).is_ok() {}
    }
}

fn run_once(cli: &Cli, args: &RunArgs) -> anyhow::Result<ExitCode> {
    let loaded = load_reporting(cli)?;
    let scene = load_scene(&args.scene.scene)?;
    let source = std::fs::read_to_string(&args.script)
        .with_context(|| format!("cannot read {}", args.script.display()))?;
    let mode = match (args.check, args.dry_run, args.scene.robot.as_deref()) {
        (true, _, _) => RunMode::Check,
        (false, false, Some(robot)) => RunMode::Robot(robot, &args.scene.view),
        _ => RunMode::DryRun,
    };
    let name = args.script.display().to_string();
    let ran = check_and_run(cli, &loaded, &name, &source, &scene, &args.model, mode)?;
    if cli.json {
        println!("{}", serde_json::to_string(&ran)?);
        return Ok(crate::load::exit_code(ran.ok));
    }
    Ok(render_run(&ran))
}

/// `drom ask --json`: the answer, where its script was saved and what running it did.
#[derive(serde::Serialize)]
struct Asked<'a> {
    #[serde(flatten)]
    scripted: &'a Scripted,
    #[serde(skip_serializing_if = "Option::is_none")]
    saved: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    run: Option<Ran>,
}

pub fn ask(cli: &Cli, args: &AskArgs) -> anyhow::Result<ExitCode> {
    let scene = load_scene(&args.scene.scene)?;
    let language = prepare(cli, &args.router)?;
    let planner = LazyPlanner::new(args.llm.options());
    let pipeline = language.pipeline(&planner);
    let world = language.registry.world(&scene);
    let scripted = pipeline.script_for(&args.request, &world)?;
    let mut asked = Asked {
        scripted: &scripted,
        saved: None,
        run: None,
    };
    if !cli.json {
        println!("route: {}", route_text(&scripted));
    }
    let Some(script) = &scripted.script else {
        if cli.json {
            println!("{}", serde_json::to_string(&asked)?);
        } else if let Some(planned) = &scripted.planned {
            print_refusal(planned);
        } else if let Some(refusal) = &scripted.refusal {
            println!("refused: {}", refusal.reason);
        }
        return Ok(ExitCode::FAILURE);
    };
    if !cli.json {
        print!("{script}");
    }
    if !args.no_run {
        let path = save(&args.scripts, &args.request, script)?;
        if !cli.json {
            println!("saved {}", path.display());
        }
        let mode = args
            .scene
            .robot
            .as_deref()
            .map_or(RunMode::DryRun, |robot| {
                RunMode::Robot(robot, &args.scene.view)
            });
        let name = path.display().to_string();
        asked.saved = Some(path);
        let ran = check_and_run(
            cli,
            &language.registry,
            &name,
            script,
            &scene,
            &args.model,
            mode,
        )?;
        asked.run = Some(ran);
    }
    let ok = asked.run.as_ref().is_none_or(|ran| ran.ok);
    if cli.json {
        println!("{}", serde_json::to_string(&asked)?);
    } else if let Some(ran) = &asked.run {
        render_run(ran);
    }
    Ok(crate::load::exit_code(ok))
}

/// Where a request went, and why, for people.
pub(crate) fn route_text(scripted: &Scripted) -> String {
    let set = scripted.set.join(", ");
    match &scripted.route {
        Route::Skill { step } if scripted.resolved_by_world => format!(
            "skill `{}` (prediction set {{{set}}}; the only one that can run here)",
            step.action
        ),
        Route::Skill { step } => format!("skill `{}` (prediction set {{{set}}})", step.action),
        Route::Planner {
            why: why @ Deferral::Router { detail, .. },
        } => match detail {
            Some(_) => format!("planner (prediction set {{{set}}}; {why})"),
            None => format!("planner (prediction set {{{set}}})"),
        },
        Route::Planner { why } => format!("{why}: asking the planner"),
    }
}

pub fn eval_planner(cli: &Cli, args: &EvalPlannerArgs) -> anyhow::Result<ExitCode> {
    let loaded = load_reporting(cli)?;
    let base = load_scene(&args.scene)?;
    let mut cases = drom_eval::read_cases(&args.data, &base)?;
    if let Some(limit) = args.limit {
        cases.truncate(limit);
    }
    let planner = planner(&args.llm)?;
    let guide = drom_session::Language::open(
        &drom_session::Home::from_env(),
        &loaded.skills.skills,
        &drom_language::ConformalOptions::default(),
    )?;
    let bar = progress_bar(cli, cases.len(), "requests");
    let report = drom_eval::planner::planner(&planner, &guide, &loaded, &cases, &mut |record| {
        if cli.json {
            println!("{}", serde_json::to_string(record).unwrap_or_default());
        }
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    if cli.json {
        println!("{}", serde_json::to_string(&report.summary())?);
        return Ok(ExitCode::SUCCESS);
    }
    println!("planner: {}", report.planner);
    println!("{:<12} {:>5} {:>9}", "task", "n", "accuracy");
    for (task, tally) in &report.per_task {
        let label = if task == "ood" {
            "ood (refusal)"
        } else {
            task.as_str()
        };
        println!("{label:<12} {:>5} {:>8.1}%", tally.n, tally.percent());
    }
    println!(
        "{:<12} {:>5} {:>8.1}%",
        "overall",
        report.overall.n,
        report.overall.percent()
    );
    println!(
        "invalid outputs: {} of {} ({:.1}%); plans re-asked after a failed check: {}",
        report.invalid_outputs,
        report.model_outputs,
        100.0 * report.invalid_output_rate(),
        report.retries
    );
    println!(
        "latency per request: median {:.0} ms, p90 {:.0} ms",
        report.median_ms, report.p90_ms
    );
    Ok(ExitCode::SUCCESS)
}

pub fn eval_system(cli: &Cli, args: &EvalSystemArgs) -> anyhow::Result<ExitCode> {
    let scene = load_scene(&args.scene)?;
    let mut lines = drom_eval::labelled::read(&args.data)?;
    if let Some(limit) = args.limit {
        lines.truncate(limit);
    }
    let mut language = prepare(cli, &args.router)?;
    args.guards.apply(&mut language);
    let planner = LazyPlanner::new(args.llm.options());
    let pipeline = language.pipeline(&planner);
    let bar = progress_bar(cli, lines.len(), "requests");
    let report = drom_eval::system(
        &pipeline,
        &scene,
        &lines,
        drom_eval::SystemOptions {
            planner_only: args.planner_only,
        },
        &mut |record| {
            if cli.json {
                bar.suspend(|| println!("{}", serde_json::to_string(record).unwrap_or_default()));
            }
            bar.inc(1);
        },
    )?;
    bar.finish_and_clear();
    if cli.json {
        let mut summary = serde_json::to_value(&report)?;
        if let Some(map) = summary.as_object_mut() {
            map.remove("records");
        }
        println!("{summary}");
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "planner: {}",
        report
            .planner
            .as_deref()
            .unwrap_or("not loaded (every request routed to a skill)")
    );
    for (kind, tally) in &report.per_kind {
        println!("{kind:<8} {:>5} {:>8.1}%", tally.n, tally.percent());
    }
    println!(
        "{:<8} {:>5} {:>8.1}%",
        "overall",
        report.overall.n,
        report.overall.percent()
    );
    println!("average latency with routing: {:.0} ms", report.mean_ms);
    if let Some(ms) = report.planner_only_mean_ms {
        println!("average latency, planner only: {ms:.0} ms");
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(clap::Args)]
pub struct EvalTasksArgs {
    /// JSONL in the planner-eval format (text, scene cubes, valid plans, task); lines
    /// marked out of scope are skipped.
    #[arg(long, default_value = "tests/data/planner_dev.jsonl")]
    data: PathBuf,
    /// The scene each line's cubes come from; the cubes are then placed at random.
    #[arg(long, default_value = "scenes/table.yaml")]
    scene: PathBuf,
    /// Task kinds to run (default: every line with a goal; in the bundled set the paper's
    /// stack, hide and clean_up).
    #[arg(long = "task")]
    tasks: Vec<String>,
    /// The simulated robot.
    #[arg(long, default_value = "panda")]
    robot: String,
    /// Seed of the cube placements (`--seed` is the router's calibration split).
    #[arg(long, default_value_t = 0)]
    placement_seed: u64,
    /// Keep the drawer at the scene file's pose (by default each request draws it from
    /// the drawer skills' range, as the cubes are drawn from pick_cube's).
    #[arg(long)]
    fixed_drawer: bool,
    /// Only the first N matching lines.
    #[arg(long)]
    limit: Option<usize>,

    #[command(flatten)]
    llm: LlmArgs,
    #[command(flatten)]
    router: RouterArgs,
    #[command(flatten)]
    model: ModelArgs,
}

/// `drom eval tasks`: long-horizon requests end to end in the simulator, each judged by
/// the world it leaves (see [`drom_eval::tasks`]).
pub fn eval_tasks(cli: &Cli, args: &EvalTasksArgs) -> anyhow::Result<ExitCode> {
    let base = load_scene(&args.scene)?;
    let mut cases = drom_eval::select(drom_eval::read_cases(&args.data, &base)?, &args.tasks);
    if let Some(limit) = args.limit {
        cases.truncate(limit);
    }
    if cases.is_empty() {
        bail!(
            "no lines {} in {}",
            if args.tasks.is_empty() {
                "with a goal".to_string()
            } else {
                format!("of kinds {}", args.tasks.join(", "))
            },
            args.data.display()
        );
    }
    let language = prepare(cli, &args.router)?;
    let spec = language
        .registry
        .robots
        .get(&args.robot)
        .with_context(|| format!("no robot `{}`", args.robot))?;
    let robot = drom_session::open_robot(spec)?;
    let source = crate::diffusion::ready(cli, &args.model)
        .context("running tasks needs a trained diffusion model (`drom train`)")?
        .candidate_source(10);
    let planner = LazyPlanner::new(args.llm.options());
    let pipeline = language.pipeline(&planner);
    let options = drom_eval::TasksOptions {
        placement_seed: args.placement_seed,
        fixed_drawer: args.fixed_drawer,
        robot: args.robot.clone(),
        settle_s: 1.0,
    };
    let bar = progress_bar(cli, cases.len(), "requests");
    let report = drom_eval::tasks(&pipeline, robot, source, &cases, &options, &mut |record| {
        if cli.json {
            println!("{}", serde_json::to_string(record).unwrap_or_default());
        }
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    if cli.json {
        println!("{}", json!({"per_task": report.per_task}));
        return Ok(ExitCode::SUCCESS);
    }
    let percent = |k: usize, n: usize| 100.0 * k as f64 / n.max(1) as f64;
    println!(
        "{:<10} {:>5} {:>10} {:>10} {:>10}",
        "task", "n", "success %", "plan %", "calls ok %"
    );
    for (task, tally) in &report.per_task {
        let success = tally.task_success.map_or_else(
            || "no check".to_string(),
            |k| format!("{:.1}", percent(k, tally.checked)),
        );
        println!(
            "{task:<10} {:>5} {success:>10} {:>10.1} {:>10.1}",
            tally.n,
            percent(tally.plan_correct, tally.n),
            percent(tally.calls_ok, tally.n)
        );
    }
    println!(
        "success: the line's goal holds in the simulator's final state; plan: one of its gold plans; calls ok: every call passed its own check"
    );
    Ok(ExitCode::SUCCESS)
}
