//! `drom train`, `drom generate` and `drom eval kinematic`: the diffusion model from the
//! command line.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use burn::prelude::Device;
use drom_core::skill::Skill;
use drom_core::{ObjectPose, Pose};
use drom_dataset::drom_home;
use drom_diffusion::{EpochRecord, TrainObserver};
use drom_language::Encoder;
use drom_session::{GenerateRequest, Home, Known, Served, Start, TrainJob, Trained};
use indicatif::ProgressBar;
use serde_json::json;
use signal_hook::consts::SIGINT;

use crate::Cli;
use crate::load::{load_reporting, progress_bar};
use drom_plot::{Curve, GREY, PALETTE};

#[derive(clap::Args, Clone)]
pub struct ModelArgs {
    /// Checkpoint directory (default: `$DROM_HOME/models/diffusion/default`; to read, the
    /// release checkpoint `models/diffusion/release` shipped with the code when that has
    /// none).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Compute device: `cpu`, or `wgpu` (in a build with `--features wgpu`).
    #[arg(long, default_value = "cpu")]
    device: String,
}

impl ModelArgs {
    fn dir(&self) -> PathBuf {
        self.model
            .clone()
            .unwrap_or_else(|| Home::from_env().served_model_dir())
    }

    /// Where `drom train` writes: `--model`, else this home's own checkpoint.
    fn train_dir(&self) -> PathBuf {
        self.model
            .clone()
            .unwrap_or_else(|| Home::from_env().default_model_dir())
    }

    fn device(&self) -> anyhow::Result<Device> {
        match self.device.as_str() {
            "cpu" | "flex" => Ok(Device::flex()),
            #[cfg(feature = "wgpu")]
            "wgpu" => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[cfg(not(feature = "wgpu"))]
            "wgpu" => {
                bail!("this drom was built without GPU support; rebuild with `--features wgpu`")
            }
            other => bail!("unknown device `{other}` (cpu or wgpu)"),
        }
    }
}

#[derive(clap::Args)]
pub struct TrainArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// YAML config (model, diffusion, train); default: the paper's model, fast schedule.
    #[arg(long, conflicts_with = "resume")]
    config: Option<PathBuf>,
    /// Epochs (overrides the config).
    #[arg(long)]
    epochs: Option<usize>,
    /// Stop after this long: `90s`, `5m`, `2h`.
    #[arg(long, value_parser = parse_duration)]
    time_budget: Option<Duration>,
    /// Continue the run in `--model` (weights, optimiser state, loss history): after
    /// Ctrl-C, or after a crash from its last checkpoint.
    #[arg(long)]
    resume: bool,
    /// Save the run this often while it trains (`10m`, `1h`; `0` at the end only). Each
    /// save is a new generation of `--model`, switched in by one rename; the three newest
    /// are kept. A run killed in between resumes from the last with `--resume`.
    #[arg(long, value_parser = parse_interval, default_value = "10m")]
    checkpoint_every: Interval,
    /// Training seed (overrides the config).
    #[arg(long)]
    seed: Option<u64>,
    /// Augmentation seed of the datasets (as `drom augment --seed`).
    #[arg(long, default_value_t = drom_session::DATA_SEED)]
    data_seed: u64,
    /// Build missing datasets without the simulator replay (as `drom augment --no-replay`).
    #[arg(long)]
    no_replay: bool,
    /// Start from this checkpoint's weights, config and normalisation on the current
    /// datasets, with a fresh optimiser and schedule: fine-tuning after skills changed,
    /// where `--resume` refuses.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["resume", "config"])]
    init_from: Option<PathBuf>,
    /// Peak learning rate (overrides the config or the resumed run's).
    #[arg(long, value_parser = parse_learning_rate)]
    learning_rate: Option<f64>,
    /// Decay per step of the moving average of the weights that is kept and sampled
    /// (overrides the config or the resumed run's; default 0.999, 0 keeps the raw weights).
    #[arg(long, value_name = "DECAY", value_parser = parse_ema_decay)]
    ema_decay: Option<f64>,
    /// With `--init-from`: every skill learns from its data again. By default the skills
    /// unchanged since that checkpoint keep what it does (only new or changed skills learn
    /// from their data), so a fine-tune for one new skill does not move the others.
    #[arg(long, requires = "init_from")]
    relearn_all: bool,
    /// With `--init-from`: one network for every skill. The unchanged skills are distilled
    /// into the fine-tuned network (their targets are the starting network's predictions)
    /// instead of staying served by the starting checkpoint's networks; they then drift by
    /// a few millimetres.
    #[arg(long, requires = "init_from", conflicts_with = "relearn_all")]
    one_network: bool,
}

/// A checkpoint interval; `None` for `0`.
#[derive(Clone, Copy, Debug)]
pub struct Interval(Option<Duration>);

/// `0`, or a duration as `--time-budget` takes it.
pub fn parse_interval(text: &str) -> Result<Interval, String> {
    if text.trim() == "0" {
        return Ok(Interval(None));
    }
    parse_duration(text).map(|d| Interval((!d.is_zero()).then_some(d)))
}

/// A decay of the weight average: in [0, 1), 0 meaning no average.
pub fn parse_ema_decay(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(decay) if (0.0..1.0).contains(&decay) => Ok(decay),
        _ => Err(format!(
            "`{text}` is not a decay (a number in [0, 1), e.g. 0.999; 0 turns the average off)"
        )),
    }
}

/// A learning rate: a finite number above zero.
pub fn parse_learning_rate(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(rate) if rate.is_finite() && rate > 0.0 => Ok(rate),
        _ => Err(format!(
            "`{text}` is not a learning rate (a number above 0, e.g. 1e-4)"
        )),
    }
}

pub fn parse_duration(text: &str) -> Result<Duration, String> {
    let text = text.trim();
    let (number, unit) = text
        .find(|c: char| c.is_ascii_alphabetic())
        .map_or((text, "s"), |i| (&text[..i], &text[i..]));
    let value: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a duration (try 90s, 5m, 2h)"))?;
    let scale = match unit {
        "s" => 1.0,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        _ => return Err(format!("unknown unit `{unit}` in `{text}` (s, m or h)")),
    };
    if value <= 0.0 || !value.is_finite() {
        return Err(format!("`{text}` must be positive"));
    }
    Ok(Duration::from_secs_f64(value * scale))
}

struct Bar {
    bar: ProgressBar,
    budget: Option<Duration>,
    started: Instant,
    last_loss: f32,
    /// Without a terminal the bar draws nothing; epoch lines then go to stderr as text.
    plain: bool,
    /// Set by the first Ctrl-C: the run stops after the step under way and is saved.
    interrupted: Arc<AtomicBool>,
    /// Whether the stop was announced.
    announced: AtomicBool,
}

impl Bar {
    fn line(&self, text: String) {
        if self.plain {
            eprintln!("{text}");
        } else {
            self.bar.println(text);
        }
    }
}

impl TrainObserver for Bar {
    fn should_stop(&self) -> bool {
        let stop = self.interrupted.load(Ordering::Relaxed);
        if stop && !self.announced.swap(true, Ordering::Relaxed) {
            self.line(
                "Ctrl-C: stopping after this step and saving the checkpoint (Ctrl-C again quits without saving)"
                    .to_string(),
            );
        }
        stop
    }

    fn on_start(&mut self, planned_steps: usize, parameters: usize) {
        self.bar.set_length(planned_steps as u64);
        self.line(format!(
            "training {parameters} parameters for up to {planned_steps} steps"
        ));
    }

    fn on_step(&mut self, step: usize, loss: f32, learning_rate: f64) {
        self.last_loss = if self.last_loss.is_nan() {
            loss
        } else {
            0.98 * self.last_loss + 0.02 * loss
        };
        let budget = self
            .budget
            .map(|b| {
                format!(
                    " budget {:.0}/{:.0}s",
                    self.started.elapsed().as_secs_f64(),
                    b.as_secs_f64()
                )
            })
            .unwrap_or_default();
        self.bar.set_message(format!(
            "loss {:.4} lr {learning_rate:.1e}{budget}",
            self.last_loss
        ));
        self.bar.set_position(step as u64);
    }

    fn on_epoch(&mut self, r: &EpochRecord) {
        let val = r
            .val_loss
            .map(|v| format!(" val {v:.4}"))
            .unwrap_or_default();
        self.line(format!(
            "epoch {:>4}  train {:.4}{val}  ({:.0}s)",
            r.epoch, r.train_loss, r.elapsed_s
        ));
    }
}

pub fn train_command(cli: &Cli, args: &TrainArgs) -> anyhow::Result<ExitCode> {
    let loaded = load_reporting(cli)?;
    let job = TrainJob {
        dir: args.model.train_dir(),
        device: args.model.device()?,
        config: args.config.clone(),
        epochs: args.epochs,
        time_budget: args.time_budget,
        resume: args.resume,
        seed: args.seed,
        data_seed: args.data_seed,
        replay: !args.no_replay,
        init_from: args.init_from.clone(),
        learning_rate: args.learning_rate,
        ema_decay: args.ema_decay,
        checkpoint_every: args.checkpoint_every.0,
        known: if args.relearn_all {
            Known::Relearned
        } else if args.one_network {
            Known::Distilled
        } else {
            Known::Served
        },
    };
    // The first Ctrl-C ends the run after its step and saves it; a second one quits.
    let interrupted = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register_conditional_shutdown(SIGINT, 130, Arc::clone(&interrupted))
        .context("cannot handle Ctrl-C")?;
    signal_hook::flag::register(SIGINT, Arc::clone(&interrupted))
        .context("cannot handle Ctrl-C")?;
    let bar = progress_bar(cli, 1, "training");
    let started = Instant::now();
    let mut observer = Bar {
        bar,
        budget: job.time_budget,
        started,
        last_loss: f32::NAN,
        plain: !cli.json && !std::io::stderr().is_terminal(),
        interrupted: Arc::clone(&interrupted),
        announced: AtomicBool::new(false),
    };
    // Augmenting the datasets that are missing can take minutes before the first step.
    let n_skills = loaded.skills.skills.len();
    let reported = std::sync::atomic::AtomicUsize::new(0);
    let (augment_bar, plain) = (observer.bar.clone(), observer.plain);
    let augmented = |report: &drom_dataset::SkillReport| {
        let n = reported.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        let what = match (&report.outcome, &report.manifest) {
            (drom_dataset::SkillOutcome::Generated, Some(entry)) => format!(
                "augmented: {} trajectories in {:.0} s",
                entry.n_trajectories, entry.elapsed_s
            ),
            (drom_dataset::SkillOutcome::Failed(error), _) => format!("failed: {error}"),
            _ => return,
        };
        let text = format!("dataset {n:>2}/{n_skills} {}: {what}", report.skill);
        if plain {
            eprintln!("{text}");
        } else {
            augment_bar.println(text);
        }
    };
    let note = |text: &str| eprintln!("{text}");
    let events = drom_session::TrainEvents {
        augmented: &augmented,
        note: &note,
    };
    let trained = drom_session::run_training(
        &drom_session::Home::from_env(),
        &loaded,
        &job,
        &mut observer,
        &events,
    );
    observer.bar.finish_and_clear();
    let Trained {
        manifest: ckpt,
        best_loss,
        history,
    } = trained?;
    let dir = &job.dir;
    let png = dir.join("loss.png");
    draw_losses(&png, &history).map_err(|e| anyhow!(e))?;
    if cli.json {
        println!(
            "{}",
            json!({"model": dir, "parameters": ckpt.parameters, "epochs": ckpt.epochs, "steps": ckpt.steps,
                   "stop": ckpt.stop, "train_loss": ckpt.final_train_loss, "val_loss": ckpt.final_val_loss,
                   "best_loss": best_loss, "elapsed_s": ckpt.elapsed_s})
        );
    } else {
        let val = ckpt
            .final_val_loss
            .map(|v| format!(", val {v:.4}"))
            .unwrap_or_default();
        println!(
            "trained {} parameters for {} epochs / {} steps in {:.0} s (stop: {:?}); train loss {:.4}{val}, best {best_loss:.4}",
            ckpt.parameters,
            ckpt.epochs,
            ckpt.steps,
            ckpt.elapsed_s,
            ckpt.stop,
            ckpt.final_train_loss
        );
        println!(
            "checkpoint {} (loss curve: loss.csv, loss.png)",
            dir.display()
        );
    }
    if interrupted.load(Ordering::Relaxed) {
        eprintln!(
            "interrupted and saved at step {}; continue the run with `drom train --resume --model {}`",
            ckpt.steps,
            dir.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The loss curve of a run, train and validation, on a log scale.
pub(crate) fn draw_losses(png: &Path, history: &[EpochRecord]) -> Result<(), String> {
    let points: Vec<drom_plot::LossPoint> = history
        .iter()
        .map(|r| drom_plot::LossPoint {
            epoch: r.epoch,
            train: r.train_loss,
            val: r.val_loss,
        })
        .collect();
    drom_plot::losses(png, &points).map_err(|e| format!("cannot draw {}: {e}", png.display()))
}

/// The checkpoint `args` name, checked against the skills; warns of the skills changed
/// since it was trained.
pub(crate) fn ready(cli: &Cli, args: &ModelArgs) -> anyhow::Result<Served> {
    let loaded = load_reporting(cli)?;
    let encoder = Arc::new(Encoder::load(
        &Home::from_env().minilm_dir(),
        &Device::flex(),
    )?);
    let served = Served::load(loaded, &args.dir(), &args.device()?, encoder)?;
    if !served.changed.is_empty() && !cli.json {
        eprintln!(
            "warning: changed since {} was trained: {} (retrain with `drom train`)",
            args.dir().display(),
            served.changed.join(", ")
        );
    }
    Ok(served)
}

#[derive(clap::Args)]
pub struct GenerateArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The skill to generate for.
    #[arg(long)]
    skill: String,
    /// An object pose `x,y,z,yaw_deg`, one per object the skill acts on, in its order.
    #[arg(long = "object", value_parser = parse_object)]
    objects: Vec<ObjectPose>,
    /// Start pose `x,y,z` or `x,y,z,qx,qy,qz,qw` (default: the robot's home); the gripper starts as in the skill's data.
    #[arg(long, value_parser = parse_start)]
    start: Option<Start>,
    /// Condition on this request's embedding instead of the skill's description.
    #[arg(long)]
    text: Option<String>,
    #[arg(long, default_value_t = 10)]
    n: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// DDIM steps (default: the checkpoint's).
    #[arg(long)]
    steps: Option<usize>,
    /// Sampling temperature (default: the skill's `sampling.temperature`).
    #[arg(long)]
    temperature: Option<f64>,
    /// Write the candidates as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// PNG of the candidates (default: `$DROM_HOME/plots/generate-<skill>.png`).
    #[arg(long)]
    png: Option<PathBuf>,
}

fn parse_numbers(text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|v| match v.trim().parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(format!("`{}` is not a finite number", v.trim())),
        })
        .collect()
}

fn parse_object(text: &str) -> Result<ObjectPose, String> {
    match parse_numbers(text)?.as_slice() {
        [x, y, z, yaw] => Ok(ObjectPose {
            position: [*x, *y, *z],
            yaw_rad: yaw.to_radians(),
        }),
        [x, y, z] => Ok(ObjectPose {
            position: [*x, *y, *z],
            yaw_rad: 0.0,
        }),
        _ => Err(format!("`{text}`: expected x,y,z or x,y,z,yaw_deg")),
    }
}

fn parse_start(text: &str) -> Result<Start, String> {
    match parse_numbers(text)?.as_slice() {
        [x, y, z] => Ok(Start::Position([*x, *y, *z])),
        [x, y, z, qx, qy, qz, qw] => Ok(Start::Pose(Pose::from_xyz_quat(
            [*x, *y, *z],
            [*qx, *qy, *qz, *qw],
        ))),
        _ => Err(format!("`{text}`: expected x,y,z or x,y,z,qx,qy,qz,qw")),
    }
}

pub fn generate(cli: &Cli, args: &GenerateArgs) -> anyhow::Result<ExitCode> {
    let ready = ready(cli, &args.model)?;
    if ready.registry.skills.get(&args.skill).is_none() {
        bail!(
            "no valid skill `{}` in {}",
            args.skill,
            cli.skills.display()
        );
    }
    let generated = drom_session::generate(
        &ready.registry,
        &ready.model,
        &ready.encoder,
        &GenerateRequest {
            skill: args.skill.clone(),
            objects: args.objects.clone(),
            start: args.start.unwrap_or(Start::Home),
            text: args.text.clone(),
            n: args.n,
            seed: args.seed,
            steps: args.steps,
            temperature: args.temperature,
        },
    )?;
    let (ranked, steps, elapsed, text) = (
        &generated.ranked,
        generated.steps,
        generated.elapsed,
        &generated.text,
    );
    let png = args.png.clone().unwrap_or_else(|| {
        drom_home()
            .join("plots")
            .join(format!("generate-{}.png", args.skill))
    });
    if let Some(parent) = png.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let curves: Vec<Curve> = ranked
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let color = match c.rejection {
                Some(_) => GREY,
                None => PALETTE[i % PALETTE.len()],
            };
            let values = c.waypoints.iter().map(|w| w.0).collect();
            Curve::evenly(values, color, ranked.best == Some(i))
        })
        .collect();
    let object_xy: Vec<(f64, f64)> = args
        .objects
        .iter()
        .map(|o| (o.position[0], o.position[1]))
        .collect();
    let title = format!(
        "{}: {} candidates, {} accepted (colour), best in black, {} DDIM steps",
        args.skill,
        ranked.sampled(),
        ranked.accepted(),
        steps
    );
    drom_plot::trajectories(&png, &title, &curves, &object_xy)
        .map_err(|e| anyhow!("cannot draw {}: {e}", png.display()))?;
    let body = json!({
        "skill": args.skill, "text": text, "seed": args.seed, "ddim_steps": steps,
        "elapsed_ms": elapsed.as_secs_f64() * 1e3, "best": ranked.best, "candidates": ranked.candidates,
        "png": png,
    });
    if let Some(out) = &args.out {
        drom_core::fs::atomic_write(out, serde_json::to_string_pretty(&body)?.as_bytes())
            .with_context(|| format!("cannot write {}", out.display()))?;
    }
    if cli.json {
        println!("{body}");
    } else {
        println!(
            "{} candidates for `{}` in {:.0} ms ({steps} DDIM steps); {} accepted",
            ranked.sampled(),
            args.skill,
            elapsed.as_secs_f64() * 1e3,
            ranked.accepted()
        );
        for (i, c) in ranked.candidates.iter().enumerate() {
            let goal = c.waypoints.last().map(|w| w.0).unwrap_or([0.0; 8]);
            let status = match (&c.rejection, ranked.best == Some(i)) {
                (Some(r), _) => format!("rejected: {r}"),
                (None, true) => format!("best (score {:.1} mm)", c.score.unwrap_or(0.0) * 1e3),
                (None, false) => format!("accepted (score {:.1} mm)", c.score.unwrap_or(0.0) * 1e3),
            };
            let origin = c
                .mean_of
                .map(|k| format!("  (mean of the {k} nearest the medoid)"))
                .unwrap_or_default();
            println!(
                "  #{i:<2} goal ({:.3}, {:.3}, {:.3})  {status}{origin}",
                goal[0], goal[1], goal[2]
            );
        }
        println!("wrote {}", png.display());
        if let Some(out) = &args.out {
            println!("wrote {}", out.display());
        }
    }
    Ok(crate::load::exit_code(ranked.best.is_some()))
}

#[derive(clap::Args)]
pub struct EvalKinematicArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Only these skills (repeatable).
    #[arg(long = "skill", value_name = "ID")]
    only: Vec<String>,
    /// Ground-truth trajectories per skill and workspace.
    #[arg(long, default_value_t = 10)]
    cases: usize,
    /// Candidates per call.
    #[arg(long, default_value_t = 10)]
    n: usize,
    /// Held-out seed for the ground-truth object poses (training data uses 7).
    #[arg(long, default_value_t = 2027)]
    seed: u64,
    /// Which poses: `in-range`, `expanded` (ranges widened 20% along x and y) or `both`.
    #[arg(long, default_value = "both")]
    workspace: String,
    /// DDIM steps (default: the checkpoint's).
    #[arg(long)]
    steps: Option<usize>,
    /// Sampling temperature (default: each skill's `sampling.temperature`).
    #[arg(long)]
    temperature: Option<f64>,
}

pub fn eval_kinematic(cli: &Cli, args: &EvalKinematicArgs) -> anyhow::Result<ExitCode> {
    let ready = ready(cli, &args.model)?;
    let Some(sets) = drom_eval::kinematic::workspaces(&args.workspace) else {
        bail!(
            "unknown --workspace `{}` (in-range, expanded or both)",
            args.workspace
        );
    };
    let skills: Vec<&Skill> = ready
        .registry
        .skills
        .skills
        .iter()
        .filter(|s| args.only.is_empty() || args.only.contains(&s.spec.id.0))
        .collect();
    if skills.is_empty() {
        bail!("no skill to evaluate");
    }
    let bar = progress_bar(cli, skills.len() * sets.len() * args.cases, "evaluating");
    let options = drom_eval::kinematic::KinematicOptions {
        cases: args.cases,
        n: args.n,
        seed: args.seed,
        steps: args.steps,
        temperature: args.temperature,
    };
    let reports =
        drom_eval::kinematic::kinematic(&ready, &skills, &sets, &options, &mut |label| {
            bar.set_message(label.to_string());
            bar.inc(1);
        })?;
    bar.finish_and_clear();
    if cli.json {
        let body: std::collections::BTreeMap<_, _> = reports.iter().map(|(n, r)| (n, r)).collect();
        println!("{}", serde_json::to_string(&body)?);
        return Ok(ExitCode::SUCCESS);
    }
    for (name, per_skill) in &reports {
        println!(
            "\n{name} poses ({} per skill, {} candidates each, seed {}):",
            args.cases, args.n, args.seed
        );
        println!(
            "{:<22} {:>10} {:>10} {:>10} {:>9} {:>6}",
            "skill", "goal mm", "orient °", "switch wp", "accepted", "none"
        );
        for r in per_skill {
            let switch = r
                .mean_switch_error
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "-".into());
            println!(
                "{:<22} {:>10.1} {:>10.2} {:>10} {:>8.0}% {:>6}",
                r.skill,
                r.median_goal_error_mm,
                r.median_orientation_error_deg,
                switch,
                r.accepted_fraction * 100.0,
                r.none_accepted
            );
        }
        let mut goals: Vec<f64> = per_skill.iter().map(|r| r.median_goal_error_mm).collect();
        let accepted =
            per_skill.iter().map(|r| r.accepted_fraction).sum::<f64>() / per_skill.len() as f64;
        println!(
            "{:<22} {:>10.1} {:>10} {:>10} {:>8.0}%",
            "median / mean",
            drom_diffusion::eval::median(&mut goals),
            "",
            "",
            accepted * 100.0
        );
    }
    Ok(ExitCode::SUCCESS)
}
