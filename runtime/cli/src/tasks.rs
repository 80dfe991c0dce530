//! `drom run`, `drom plan`, `drom ask`, `drom eval planner` and `drom eval system`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use drom_core::plan::PlanStep;
use drom_core::{Pose, Scene, SceneFile, Trajectory, Waypoint};
use drom_dataset::drom_home;
use drom_diffusion::{RankLimits, rank};
use drom_language::{
    Argument, ConformalOptions, Decision as Route, Encoder, Router, conformal_quantile,
    default_model_dir, router_for,
};
use drom_planner::compile::{Body, Header, save, to_script};
use drom_planner::prompt::Example;
use drom_planner::{Decision, Embedded, Guide, OpenAiHttp, Planned, Planner, World};
use drom_plugin_sdk::Driver;
use drom_script::{DryRun, ScriptHost, SkillSignature, TrajectorySource};
use notify::Watcher;
use serde_json::json;

use crate::Cli;
use crate::diffusion::{ModelArgs, ready};
use crate::language::{Classified, RouterArgs, prepare};
use crate::load::{Loaded, load, print_errors};

use drom_planner::DEFAULT_LLM_FILE;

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
    /// Few-shot examples in the prompt: the most similar to the request, by MiniLM.
    #[arg(long, default_value_t = 6)]
    examples: usize,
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

fn signatures(loaded: &Loaded) -> Vec<SkillSignature> {
    loaded
        .skills
        .skills
        .iter()
        .map(|s| SkillSignature::of(&s.spec))
        .collect()
}

pub(crate) fn home_pose(loaded: &Loaded) -> Pose {
    loaded
        .robots
        .get("panda")
        .map_or_else(Pose::identity, |r| r.home)
}

pub(crate) fn script_host(loaded: &Loaded) -> ScriptHost {
    ScriptHost::new(signatures(loaded), home_pose(loaded))
}

pub(crate) fn world(loaded: &Loaded, scene: &SceneFile) -> World {
    let specs: Vec<_> = loaded
        .skills
        .skills
        .iter()
        .map(|s| s.spec.clone())
        .collect();
    World::new(&specs, scene)
}

pub(crate) fn planner(args: &LlmArgs) -> anyhow::Result<Planner> {
    let backend: Box<dyn drom_planner::Backend> = match &args.llm_url {
        Some(url) => Box::new(OpenAiHttp {
            base_url: url.clone(),
            model: args.llm_name.clone(),
            api_key: std::env::var("DROM_LLM_API_KEY")
                .or_else(|_| std::env::var("OPENAI_API_KEY"))
                .ok(),
            timeout: Duration::from_secs(args.llm_timeout_s),
            retries: 2,
        }),
        None => {
            let path = args.llm_model.clone().unwrap_or_else(|| {
                drom_home()
                    .join("models")
                    .join("llm")
                    .join(DEFAULT_LLM_FILE)
            });
            Box::new(Embedded::load(&path)?)
        }
    };
    let mut planner = Planner::new(backend);
    planner.max_examples = args.examples;
    Ok(planner)
}

/// MiniLM on the planner's side: few-shot examples ordered by similarity to the request,
/// and a scope check. A request is out of scope when its best conformal score over every
/// skill (1 − max cosine to the skill's utterances) and over the planner examples'
/// queries is above the `1 − alpha` conformal quantile of the skills' own calibration
/// scores: at least that share of in-scope utterances would pass. It is out of scope
/// too when a skill's counter-example (`counter_examples.txt`) is at least as near.
pub(crate) struct LanguageGuide {
    encoder: Arc<Encoder>,
    pub(crate) router: Router,
    scope_threshold: f64,
    cache: Mutex<BTreeMap<String, Vec<f32>>>,
}

/// Miscoverage of the scope check: the share of in-scope phrasings it may refuse.
const SCOPE_ALPHA: f64 = 0.02;

impl LanguageGuide {
    pub(crate) fn new(encoder: Arc<Encoder>, router: Router) -> LanguageGuide {
        let pooled: Vec<f64> = router
            .skills
            .iter()
            .flat_map(|s| s.calibration_scores.iter().copied())
            .collect();
        LanguageGuide {
            scope_threshold: conformal_quantile(&pooled, SCOPE_ALPHA),
            encoder,
            router,
            cache: Mutex::new(BTreeMap::new()),
        }
    }

    fn load(loaded: &Loaded) -> anyhow::Result<LanguageGuide> {
        let device = burn::prelude::Device::flex();
        let home = drom_home();
        let encoder = Encoder::load(&default_model_dir(&home), &device)?;
        let router = router_for(
            &loaded.skills.skills,
            &encoder,
            &home,
            &ConformalOptions::default(),
        )?;
        Ok(LanguageGuide::new(Arc::new(encoder), router))
    }

    /// Embeddings of the request and of every example query, cached: the scope check and
    /// the ranking of one request share them, and example queries repeat across requests.
    fn embed(&self, request: &str, examples: &[Example]) -> Option<(Vec<f32>, Vec<Vec<f32>>)> {
        let mut cache = self.cache.lock().ok()?;
        let mut missing: Vec<&str> = Vec::new();
        for text in examples.iter().map(|e| e.query.as_str()).chain([request]) {
            if !cache.contains_key(text) && !missing.contains(&text) {
                missing.push(text);
            }
        }
        if !missing.is_empty() {
            let embeddings = drom_language::embed_requests(&self.encoder, &missing).ok()?;
            for (text, embedding) in missing.iter().zip(embeddings) {
                cache.insert((*text).to_string(), embedding);
            }
        }
        let request = cache.get(request)?.clone();
        let examples = examples
            .iter()
            .map(|e| cache.get(&e.query).cloned().unwrap_or_default())
            .collect();
        Some((request, examples))
    }
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from(x * y)).sum()
}

impl Guide for LanguageGuide {
    fn rank(&self, request: &str, examples: &[Example]) -> Vec<usize> {
        let Some((request, embedded)) = self.embed(request, examples) else {
            return (0..examples.len()).collect();
        };
        let mut scored: Vec<(f64, usize)> = embedded
            .iter()
            .enumerate()
            .map(|(index, e)| (cosine(e, &request), index))
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        scored.into_iter().map(|(_, index)| index).collect()
    }

    fn out_of_scope(&self, request: &str, examples: &[Example]) -> Option<String> {
        let (embedding, embedded) = self.embed(request, examples)?;
        let routing = self.router.route(&embedding);
        let skill_best = routing
            .candidates
            .iter()
            .min_by(|a, b| a.score.total_cmp(&b.score))
            .map(|c| (c.score, c.skill.clone()))?;
        // Refusal examples say what is out of scope; only plan examples count here.
        let example_best = embedded
            .iter()
            .zip(examples)
            .filter(|(_, e)| !e.answer.contains("\"refusal\""))
            .map(|(e, example)| (1.0 - cosine(e, &embedding), example.query.clone()))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let (best, nearest) = match example_best {
            Some(example) if example.0 < skill_best.0 => {
                (example.0, format!("example \"{}\"", example.1))
            }
            _ => (skill_best.0, format!("skill `{}`", skill_best.1)),
        };
        if best > self.scope_threshold {
            return Some(format!(
                "out of scope: the nearest thing I know ({nearest}) scores {best:.3}, above the scope threshold {:.3}",
                self.scope_threshold
            ));
        }
        // A request a skill lists as out of scope, at least as near as anything it does.
        let refusal = self
            .router
            .counter_examples
            .iter()
            .filter(|c| !c.multi_step)
            .map(|c| (1.0 - cosine(&c.embedding, &embedding), c))
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        (refusal.0 <= best).then(|| {
            format!(
                "out of scope: as near `{}`'s counter-example \"{}\" ({:.3}) as the nearest thing I do ({nearest}, {best:.3})",
                refusal.1.skill, refusal.1.text, refusal.0
            )
        })
    }
}

pub(crate) fn now_utc() -> String {
    chrono::Utc::now()
        .format("%Y-%m-%d %H:%M:%S UTC")
        .to_string()
}

/// The script for a planner result, or `None` for a refusal.
pub(crate) fn script_of(planned: &Planned, request: &str) -> Option<String> {
    let Decision::Plan(plan) = &planned.decision else {
        return None;
    };
    let header = Header {
        request: request.to_string(),
        planner: planned.backend.clone(),
        thinking: Some(plan.thinking.clone()),
        planned_at: now_utc(),
    };
    let added = plan.steps.iter().any(|s| s.added.is_some());
    let body = if added {
        Body::Steps(&plan.steps)
    } else {
        Body::Items(&plan.items)
    };
    Some(to_script(&header, &body))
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
    let loaded = load(cli)?;
    if !cli.json {
        print_errors(&loaded);
    }
    let scene = load_scene(&args.scene.scene)?;
    let world = world(&loaded, &scene);
    let planner = planner(&args.llm)?;
    let guide = LanguageGuide::load(&loaded)?;
    let planned = planner.plan(&args.request, &world, Some(&guide))?;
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
                "decision": decision_json(&planned), "outputs": planned.outputs,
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
    Ok(if script.is_some() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn decision_json(planned: &Planned) -> serde_json::Value {
    match &planned.decision {
        Decision::Plan(plan) => json!({
            "plan": plan.steps.iter().map(|s| json!({"action": s.step.action, "object": s.step.object, "added": s.added})).collect::<Vec<_>>(),
            "thinking": plan.thinking,
        }),
        Decision::Refusal { reason, by_model } => json!({"refusal": reason, "by_model": by_model}),
    }
}

/// Generates each call's trajectory with the diffusion model, when one is trained.
fn trajectory_source(cli: &Cli, model: &ModelArgs) -> Option<TrajectorySource> {
    let ready = match ready(cli, model) {
        Ok(ready) => ready,
        Err(error) => {
            eprintln!("note: no trajectories in this dry run ({error:#})");
            return None;
        }
    };
    let robots = ready.loaded.robots;
    let skills = ready.loaded.skills.skills;
    let model = ready.model;
    let encoder = ready.encoder;
    Some(Box::new(move |call, scene: &Scene, pose: &Pose| {
        let skill = skills
            .iter()
            .find(|s| s.spec.id.0 == call.skill)
            .ok_or_else(|| format!("no skill `{}`", call.skill))?;
        let robot = robots
            .get(&skill.spec.robot)
            .ok_or_else(|| format!("robot `{}` is not loaded", skill.spec.robot))?;
        let objects: Vec<_> = drom_script::slot_objects(&skill.spec, &call.args, scene)?
            .into_iter()
            .map(|object| object.pose)
            .collect();
        let meta = model.skill(&call.skill).map_err(|e| e.to_string())?;
        let gripper = meta.gripper_pattern.first().map_or(-1.0, |&g| f64::from(g));
        let start = Waypoint::from_pose(pose, gripper);
        let embedding = encoder
            .encode(&[skill.spec.description.as_str()])
            .map_err(|e| e.to_string())?
            .pop()
            .ok_or("no embedding")?;
        let started = Instant::now();
        let candidates = model
            .sample(
                &call.skill,
                &embedding,
                &objects,
                &start,
                10,
                call.step as u64,
            )
            .map_err(|e| e.to_string())?;
        let ranked = rank(candidates, &RankLimits::for_skill(meta, robot.workspace));
        let best = ranked
            .best
            .ok_or_else(|| format!("all {} candidates were rejected", ranked.candidates.len()))?;
        let trajectory = Trajectory::new(ranked.candidates[best].waypoints.clone())
            .map_err(|e| format!("{e:?}"))?;
        Ok((
            trajectory,
            format!(
                "{} waypoints, best of {} candidates ({} accepted), {:.0} ms",
                ranked.candidates[best].waypoints.len(),
                ranked.sampled(),
                ranked.accepted(),
                started.elapsed().as_secs_f64() * 1e3
            ),
        ))
    }))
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
) -> anyhow::Result<ExitCode> {
    let spec = loaded
        .robots
        .get(robot_id)
        .with_context(|| format!("no robot `{robot_id}` in {}", cli.robots.display()))?;
    let mut robot = crate::sim::open_robot(spec)?;
    let simulated = robot.driver.describe().is_ok_and(|d| d.simulated);
    if simulated {
        let skipped = crate::sim::reset_to_scene(&mut robot, scene)?;
        if !skipped.is_empty() && !cli.json {
            eprintln!(
                "note: the simulator has no {}; left out",
                skipped.join(", ")
            );
        }
    }
    let ready = crate::diffusion::ready(cli, model)
        .context("running on a robot needs a trained diffusion model (`drom train`)")?;
    let source = crate::sim::diffusion_source(ready, 10);
    let skills = loaded.skills.skills.clone();
    let slug = drom_planner::compile::slug(name);
    let frames = drom_home().join("frames").join(&slug);
    let recorder = view.open(
        name,
        Some(crate::view::default_recording(&drom_home(), &slug)),
        cli.json,
    )?;
    let mut executor = drom_host::executor::RobotExecutor::new(robot, skills, source)
        .map_err(|e| anyhow::anyhow!(e))?
        .with_frames(frames.clone());
    if let Some(recorder) = recorder {
        executor = executor.with_observer(Box::new(recorder));
    }
    let (executor, result) = host.run(script, executor);
    let calls: Vec<serde_json::Value> = executor
        .log
        .iter()
        .map(|e| json!({"step": e.call.step, "line": e.call.line, "call": e.call.display(), "success": e.outcome.success, "detail": e.outcome.detail, "samples": e.samples.len(), "candidates": e.candidates.len()}))
        .collect();
    if cli.json {
        println!(
            "{}",
            json!({"script": name, "robot": robot_id, "ok": result.is_ok(), "error": result.as_ref().err().map(|e| e.to_string()), "calls": calls})
        );
    } else {
        for executed in &executor.log {
            println!(
                "step {} (line {}): {}  {}  {}",
                executed.call.step,
                executed.call.line,
                executed.call.display(),
                if executed.outcome.success {
                    "ok"
                } else {
                    "FAILED"
                },
                executed.outcome.detail
            );
        }
        match &result {
            Ok(report) => println!(
                "{name}: {} skill calls on {robot_id}, all succeeded",
                report.calls.len()
            ),
            Err(error) => eprintln!("error: {error}"),
        }
    }
    Ok(if result.is_ok() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn check_and_run(
    cli: &Cli,
    loaded: &Loaded,
    name: &str,
    source: &str,
    scene: &SceneFile,
    model: &ModelArgs,
    mode: RunMode<'_>,
) -> anyhow::Result<ExitCode> {
    let host = script_host(loaded);
    let script = match host.check(name, source, &scene.scene) {
        Ok(script) => script,
        Err(failed) => {
            eprintln!("{failed}");
            return Ok(ExitCode::FAILURE);
        }
    };
    if mode == RunMode::Check {
        println!(
            "{name}: ok, {} skill call{} in a rehearsal",
            script.rehearsed.len(),
            if script.rehearsed.len() == 1 { "" } else { "s" }
        );
        return Ok(ExitCode::SUCCESS);
    }
    if let RunMode::Robot(robot_id, view) = mode {
        return run_on_robot(
            cli, loaded, &host, &script, name, scene, model, robot_id, view,
        );
    }
    if !cli.json {
        eprintln!("no --robot given: running as a dry run (nothing moves)");
    }
    let mut dry_run = DryRun::new(scene.scene.clone(), home_pose(loaded));
    if let Some(source) = trajectory_source(cli, model) {
        dry_run = dry_run.with_trajectories(source);
    }
    let (_, result) = host.run(&script, dry_run);
    match result {
        Ok(report) => {
            if cli.json {
                println!(
                    "{}",
                    json!({
                        "script": name, "ok": true,
                        "calls": report.calls.iter().map(|(c, o)| json!({"step": c.step, "line": c.line, "call": c.display(), "success": o.success, "detail": o.detail})).collect::<Vec<_>>(),
                        "output": report.output,
                    })
                );
            } else {
                for line in &report.output {
                    println!("| {line}");
                }
                for (call, outcome) in &report.calls {
                    println!(
                        "step {} (line {}): {}  {}",
                        call.step,
                        call.line,
                        call.display(),
                        outcome.detail
                    );
                }
                println!("{name}: {} skill calls, all succeeded", report.calls.len());
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(error) => {
            if cli.json {
                println!(
                    "{}",
                    json!({"script": name, "ok": false, "error": error.to_string(), "line": error.line})
                );
            } else {
                eprintln!("error: {error}");
            }
            Ok(ExitCode::FAILURE)
        }
    }
}

pub fn run(cli: &Cli, args: &RunArgs) -> anyhow::Result<ExitCode> {
    if !args.watch {
        return run_once(cli, args);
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
    let loaded = load(cli)?;
    if !cli.json {
        print_errors(&loaded);
    }
    let scene = load_scene(&args.scene.scene)?;
    let source = std::fs::read_to_string(&args.script)
        .with_context(|| format!("cannot read {}", args.script.display()))?;
    let name = args.script.display().to_string();
    check_and_run(
        cli,
        &loaded,
        &name,
        &source,
        &scene,
        &args.model,
        match (args.check, args.dry_run, args.scene.robot.as_deref()) {
            (true, _, _) => RunMode::Check,
            (false, false, Some(robot)) => RunMode::Robot(robot, &args.scene.view),
            _ => RunMode::DryRun,
        },
    )
}

pub fn ask(cli: &Cli, args: &AskArgs) -> anyhow::Result<ExitCode> {
    let scene = load_scene(&args.scene.scene)?;
    let mut router_args = args.router.clone();
    router_args.objects = scene.scene.objects.iter().map(|o| o.id.0.clone()).collect();
    let language = prepare(cli, &router_args)?;
    let loaded = load(cli)?;
    let classified = language.classify(&args.request)?;
    let world = world(&loaded, &scene);
    let script = match &classified.routing.decision {
        Route::Skill { skill } => {
            let mut call_args = Vec::new();
            for (name, argument) in &classified.args {
                match argument {
                    Argument::Found(id) => call_args.push(id.clone()),
                    Argument::Missing => bail!(
                        "`{skill}` needs its {name}, and the request names none of: {}",
                        router_args.objects.join(", ")
                    ),
                    Argument::Ambiguous(ids) => bail!(
                        "`{skill}`'s {name} is ambiguous: the request names {}",
                        ids.join(" and ")
                    ),
                }
            }
            let step = PlanStep {
                action: skill.clone(),
                object: call_args.first().cloned(),
            };
            // The router knows words, not state: a skill whose requirements do not hold
            // in this scene (placing with nothing in hand) goes to the planner instead.
            if let Err(unmet) = drom_planner::semantics::check(&world, std::slice::from_ref(&step))
            {
                println!("route: skill `{skill}`, but {unmet}: asking the planner");
                return plan_and_run(cli, args, &loaded, &scene, &world, language);
            }
            println!("route: skill `{skill}` (prediction set {{{skill}}})");
            let header = Header {
                request: args.request.clone(),
                planner: "router (all-MiniLM-L6-v2 + clustered conformal prediction)".to_string(),
                thinking: None,
                planned_at: now_utc(),
            };
            let items = [drom_core::plan::PlanItem::Step(step)];
            to_script(&header, &Body::Items(&items))
        }
        Route::Planner { .. } => {
            println!(
                "route: planner (prediction set {{{}}})",
                classified.routing.set.join(", ")
            );
            return plan_and_run(cli, args, &loaded, &scene, &world, language);
        }
    };
    save_and_run(cli, args, &loaded, &scene, &script)
}

fn plan_and_run(
    cli: &Cli,
    args: &AskArgs,
    loaded: &Loaded,
    scene: &SceneFile,
    world: &World,
    language: crate::language::Language,
) -> anyhow::Result<ExitCode> {
    let planner = planner(&args.llm)?;
    let guide = LanguageGuide::new(Arc::new(language.encoder), language.router);
    let planned = planner.plan(&args.request, world, Some(&guide))?;
    match script_of(&planned, &args.request) {
        Some(script) => save_and_run(cli, args, loaded, scene, &script),
        None => {
            print_refusal(&planned);
            Ok(ExitCode::FAILURE)
        }
    }
}

fn save_and_run(
    cli: &Cli,
    args: &AskArgs,
    loaded: &Loaded,
    scene: &SceneFile,
    script: &str,
) -> anyhow::Result<ExitCode> {
    let path = save(&args.scripts, &args.request, script)?;
    print!("{script}");
    println!("saved {}", path.display());
    check_and_run(
        cli,
        loaded,
        &path.display().to_string(),
        script,
        scene,
        &args.model,
        args.scene
            .robot
            .as_deref()
            .map_or(RunMode::DryRun, |robot| {
                RunMode::Robot(robot, &args.scene.view)
            }),
    )
}

/// A labelled planner line.
struct PlannerCase {
    text: String,
    scene: SceneFile,
    gold: Option<Vec<Vec<PlanStep>>>,
    task: String,
}

fn task_kind(plans: &[Vec<PlanStep>]) -> String {
    let Some(plan) = plans.first() else {
        return "other".to_string();
    };
    let has = |a: &str| plan.iter().filter(|s| s.action == a).count();
    if has("place_in_drawer") > 1
        || (has("place_in_drawer") == 1
            && plans
                .iter()
                .any(|p| p.iter().filter(|s| s.action == "place_in_drawer").count() != 1))
    {
        "clean_up".to_string()
    } else if has("place_in_drawer") == 1 {
        "hide".to_string()
    } else if has("stack_cube") > 0 {
        "stack".to_string()
    } else if has("pour_liquid") > 0 {
        "pour".to_string()
    } else if has("place_battery") + has("place_bottle") > 0 {
        "pick_place".to_string()
    } else {
        "other".to_string()
    }
}

fn parse_plans(value: &serde_json::Value) -> anyhow::Result<Vec<Vec<PlanStep>>> {
    Ok(serde_json::from_value(value.clone())?)
}

/// The non-blank lines of a labelled JSONL file: (line number, `text`, the whole record).
fn read_labelled(path: &Path) -> anyhow::Result<Vec<(usize, String, serde_json::Value)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut records = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let number = index + 1;
        if line.trim().is_empty() {
            continue;
        }
        let value: serde_json::Value = serde_json::from_str(line)
            .with_context(|| format!("{}:{number}: not JSON", path.display()))?;
        let text = value["text"]
            .as_str()
            .ok_or_else(|| anyhow!("{}:{number}: `text`: expected a string", path.display()))?
            .to_string();
        records.push((number, text, value));
    }
    Ok(records)
}

fn read_planner_cases(path: &Path, base: &SceneFile) -> anyhow::Result<Vec<PlannerCase>> {
    let mut cases = Vec::new();
    for (number, text, value) in read_labelled(path)? {
        let mut scene = base.clone();
        if let Some(cubes) = value["scene"]["cubes"].as_array() {
            let wanted: Vec<&str> = cubes.iter().filter_map(|c| c.as_str()).collect();
            for id in &wanted {
                if base.scene.find(id).is_none_or(|o| o.kind != "cube") {
                    bail!(
                        "{}:{number}: cube `{id}` is not in {}",
                        path.display(),
                        "the base scene"
                    );
                }
            }
            scene
                .scene
                .objects
                .retain(|o| o.kind != "cube" || wanted.contains(&o.id.0.as_str()));
        }
        let (gold, task) = if value["ood"].as_bool() == Some(true) {
            (None, "ood".to_string())
        } else {
            let plans = parse_plans(&value["plans"])
                .with_context(|| format!("{}:{number}: `plans`", path.display()))?;
            let task = value["task"]
                .as_str()
                .map_or_else(|| task_kind(&plans), str::to_string);
            (Some(plans), task)
        };
        cases.push(PlannerCase {
            text,
            scene,
            gold,
            task,
        });
    }
    Ok(cases)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[index]
}

#[derive(Default)]
struct Tally {
    n: usize,
    correct: usize,
}

impl Tally {
    fn add(&mut self, correct: bool) {
        self.n += 1;
        self.correct += usize::from(correct);
    }

    fn percent(&self) -> f64 {
        100.0 * self.correct as f64 / self.n.max(1) as f64
    }

    fn total<'a>(tallies: impl Iterator<Item = &'a Tally>) -> Tally {
        tallies.fold(Tally::default(), |a, t| Tally {
            n: a.n + t.n,
            correct: a.correct + t.correct,
        })
    }
}

/// A produced plan (`None`: a refusal) is right when it equals one of the gold plans, or
/// when both refuse.
fn matches_gold(gold: &Option<Vec<Vec<PlanStep>>>, produced: &Option<Vec<PlanStep>>) -> bool {
    match (gold, produced) {
        (None, None) => true,
        (Some(gold), Some(plan)) => gold.iter().any(|g| g == plan),
        _ => false,
    }
}

pub fn eval_planner(cli: &Cli, args: &EvalPlannerArgs) -> anyhow::Result<ExitCode> {
    let loaded = load(cli)?;
    if !cli.json {
        print_errors(&loaded);
    }
    let base = load_scene(&args.scene)?;
    let mut cases = read_planner_cases(&args.data, &base)?;
    if let Some(limit) = args.limit {
        cases.truncate(limit);
    }
    let planner = planner(&args.llm)?;
    let guide = LanguageGuide::load(&loaded)?;
    let mut tallies: BTreeMap<String, Tally> = BTreeMap::new();
    let mut latencies = Vec::new();
    let mut outputs = 0usize;
    let mut invalid_outputs = 0usize;
    let mut retries = 0usize;
    let bar = indicatif::ProgressBar::new(cases.len() as u64);
    for case in &cases {
        let world = world(&loaded, &case.scene);
        let planned = planner.plan(&case.text, &world, Some(&guide))?;
        latencies.push(planned.latency.as_secs_f64() * 1e3);
        outputs += planned.outputs.len();
        retries += planned.outputs.len().saturating_sub(1);
        invalid_outputs += planned
            .outputs
            .iter()
            .filter(|o| !output_is_valid(o, &world))
            .count();
        let produced: Option<Vec<PlanStep>> = match &planned.decision {
            Decision::Plan(plan) => Some(plan.plain_steps()),
            Decision::Refusal { .. } => None,
        };
        let correct = matches_gold(&case.gold, &produced);
        tallies.entry(case.task.clone()).or_default().add(correct);
        if cli.json {
            println!(
                "{}",
                json!({"text": case.text, "task": case.task, "correct": correct, "decision": decision_json(&planned), "outputs": planned.outputs, "latency_ms": planned.latency.as_secs_f64() * 1e3})
            );
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    latencies.sort_by(f64::total_cmp);
    let total = Tally::total(tallies.values());
    let summary = json!({
        "planner": planner.describe(),
        "lines": cases.len(),
        "per_task": tallies.iter().map(|(k, t)| (k.clone(), json!({"n": t.n, "accuracy": t.percent() / 100.0}))).collect::<serde_json::Map<_, _>>(),
        "overall_accuracy": total.percent() / 100.0,
        "model_outputs": outputs,
        "invalid_output_rate": invalid_outputs as f64 / outputs.max(1) as f64,
        "retries": retries,
        "latency_ms": {"median": percentile(&latencies, 0.5), "p90": percentile(&latencies, 0.9)},
    });
    if cli.json {
        println!("{summary}");
    } else {
        println!("planner: {}", planner.describe());
        println!("{:<12} {:>5} {:>9}", "task", "n", "accuracy");
        for (task, tally) in &tallies {
            let label = if task == "ood" {
                "ood (refusal)"
            } else {
                task.as_str()
            };
            println!("{label:<12} {:>5} {:>8.1}%", tally.n, tally.percent());
        }
        println!("{:<12} {:>5} {:>8.1}%", "overall", total.n, total.percent());
        println!(
            "invalid outputs: {invalid_outputs} of {outputs} ({:.1}%); plans re-asked after a failed check: {retries}",
            100.0 * invalid_outputs as f64 / outputs.max(1) as f64
        );
        println!(
            "latency per request: median {:.0} ms, p90 {:.0} ms",
            percentile(&latencies, 0.5),
            percentile(&latencies, 0.9)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Whether a raw model output is a well-formed plan or refusal for this world.
fn output_is_valid(output: &str, world: &World) -> bool {
    let Ok(value) = serde_json::from_str::<serde_json::Value>(output) else {
        return false;
    };
    if value.get("refusal").is_some_and(|r| r.is_string()) && value.get("plan").is_none() {
        return true;
    }
    match serde_json::from_value::<Vec<drom_core::plan::PlanItem>>(value["plan"].clone()) {
        Ok(items) => world.validate(&items).is_ok(),
        Err(_) => false,
    }
}

pub fn eval_system(cli: &Cli, args: &EvalSystemArgs) -> anyhow::Result<ExitCode> {
    let scene = load_scene(&args.scene)?;
    let mut router_args = args.router.clone();
    router_args.objects = scene
        .scene
        .objects
        .iter()
        .filter(|o| o.kind == "cube")
        .map(|o| o.id.0.clone())
        .collect();
    let language = prepare(cli, &router_args)?;
    let loaded = load(cli)?;
    let world = world(&loaded, &scene);
    let planner = planner(&args.llm)?;
    let guide = LanguageGuide::load(&loaded)?;
    let mut lines = read_labelled(&args.data)?;
    if let Some(limit) = args.limit {
        lines.truncate(limit);
    }
    let mut tallies: BTreeMap<&str, Tally> = BTreeMap::new();
    let mut routed_ms = Vec::new();
    let mut planner_only_ms = Vec::new();
    let bar = indicatif::ProgressBar::new(lines.len() as u64);
    for (number, request, value) in &lines {
        let request = request.as_str();
        let (kind, gold): (&str, Option<Vec<Vec<PlanStep>>>) =
            if let Some(skill) = value["skill"].as_str() {
                let object = value["args"]
                    .as_object()
                    .and_then(|m| m.values().next())
                    .and_then(|v| v.as_str())
                    .map(str::to_string);
                (
                    "single",
                    Some(vec![vec![PlanStep {
                        action: skill.to_string(),
                        object,
                    }]]),
                )
            } else if value["ood"].as_bool() == Some(true) {
                ("ood", None)
            } else {
                let plans = parse_plans(&value["plans"])
                    .with_context(|| format!("{}:{number}: `plans`", args.data.display()))?;
                ("task", Some(plans))
            };
        // A single-skill request is said when its skill can run: "set the battery down"
        // to a robot holding the battery. Judged in the world the shortest lead-up
        // leaves, the request asks for that one call.
        let world = match (kind, &gold) {
            ("single", Some(plans)) => plans
                .first()
                .and_then(|plan| plan.first())
                .and_then(|step| world_where_runnable(&world, step))
                .unwrap_or_else(|| world.clone()),
            _ => world.clone(),
        };
        let started = Instant::now();
        let classified = language.classify(request)?;
        let produced: Option<Vec<PlanStep>> = match runnable_step(&classified, &world) {
            Some(step) => Some(vec![step]),
            None => match planner.plan(request, &world, Some(&guide))?.decision {
                Decision::Plan(plan) => Some(plan.plain_steps()),
                Decision::Refusal { .. } => None,
            },
        };
        routed_ms.push(started.elapsed().as_secs_f64() * 1e3);
        if args.planner_only {
            planner_only_ms.push(
                planner
                    .plan(request, &world, Some(&guide))?
                    .latency
                    .as_secs_f64()
                    * 1e3,
            );
        }
        let correct = matches_gold(&gold, &produced);
        tallies.entry(kind).or_default().add(correct);
        if cli.json {
            println!(
                "{}",
                json!({"text": request, "kind": kind, "correct": correct, "plan": produced, "route": classified.routing.decision})
            );
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let total = Tally::total(tallies.values());
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    println!("planner: {}", planner.describe());
    for (kind, tally) in &tallies {
        println!("{kind:<8} {:>5} {:>8.1}%", tally.n, tally.percent());
    }
    println!("{:<8} {:>5} {:>8.1}%", "overall", total.n, total.percent());
    println!("average latency with routing: {:.0} ms", mean(&routed_ms));
    if args.planner_only {
        println!(
            "average latency, planner only: {:.0} ms",
            mean(&planner_only_ms)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Longest lead-up [`world_where_runnable`] looks for.
const LEAD_UP_CALLS: usize = 3;

/// `world` with the facts that the shortest lead-up (at most [`LEAD_UP_CALLS`] calls,
/// found breadth first) to `step` leaves, so that `step` can run; `None` when none is
/// found.
fn world_where_runnable(world: &World, step: &PlanStep) -> Option<World> {
    use drom_planner::semantics::{check, fact_text, state_after};
    let calls: Vec<PlanStep> = world
        .available()
        .into_iter()
        .flat_map(|skill| {
            let action = skill.signature.id.clone();
            match skill.signature.params.first() {
                None => vec![PlanStep {
                    action,
                    object: None,
                }],
                Some((_, kind)) => world
                    .scene
                    .of_kind(kind)
                    .map(|object| PlanStep {
                        action: action.clone(),
                        object: Some(object.id.0.clone()),
                    })
                    .collect(),
            }
        })
        .collect();
    let mut frontier: Vec<Vec<PlanStep>> = vec![Vec::new()];
    for length in 0..=LEAD_UP_CALLS {
        let mut next = Vec::new();
        for lead_up in frontier {
            let mut plan = lead_up.clone();
            plan.push(step.clone());
            if check(world, &plan).is_ok() {
                let facts = state_after(world, &lead_up).ok()?;
                let mut prepared = world.clone();
                prepared.facts = facts.iter().map(fact_text).collect();
                return Some(prepared);
            }
            if length == LEAD_UP_CALLS {
                continue;
            }
            for call in &calls {
                let mut longer = lead_up.clone();
                longer.push(call.clone());
                if check(world, &longer).is_ok() {
                    next.push(longer);
                }
            }
        }
        frontier = next;
    }
    None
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
    /// Task kinds to run (default: the paper's stack, hide, clean_up).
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

/// The router's single skill call, when it can run alone here: every argument found, of
/// the kind its slot takes, and its requirements met in `world`. Otherwise the planner decides: the router knows
/// words, not state, and "put the red cube in the drawer" routes to place_in_drawer,
/// which needs the cube in the hand and the drawer open.
fn runnable_step(classified: &Classified, world: &World) -> Option<PlanStep> {
    let Route::Skill { skill } = &classified.routing.decision else {
        return None;
    };
    let mut found = Vec::new();
    for argument in classified.args.values() {
        match argument {
            Argument::Found(id) => found.push(id.clone()),
            Argument::Missing | Argument::Ambiguous(_) => return None,
        }
    }
    let step = PlanStep {
        action: skill.clone(),
        object: found.into_iter().next(),
    };
    // The words may name an object of the wrong kind ("… in the drawer" for a cube).
    let item = drom_core::plan::PlanItem::Step(step.clone());
    let valid = world.validate(std::slice::from_ref(&item)).is_ok();
    (valid && drom_planner::semantics::check(world, std::slice::from_ref(&step)).is_ok())
        .then_some(step)
}

/// How far `open_drawer` pulls the drawer towards the robot (its demos pull 0.22 m).
const DRAWER_OPEN_TRAVEL_M: f64 = 0.22;
/// Cube centres stay this far towards the robot from the open drawer's handle: a hand
/// gripping a cube reaches 10.4 cm from it at the handle's height (the palm's 20 × 6 cm
/// turned any way), the bar is 1 cm thick, and 1.5 cm is left for the model's error. At
/// 8 cm the palm's corner met the open handle when the cube stood at the limit turned
/// about 50° (2 of 30 requests: the cube pushed 5 cm away).
const DRAWER_CLEARANCE_M: f64 = 0.13;
/// Cubes no plan names wait in a row on the robot's left, beyond every skill's range.
const PARKING_Y_M: f64 = 0.45;
/// Neighbouring cubes at least this far apart leave room for the open fingers (8 cm).
const CUBE_SPACING_M: f64 = 0.09;

/// Places the cubes `named` at random, 9 cm or more apart, where pick_cube's range says
/// cubes lie (x 0.30–0.50 m, y ±0.10 m when that skill is absent), in front of the
/// drawer's sweep when a plan opens it; parks the scene's other cubes in a row on the
/// robot's left, so they neither crowd the named ones nor stand in a skill's way.
fn scatter_cubes(
    scene: &mut SceneFile,
    loaded: &Loaded,
    seed: u64,
    named: &BTreeSet<String>,
    opens_drawer: bool,
) -> anyhow::Result<()> {
    let range = loaded
        .skills
        .skills
        .iter()
        .find(|s| s.spec.id.0 == "pick_cube")
        .and_then(|s| s.spec.augmentation.ranges.first().cloned().flatten());
    let (x, y) = range.map_or(([0.30, 0.50], [-0.10, 0.10]), |r| (r.x, r.y));
    place_cubes(scene, x, y, seed, named, opens_drawer)
}

fn place_cubes(
    scene: &mut SceneFile,
    x: [f64; 2],
    y: [f64; 2],
    seed: u64,
    named: &BTreeSet<String>,
    opens_drawer: bool,
) -> anyhow::Result<()> {
    use rand::{Rng, SeedableRng};
    // In the drawer's frame (x towards the robot) a cube must lie beyond the open handle
    // and the clearance, whatever the drawer's yaw.
    let drawer = scene
        .scene
        .of_kind("drawer")
        .next()
        .filter(|_| opens_drawer)
        .map(|d| d.pose);
    let clear_of_drawer = |spot: [f64; 2]| {
        drawer.is_none_or(|d| {
            let (dx, dy) = (spot[0] - d.position[0], spot[1] - d.position[1]);
            dx * d.yaw_rad.cos() + dy * d.yaw_rad.sin() >= DRAWER_OPEN_TRAVEL_M + DRAWER_CLEARANCE_M
        })
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let named_count = scene
        .scene
        .objects
        .iter()
        .filter(|o| o.kind == "cube" && named.contains(&o.id.0))
        .count();
    // Whole layouts are drawn until one fits: cube by cube, an early cube in the middle
    // can leave no room for the last.
    let spots = (0..200)
        .find_map(|_| {
            let mut placed: Vec<[f64; 2]> = Vec::with_capacity(named_count);
            for _ in 0..named_count {
                let spot = (0..200).find_map(|_| {
                    let candidate = [rng.random_range(x[0]..x[1]), rng.random_range(y[0]..y[1])];
                    (clear_of_drawer(candidate)
                        && placed.iter().all(|p| {
                            (p[0] - candidate[0]).hypot(p[1] - candidate[1]) >= CUBE_SPACING_M
                        }))
                    .then_some(candidate)
                })?;
                placed.push(spot);
            }
            Some(placed)
        })
        .with_context(|| {
            format!(
                "no room for {named_count} cubes {:.0} cm apart in x {:.2}..{:.2}, y {:.2}..{:.2}{}",
                CUBE_SPACING_M * 1e2,
                x[0],
                x[1],
                y[0],
                y[1],
                if drawer.is_some() {
                    format!(
                        ", {:.0} cm in front of the open drawer's handle",
                        DRAWER_CLEARANCE_M * 1e2
                    )
                } else {
                    String::new()
                }
            )
        })?;
    let mut spots = spots.into_iter();
    let mut parked = 0usize;
    for object in scene.scene.objects.iter_mut().filter(|o| o.kind == "cube") {
        let spot = if named.contains(&object.id.0) {
            spots.next()
        } else {
            None
        };
        match spot {
            Some(spot) => {
                object.pose.position = [spot[0], spot[1], 0.0];
                object.pose.yaw_rad = rng.random_range(0.0..std::f64::consts::FRAC_PI_2);
            }
            None => {
                object.pose.position = [0.20 + CUBE_SPACING_M * parked as f64, PARKING_Y_M, 0.0];
                object.pose.yaw_rad = 0.0;
                parked += 1;
            }
        }
    }
    Ok(())
}

/// Moves the scene's drawer to a pose drawn from the drawer skills' range (open_drawer's
/// `augmentation.objects.drawer`, its height kept), so requests do not all meet it at one
/// pose; without a drawer or that range nothing changes.
fn place_drawer(scene: &mut SceneFile, loaded: &Loaded, seed: u64) {
    use rand::{Rng, SeedableRng};
    let Some(range) = loaded
        .skills
        .get("open_drawer")
        .and_then(|s| s.spec.augmentation.ranges.first().cloned().flatten())
    else {
        return;
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x00d7_a3e5);
    let mut draw = |interval: [f64; 2]| {
        if interval[1] > interval[0] {
            rng.random_range(interval[0]..interval[1])
        } else {
            interval[0]
        }
    };
    let (x, y, yaw) = (draw(range.x), draw(range.y), draw(range.yaw_rad));
    for object in scene
        .scene
        .objects
        .iter_mut()
        .filter(|o| o.kind == "drawer")
    {
        object.pose.position[0] = x;
        object.pose.position[1] = y;
        object.pose.yaw_rad = yaw;
    }
}

/// `drom eval tasks`: long-horizon requests end to end in the simulator: route, plan,
/// compile, check, and every step executed and judged. The paper's Table
/// `tab:drom_performance`.
pub fn eval_tasks(cli: &Cli, args: &EvalTasksArgs) -> anyhow::Result<ExitCode> {
    let base = load_scene(&args.scene)?;
    let loaded = load(cli)?;
    let kinds: Vec<String> = if args.tasks.is_empty() {
        ["stack", "hide", "clean_up"].map(String::from).to_vec()
    } else {
        args.tasks.clone()
    };
    let mut cases: Vec<PlannerCase> = read_planner_cases(&args.data, &base)?
        .into_iter()
        .filter(|case| kinds.contains(&case.task))
        .collect();
    if let Some(limit) = args.limit {
        cases.truncate(limit);
    }
    if cases.is_empty() {
        bail!(
            "no lines of kinds {} in {}",
            kinds.join(", "),
            args.data.display()
        );
    }
    let spec = loaded
        .robots
        .get(&args.robot)
        .with_context(|| format!("no robot `{}`", args.robot))?;
    let mut robot = crate::sim::open_robot(spec)?;
    let ready = crate::diffusion::ready(cli, &args.model)
        .context("running tasks needs a trained diffusion model (`drom train`)")?;
    let mut source = crate::sim::diffusion_source(ready, 10);
    let mut router_args = args.router.clone();
    router_args.objects = base.scene.objects.iter().map(|o| o.id.0.clone()).collect();
    let language = prepare(cli, &router_args)?;
    let planner = planner(&args.llm)?;
    let guide = LanguageGuide::load(&loaded)?;
    let host = script_host(&loaded);
    let mut tallies: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let bar = if cli.json {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(cases.len() as u64)
    };
    for (index, case) in cases.iter().enumerate() {
        let mut scene = case.scene.clone();
        let gold = case.gold.as_deref().unwrap_or_default();
        let mut named: BTreeSet<String> = gold
            .iter()
            .flatten()
            .filter_map(|step| step.object.clone())
            .collect();
        if gold.is_empty() {
            named = scene.scene.objects.iter().map(|o| o.id.0.clone()).collect();
        }
        let opens_drawer = gold
            .iter()
            .flatten()
            .any(|step| step.action == "open_drawer");
        // A drawer drawn where the cubes cannot fit in front of it is drawn again.
        let placement_seed = args.placement_seed * 1_000_003 + index as u64;
        let mut placed = Err(anyhow::anyhow!("no layout tried"));
        for attempt in 0..50u64 {
            if !args.fixed_drawer {
                place_drawer(&mut scene, &loaded, placement_seed + attempt * 7_777);
            }
            placed = scatter_cubes(&mut scene, &loaded, placement_seed, &named, opens_drawer);
            if placed.is_ok() || args.fixed_drawer {
                break;
            }
        }
        placed.with_context(|| format!("placing the cubes of \"{}\"", case.text))?;
        let world = world(&loaded, &scene);
        let classified = language.classify(&case.text)?;
        let script = match runnable_step(&classified, &world) {
            Some(step) => {
                let header = Header {
                    request: case.text.clone(),
                    planner: "router".to_string(),
                    thinking: None,
                    planned_at: now_utc(),
                };
                let items = [drom_core::plan::PlanItem::Step(step)];
                Some(to_script(&header, &Body::Items(&items)))
            }
            None => script_of(&planner.plan(&case.text, &world, Some(&guide))?, &case.text),
        };
        let crate::sim::Prepared {
            success,
            steps,
            failure,
        } = match script {
            None => crate::sim::Prepared::failed("refused or no plan"),
            Some(script) => match host.check("task.rhai", &script, &scene.scene) {
                Err(failed) => crate::sim::Prepared::failed(&failed.to_string()),
                Ok(checked) => {
                    crate::sim::reset_to_scene(&mut robot, &scene)?;
                    let executor = drom_host::executor::RobotExecutor::new(
                        robot,
                        loaded.skills.skills.clone(),
                        source,
                    )
                    .map_err(|e| anyhow!(e))?;

                    let (executor, result) = host.run(&checked, executor);
                    let steps: Vec<String> = executor
                        .log
                        .iter()
                        .map(|e| {
                            format!(
                                "{} {}",
                                e.call.display(),
                                if e.outcome.success { "ok" } else { "failed" }
                            )
                        })
                        .collect();
                    let failure = match &result {
                        Ok(_) => executor
                            .log
                            .iter()
                            .find(|e| !e.outcome.success)
                            .map(|e| format!("{}: {}", e.call.display(), e.outcome.detail)),
                        Err(error) => Some(error.to_string()),
                    };
                    (robot, source) = executor.into_parts();
                    crate::sim::Prepared {
                        success: failure.is_none(),
                        steps,
                        failure,
                    }
                }
            },
        };
        let tally = tallies.entry(case.task.clone()).or_default();
        tally.0 += 1;
        tally.1 += usize::from(success);
        if cli.json {
            println!(
                "{}",
                json!({"text": case.text, "task": case.task, "success": success, "steps": steps, "failure": failure,
                       "objects": scene.scene.objects.iter().map(|o| json!({"id": o.id.0, "pose": [o.pose.position[0], o.pose.position[1], o.pose.position[2], o.pose.yaw_rad.to_degrees()]})).collect::<Vec<_>>()})
            );
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if !cli.json {
        println!("{:<10} {:>5} {:>10}", "task", "n", "success %");
        for (task, (n, ok)) in &tallies {
            println!(
                "{task:<10} {n:>5} {:>10.1}",
                100.0 * *ok as f64 / (*n).max(1) as f64
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn root() -> std::path::PathBuf {
        std::path::Path::new(
            &*std::env::var("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
        )
        .join("../..")
    }

    fn table() -> SceneFile {
        load_scene(&root().join("scenes/table.yaml")).unwrap()
    }

    fn lab_world() -> World {
        let root = root();
        let robots = drom_core::robot::load_robots(&root.join("robots"));
        let skills = drom_core::skill::load_skills(&root.join("skills"), &robots);
        let specs: Vec<_> = skills.skills.iter().map(|s| s.spec.clone()).collect();
        World::new(&specs, &load_scene(&root.join("scenes/lab.yaml")).unwrap())
    }

    #[test]
    fn a_single_skill_request_is_judged_where_its_skill_can_run() {
        let world = lab_world();
        let facts = |action: &str, object: Option<&str>| {
            let step = PlanStep {
                action: action.into(),
                object: object.map(String::from),
            };
            let mut facts = world_where_runnable(&world, &step).unwrap().facts;
            facts.sort();
            facts
        };
        assert_eq!(facts("pick_cube", Some("red")), ["hand_empty"]);
        assert_eq!(facts("open_drawer", None), ["handle_grasped"]);
        assert_eq!(facts("place_battery", None), ["holding_battery"]);
        // The cube taken first is not the one to stack on.
        let stack = facts("stack_cube", Some("red"));
        assert!(
            stack.len() == 1 && stack[0].starts_with("holding(") && stack[0] != "holding(red)",
            "{stack:?}"
        );
        let drawer = facts("place_in_drawer", None);
        assert!(drawer.contains(&"drawer_open".to_string()), "{drawer:?}");
        assert!(
            drawer.iter().any(|f| f.starts_with("holding(")),
            "{drawer:?}"
        );
    }

    #[test]
    fn named_cubes_are_spread_in_range_and_out_of_the_open_drawers_way() {
        let named: BTreeSet<String> = ["red", "blue", "green"].map(String::from).into();
        for seed in 0..20 {
            let mut scene = table();
            place_cubes(&mut scene, [0.30, 0.50], [-0.10, 0.10], seed, &named, true).unwrap();
            let cubes: Vec<_> = scene.scene.of_kind("cube").collect();
            let placed: Vec<_> = cubes.iter().filter(|c| named.contains(&c.id.0)).collect();
            assert_eq!(placed.len(), 3);
            for cube in &placed {
                let [x, y, _] = cube.pose.position;
                // The drawer's handle comes to x 0.48 when open; 13 cm clearance.
                assert!(
                    (0.30..=0.35 + 1e-9).contains(&x) && (-0.10..=0.10).contains(&y),
                    "{x} {y}"
                );
            }
            for (i, a) in placed.iter().enumerate() {
                for b in &placed[i + 1..] {
                    let (pa, pb) = (a.pose.position, b.pose.position);
                    assert!((pa[0] - pb[0]).hypot(pa[1] - pb[1]) >= CUBE_SPACING_M);
                }
            }
            for cube in cubes.iter().filter(|c| !named.contains(&c.id.0)) {
                assert_eq!(
                    cube.pose.position[1], PARKING_Y_M,
                    "{} is parked",
                    cube.id.0
                );
            }
        }
    }

    #[test]
    fn a_turned_drawer_keeps_the_cubes_in_front_of_its_open_handle_in_its_own_frame() {
        let named: BTreeSet<String> = ["red", "blue"].map(String::from).into();
        let mut fitted = 0;
        for seed in 0..20 {
            let mut scene = table();
            for object in scene
                .scene
                .objects
                .iter_mut()
                .filter(|o| o.kind == "drawer")
            {
                object.pose.position = [0.76, 0.10, 0.12];
                object.pose.yaw_rad = 160f64.to_radians();
            }
            if place_cubes(&mut scene, [0.30, 0.50], [-0.10, 0.10], seed, &named, true).is_err() {
                continue;
            }
            fitted += 1;
            let drawer = scene.scene.of_kind("drawer").next().unwrap().pose;
            for id in &named {
                let p = scene.scene.find(id).unwrap().pose.position;
                let (dx, dy) = (p[0] - drawer.position[0], p[1] - drawer.position[1]);
                let ahead = dx * drawer.yaw_rad.cos() + dy * drawer.yaw_rad.sin();
                assert!(ahead >= 0.35 - 1e-9, "{id} only {ahead:.3} m in front");
            }
        }
        assert!(
            fitted > 10,
            "two cubes fitted in front in {fitted} of 20 layouts"
        );
    }

    #[test]
    fn without_the_drawer_the_whole_range_is_used_and_overcrowding_is_an_error() {
        let named: BTreeSet<String> = ["red", "blue"].map(String::from).into();
        let reach = (0..40)
            .map(|seed| {
                let mut scene = table();
                place_cubes(&mut scene, [0.30, 0.50], [-0.10, 0.10], seed, &named, false).unwrap();
                scene.scene.find("red").unwrap().pose.position[0]
            })
            .fold(0.0, f64::max);
        assert!(reach > 0.42, "red never placed beyond x {reach}");
        let all: BTreeSet<String> = table()
            .scene
            .objects
            .iter()
            .map(|o| o.id.0.clone())
            .collect();
        let mut scene = table();
        let error =
            place_cubes(&mut scene, [0.30, 0.34], [-0.02, 0.02], 0, &all, false).unwrap_err();
        assert!(error.to_string().contains("no room for 7 cubes"), "{error}");
    }
}
