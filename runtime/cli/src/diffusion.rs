//! `drom train`, `drom generate` and `drom eval kinematic`: the diffusion model from the
//! command line.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use burn::prelude::Device;
use drom_core::skill::Skill;
use drom_core::{DEFAULT_HORIZON, ObjectPose, Pose, Waypoint};
use drom_dataset::{BuildOptions, Cache, Manifest, build_with, drom_home, read_dataset};
use drom_diffusion::checkpoint::{self, CHECKPOINT_FORMAT, CheckpointManifest, ServedNetworks};
use drom_diffusion::eval::{CaseResult, SkillReport, evaluate_case, summarize};
use drom_diffusion::normalize::Normalizer;
use drom_diffusion::{
    Config, DiffusionModel, EpochRecord, Keep, RankLimits, SkillConditioning, SkillMeta,
    TrainObserver, TrainOptions, TrainingSet, rank, train,
};
use drom_language::{Encoder, default_model_dir, embed_utterances};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;
use serde_json::json;

use crate::Cli;
use crate::load::{Loaded, load, print_errors};
use crate::plot::{Curve, PALETTE, draw};

#[derive(clap::Args, Clone)]
pub struct ModelArgs {
    /// Checkpoint directory (default: `$DROM_HOME/models/diffusion/default`).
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
            .unwrap_or_else(|| drom_home().join("models").join("diffusion").join("default"))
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
    /// Continue the run in `--model` (weights, optimiser state, loss history).
    #[arg(long)]
    resume: bool,
    /// Training seed (overrides the config).
    #[arg(long)]
    seed: Option<u64>,
    /// Augmentation seed of the datasets (as `drom augment --seed`).
    #[arg(long, default_value_t = 7)]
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

/// How a fine-tune treats the skills its starting checkpoint knows as they are now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Known {
    /// The starting checkpoint's networks keep serving them, unchanged; the new network
    /// learns the new or changed skills with the whole budget.
    Served,
    /// One network: their targets are the starting network's own predictions.
    Distilled,
    /// Every skill learns from its data again.
    Relearned,
}

/// Where `fitted` (the current datasets' bounds) reaches past `given` (a checkpoint's) by
/// more than 5% of the checkpoint's span, as `what low..high (checkpoint low..high)`.
fn normalisation_overflow(given: &Normalizer, fitted: &Normalizer) -> Vec<String> {
    let mut beyond = Vec::new();
    let mut check = |what: String, (low, high): (f32, f32), (data_low, data_high): (f32, f32)| {
        let margin = 0.05 * (high - low).max(1e-6);
        if data_low < low - margin || data_high > high + margin {
            beyond.push(format!(
                "{what} {data_low:.3}..{data_high:.3} (checkpoint {low:.3}..{high:.3})"
            ));
        }
    };
    for (d, axis) in ["x", "y", "z"].iter().enumerate() {
        check(
            format!("object {axis}"),
            (given.object_low[d], given.object_high[d]),
            (fitted.object_low[d], fitted.object_high[d]),
        );
    }
    for d in 0..given.dim().min(fitted.dim()) {
        check(
            format!("waypoint component {d}"),
            (given.waypoint_low[d], given.waypoint_high[d]),
            (fitted.waypoint_low[d], fitted.waypoint_high[d]),
        );
    }
    beyond
}

/// Per skill of `set`: whether the checkpoint trained on `known` has it with the same
/// folder hash. `None` when it knows all of them (a plain fine-tune) or none.
fn known_skills(set: &TrainingSet, known: &[SkillMeta]) -> Option<Vec<bool>> {
    let kept: Vec<bool> = set
        .skills
        .iter()
        .map(|s| {
            known
                .iter()
                .any(|k| k.id == s.id && k.folder_hash == s.folder_hash)
        })
        .collect();
    let fresh = kept.iter().filter(|k| !**k).count();
    (fresh > 0 && fresh < kept.len()).then_some(kept)
}

fn skill_ids(set: &TrainingSet, which: &[bool], wanted: bool) -> Vec<String> {
    set.skills
        .iter()
        .zip(which)
        .filter(|(_, w)| **w == wanted)
        .map(|(s, _)| s.id.clone())
        .collect()
}

/// Distils the skills `kept` into the fine-tune from `from` (see [`Keep`]).
fn distil_known_skills(set: &TrainingSet, kept: Vec<bool>, from: &Path) -> Keep {
    let fresh = skill_ids(set, &kept, false);
    let keep = Keep {
        kept,
        fresh_share: FRESH_SHARE,
    };
    let neighbours: Vec<&str> = set
        .skills
        .iter()
        .zip(keep.taught(set).iter().zip(&keep.kept))
        .filter(|(_, (taught, kept))| **taught && **kept)
        .map(|(s, _)| s.id.as_str())
        .collect();
    eprintln!(
        "distilling the {} skill(s) {} already knows into one network; learning from their \
         data: {}, beside the nearest phrased {} (--relearn-all retrains every skill)",
        keep.kept.len() - fresh.len(),
        from.display(),
        fresh.join(", "),
        neighbours.join(", ")
    );
    keep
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

/// Loads the MiniLM encoder and embeds each skill's description and utterances.
fn skill_conditioning(skills: &[Skill]) -> anyhow::Result<Vec<SkillConditioning>> {
    let home = drom_home();
    let encoder = Encoder::load(&default_model_dir(&home), &Device::flex())?;
    let utterances = embed_utterances(skills, &encoder, &home)?;
    let descriptions: Vec<&str> = skills.iter().map(|s| s.spec.description.as_str()).collect();
    let description_embeddings = encoder.encode_all(&descriptions, 32)?;
    let conditioning = utterances
        .into_iter()
        .zip(description_embeddings)
        .map(|((id, utterances), description)| SkillConditioning {
            id,
            description,
            utterances,
        })
        .collect();
    Ok(conditioning)
}

fn read_manifest(path: &Path) -> anyhow::Result<Manifest> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not a dataset manifest", path.display()))
}

struct Bar {
    bar: ProgressBar,
    budget: Option<Duration>,
    started: Instant,
    last_loss: f32,
    /// Without a terminal the bar draws nothing; epoch lines then go to stderr as text.
    plain: bool,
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

/// One training run: what `drom train`'s flags say, or what a dev session's `:train` asks.
pub struct TrainJob {
    pub dir: PathBuf,
    pub device: Device,
    pub config: Option<PathBuf>,
    pub epochs: Option<usize>,
    pub time_budget: Option<Duration>,
    pub resume: bool,
    pub seed: Option<u64>,
    pub data_seed: u64,
    pub replay: bool,
    pub init_from: Option<PathBuf>,
    pub learning_rate: Option<f64>,
    /// Overrides `train.ema_decay`; 0 turns the average off.
    pub ema_decay: Option<f64>,
    /// With `init_from`: what becomes of the skills unchanged since that checkpoint.
    pub known: Known,
}

/// The least share of a fine-tune's items drawn from the skills it teaches (and their
/// nearest kept skills) while it keeps the others: one new skill is about 6% of eighteen
/// skills' data, too little to learn in a ten-minute budget.
const FRESH_SHARE: f64 = 0.4;

pub fn train_command(cli: &Cli, args: &TrainArgs) -> anyhow::Result<ExitCode> {
    let loaded = load(cli)?;
    if !cli.json {
        print_errors(&loaded);
    }
    let job = TrainJob {
        dir: args.model.dir(),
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
        known: if args.relearn_all {
            Known::Relearned
        } else if args.one_network {
            Known::Distilled
        } else {
            Known::Served
        },
    };
    let bar = if cli.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(1)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{bar:30}] {pos}/{len} steps {msg} ({elapsed}, eta {eta})",
        )?
        .progress_chars("=> "),
    );
    let started = Instant::now();
    let mut observer = Bar {
        bar,
        budget: job.time_budget,
        started,
        last_loss: f32::NAN,
        plain: !cli.json && !std::io::stderr().is_terminal(),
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
    let trained = run_training(&loaded, &job, &mut observer, &augmented);
    observer.bar.finish_and_clear();
    let Trained {
        manifest: ckpt,
        best_loss,
    } = trained?;
    let dir = &job.dir;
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
    Ok(ExitCode::SUCCESS)
}

/// A finished run's checkpoint manifest and its best loss.
pub struct Trained {
    pub manifest: CheckpointManifest,
    pub best_loss: f64,
}

/// Builds what datasets are missing, trains as `job` says and writes the checkpoint.
pub fn run_training(
    loaded: &crate::load::Loaded,
    job: &TrainJob,
    observer: &mut dyn TrainObserver,
    augmented: &(dyn Fn(&drom_dataset::SkillReport) + Sync),
) -> anyhow::Result<Trained> {
    let dir = job.dir.clone();
    let device = job.device.clone();
    // A bad config is named before minutes of augmentation, not after.
    let requested_config = job
        .config
        .as_ref()
        .map(|path| -> anyhow::Result<Config> {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            Config::from_yaml(&text).with_context(|| format!("in {}", path.display()))
        })
        .transpose()?;
    let cache = Cache::new(drom_home());
    let replay = crate::sim::SimReplay {
        robots: &loaded.robots,
    };
    let report = build_with(
        &loaded.skills,
        &loaded.robots,
        &cache,
        &BuildOptions {
            seed: job.data_seed,
            horizon: DEFAULT_HORIZON,
            only: Vec::new(),
        },
        job.replay.then_some(&replay as &dyn drom_dataset::Replay),
        augmented,
    );
    if report.n_failed() > 0 {
        bail!(
            "{} skill(s) could not be augmented; run `drom augment` for details",
            report.n_failed()
        );
    }
    let dataset = read_dataset(&cache.dataset_path())?;
    let manifest = read_manifest(&cache.manifest_path())?;

    let mut init = None;
    let mut known = None;
    // Skills the resumed checkpoint leaves to other networks: they stay so.
    let mut resumed_served: Vec<String> = Vec::new();
    // Networks the starting checkpoint serves skills from besides its own.
    let mut from_serving = 0;
    let (mut config, resume) = if let Some(from) = &job.init_from {
        let (model, previous) = checkpoint::load(from, &device)
            .with_context(|| format!("cannot start from {}", from.display()))?;
        if previous.config.model.max_objects != dataset.n_objects
            || previous.config.model.horizon != dataset.horizon
        {
            bail!(
                "{} was trained on {} objects × {} waypoints, the datasets hold {} × {}; train anew",
                from.display(),
                previous.config.model.max_objects,
                previous.config.model.horizon,
                dataset.n_objects,
                dataset.horizon
            );
        }
        let fitted = Normalizer::fit(
            &dataset.trajectories,
            previous.normalizer.dim(),
            &dataset.context,
            &dataset.context_mask,
        );
        let beyond = normalisation_overflow(&previous.normalizer, &fitted);
        if !beyond.is_empty() {
            eprintln!(
                "warning: the datasets reach past {}'s normalisation, so the network sees \
                 inputs beyond those it was trained on: {} (train anew without --init-from \
                 for a normalisation that covers them)",
                from.display(),
                beyond.join("; ")
            );
        }
        known = Some(previous.skills.clone());
        from_serving = previous.served_by.len();
        init = Some((model, previous.normalizer));
        (previous.config, None)
    } else if job.resume {
        let (state, previous) = checkpoint::load_resume(&dir, &device)
            .with_context(|| format!("cannot resume from {}", dir.display()))?;
        if previous.skill_set_hash != manifest.skill_set_hash {
            bail!(
                "{} was trained on other skill data (skill-set hash differs); train anew without --resume",
                dir.display()
            );
        }
        resumed_served = previous
            .served_by
            .iter()
            .flat_map(|by| by.skills.iter().cloned())
            .collect();
        (previous.config, Some(state))
    } else {
        let mut config = requested_config.unwrap_or_else(Config::paper);
        config.model.max_objects = dataset.n_objects;
        config.model.horizon = dataset.horizon;
        (config, None)
    };
    if let Some(epochs) = job.epochs {
        config.train.epochs = epochs;
    }
    if let Some(seed) = job.seed {
        config.train.seed = seed;
    }
    if let Some(rate) = job.learning_rate {
        config.train.learning_rate = rate;
    }
    if let Some(decay) = job.ema_decay {
        config.train.ema_decay = (decay > 0.0).then_some(decay);
    }
    let conditioning = skill_conditioning(&loaded.skills.skills)?;
    let (init, normalizer) = init.unzip();
    let set = TrainingSet::with_normalizer(&dataset, &manifest, conditioning, normalizer)?;
    let kept = known.as_deref().and_then(|known| known_skills(&set, known));
    let (mut keep, mut learn_only, mut served) = (None, None, ServedNetworks::default());
    match (kept, &job.init_from, job.known) {
        (Some(kept), Some(from), Known::Served) => {
            let kept_ids = skill_ids(&set, &kept, true);
            served = checkpoint::networks_serving(from, &kept_ids)
                .with_context(|| format!("cannot keep the skills {} serves", from.display()))?;
            eprintln!(
                "the {} skill(s) {} already knows stay served by its network(s), unchanged; \
                 learning: {} (--one-network distils them into one network, --relearn-all \
                 retrains every skill)",
                kept_ids.len(),
                from.display(),
                skill_ids(&set, &kept, false).join(", ")
            );
            learn_only = Some(kept.iter().map(|k| !k).collect());
        }
        (Some(kept), Some(from), Known::Distilled) => {
            keep = Some(distil_known_skills(&set, kept, from));
        }
        _ if !resumed_served.is_empty() => {
            served = checkpoint::networks_serving(&dir, &resumed_served)?;
            learn_only = Some(
                set.skills
                    .iter()
                    .map(|s| !resumed_served.contains(&s.id))
                    .collect(),
            );
        }
        _ => {
            if let Some(from) = job.init_from.as_ref().filter(|_| from_serving > 0) {
                eprintln!(
                    "training one network for every skill from {}'s own; the {from_serving} \
                     other network(s) it serves skills from are not kept",
                    from.display()
                );
            }
        }
    }

    let options = TrainOptions {
        device,
        time_budget: job.time_budget,
        resume,
        init,
        keep,
        learn_only,
    };
    let outcome = train(&set, &config, options, observer)?;
    let last = outcome
        .history
        .last()
        .ok_or_else(|| anyhow!("training ran no epoch"))?;
    let best_loss = outcome
        .history
        .iter()
        .map(|r| r.val_loss.unwrap_or(r.train_loss))
        .fold(f64::INFINITY, f64::min);
    let ckpt = CheckpointManifest {
        format: CHECKPOINT_FORMAT,
        config: config.clone(),
        normalizer: set.normalizer.clone(),
        skills: set.skills.clone(),
        skill_set_hash: set.skill_set_hash.clone(),
        parameters: outcome.parameters,
        epochs: last.epoch + 1,
        steps: last.step,
        stop: outcome.stop,
        final_train_loss: last.train_loss,
        final_val_loss: last.val_loss,
        best_loss,
        elapsed_s: last.elapsed_s,
        served_by: checkpoint::write_served(&dir, &served)?,
    };
    checkpoint::save(
        &dir,
        &outcome.model,
        outcome.training.as_ref(),
        &outcome.optimizer,
        &outcome.history,
        &ckpt,
    )?;
    let png = dir.join("loss.png");
    draw_losses(&png, &outcome.history)
        .map_err(|e| anyhow!("cannot draw {}: {e}", png.display()))?;
    Ok(Trained {
        manifest: ckpt,
        best_loss,
    })
}

fn draw_losses(path: &Path, history: &[EpochRecord]) -> Result<(), Box<dyn std::error::Error>> {
    let _ = plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        dejavu::sans::regular(),
    );
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let values = history
        .iter()
        .flat_map(|r| std::iter::once(r.train_loss).chain(r.val_loss));
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (lo, hi) = if lo.is_finite() && lo > 0.0 {
        (lo * 0.8, hi * 1.25)
    } else {
        (1e-4, 1.0)
    };
    let epochs = history.last().map_or(1, |r| r.epoch + 1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption("diffusion loss (ε-MSE)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..epochs, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("loss")
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            history.iter().map(|r| (r.epoch as f64 + 1.0, r.train_loss)),
            &PALETTE[0],
        ))?
        .label("train")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[0]));
    if history.iter().any(|r| r.val_loss.is_some()) {
        chart
            .draw_series(LineSeries::new(
                history
                    .iter()
                    .filter_map(|r| r.val_loss.map(|v| (r.epoch as f64 + 1.0, v))),
                &PALETTE[1],
            ))?
            .label("validation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[1]));
    }
    chart.configure_series_labels().border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

/// A loaded model checked against the registry.
pub(crate) struct Ready {
    pub(crate) loaded: Loaded,
    pub(crate) model: DiffusionModel,
    pub(crate) encoder: Arc<Encoder>,
}

pub(crate) fn ready(cli: &Cli, args: &ModelArgs) -> anyhow::Result<Ready> {
    let loaded = load(cli)?;
    if !cli.json {
        print_errors(&loaded);
    }
    let encoder = Arc::new(Encoder::load(
        &default_model_dir(&drom_home()),
        &Device::flex(),
    )?);
    ready_from(loaded, &args.dir(), args.device()?, encoder, !cli.json)
}

/// The checkpoint in `dir` for the skills of `loaded`, on `device`, with the sentence
/// encoder that embeds requests; `warn` prints the skills changed since it was trained.
pub(crate) fn ready_from(
    loaded: Loaded,
    dir: &Path,
    device: Device,
    encoder: Arc<Encoder>,
    warn: bool,
) -> anyhow::Result<Ready> {
    let model = checkpoint::load_model(dir, &device)?;
    let registry: Vec<(String, String)> = loaded
        .skills
        .skills
        .iter()
        .map(|s| (s.spec.id.0.clone(), s.content_hash.clone()))
        .collect();
    let diff = checkpoint::check_skill_set(&model.manifest, dir, &registry)?;
    if !diff.changed.is_empty() && warn {
        eprintln!(
            "warning: changed since {} was trained: {} (retrain with `drom train`)",
            dir.display(),
            diff.changed.join(", ")
        );
    }
    Ok(Ready {
        loaded,
        model,
        encoder,
    })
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
    start: Option<Waypoint>,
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

fn parse_start(text: &str) -> Result<Waypoint, String> {
    match parse_numbers(text)?.as_slice() {
        [x, y, z] => Ok(Waypoint([*x, *y, *z, f64::NAN, 0.0, 0.0, 0.0, -1.0])),
        [x, y, z, qx, qy, qz, qw] => {
            let pose = Pose::from_xyz_quat([*x, *y, *z], [*qx, *qy, *qz, *qw]);
            Ok(Waypoint::from_pose(&pose, -1.0))
        }
        _ => Err(format!("`{text}`: expected x,y,z or x,y,z,qx,qy,qz,qw")),
    }
}

pub fn generate(cli: &Cli, args: &GenerateArgs) -> anyhow::Result<ExitCode> {
    let ready = ready(cli, &args.model)?;
    let skill = ready.loaded.skills.get(&args.skill).ok_or_else(|| {
        anyhow!(
            "no valid skill `{}` in {}",
            args.skill,
            cli.skills.display()
        )
    })?;
    let robot = ready
        .loaded
        .robots
        .get(&skill.spec.robot)
        .ok_or_else(|| anyhow!("robot `{}` is not loaded", skill.spec.robot))?;
    // The skill's data says how the gripper starts (a stack starts holding the cube).
    let gripper = ready
        .model
        .skill(&args.skill)?
        .gripper_pattern
        .first()
        .map_or(-1.0, |&g| f64::from(g));
    let home = Waypoint::from_pose(&robot.home, gripper);
    let start = match args.start {
        // Position only: keep the home orientation.
        Some(w) if w.0[3].is_nan() => Waypoint([
            w.0[0], w.0[1], w.0[2], home.0[3], home.0[4], home.0[5], home.0[6], gripper,
        ]),
        Some(mut w) => {
            w.0[7] = gripper;
            w
        }
        None => home,
    };
    let text = args
        .text
        .clone()
        .unwrap_or_else(|| skill.spec.description.clone());
    let embedding = ready
        .encoder
        .encode(&[text.as_str()])?
        .pop()
        .ok_or_else(|| anyhow!("the encoder returned nothing"))?;
    let started = Instant::now();
    let steps = args
        .steps
        .unwrap_or(ready.model.manifest.config.diffusion.ddim_steps);
    let temperature = match args.temperature {
        Some(t) => t,
        None => ready
            .loaded
            .skills
            .get(&args.skill)
            .map_or(1.0, |s| s.spec.sampling.temperature),
    };
    let options = drom_diffusion::SampleOptions {
        ddim_steps: Some(steps),
        temperature,
    };
    let trajectories = ready.model.sample_with(
        &args.skill,
        &embedding,
        &args.objects,
        &start,
        args.n,
        args.seed,
        &options,
    )?;
    let elapsed = started.elapsed();
    let meta = ready.model.skill(&args.skill)?;
    let ranked = rank(trajectories, &RankLimits::for_skill(meta, robot.workspace));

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
        .map(|(i, c)| Curve {
            t: (0..c.waypoints.len())
                .map(|j| j as f64 / (c.waypoints.len().max(2) - 1) as f64)
                .collect(),
            values: c.waypoints.iter().map(|w| w.0).collect(),
            color: if c.rejection.is_some() {
                RGBColor(190, 190, 190)
            } else {
                PALETTE[i % PALETTE.len()]
            },
            demo: ranked.best == Some(i),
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
    draw(&png, &title, &curves, &object_xy)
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
    Ok(if ranked.best.is_some() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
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

/// The skill with every object range widened by `factor` along x and y about its centre.
fn widened(skill: &Skill, factor: f64) -> Skill {
    let mut skill = skill.clone();
    let widen = |r: &mut [f64; 2]| {
        let (c, h) = (0.5 * (r[0] + r[1]), 0.5 * (r[1] - r[0]) * factor);
        *r = [c - h, c + h];
    };
    for demo in &mut skill.demos {
        for range in &mut demo.ranges {
            widen(&mut range.x);
            widen(&mut range.y);
        }
    }
    for range in skill.spec.augmentation.ranges.iter_mut().flatten() {
        widen(&mut range.x);
        widen(&mut range.y);
    }
    skill
}

pub fn eval_kinematic(cli: &Cli, args: &EvalKinematicArgs) -> anyhow::Result<ExitCode> {
    let ready = ready(cli, &args.model)?;
    let sets: Vec<(&str, f64)> = match args.workspace.as_str() {
        "in-range" => vec![("in-range", 1.0)],
        "expanded" => vec![("expanded", 1.2)],
        "both" => vec![("in-range", 1.0), ("expanded", 1.2)],
        other => bail!("unknown --workspace `{other}` (in-range, expanded or both)"),
    };
    let skills: Vec<&Skill> = ready
        .loaded
        .skills
        .skills
        .iter()
        .filter(|s| args.only.is_empty() || args.only.contains(&s.spec.id.0))
        .collect();
    if skills.is_empty() {
        bail!("no skill to evaluate");
    }
    let descriptions: Vec<&str> = skills.iter().map(|s| s.spec.description.as_str()).collect();
    let embeddings = ready.encoder.encode_all(&descriptions, 32)?;
    let bar = if cli.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((skills.len() * sets.len() * args.cases) as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} evaluating [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
        )?
        .progress_chars("=> "),
    );
    let mut reports: Vec<(String, Vec<SkillReport>)> = Vec::new();
    for (name, factor) in &sets {
        let mut per_skill = Vec::new();
        for (skill, embedding) in skills.iter().zip(&embeddings) {
            bar.set_message(format!("{name} {}", skill.spec.id));
            let robot = ready
                .loaded
                .robots
                .get(&skill.spec.robot)
                .ok_or_else(|| anyhow!("robot `{}` is not loaded", skill.spec.robot))?;
            let mut truth_skill = widened(skill, *factor);
            truth_skill.spec.augmentation.count = args.cases;
            let truth = drom_dmp::augment_skill(
                &truth_skill,
                &robot.workspace,
                &drom_dmp::AugmentOptions {
                    seed: args.seed,
                    horizon: ready.model.manifest.config.model.horizon,
                },
            )
            .with_context(|| format!("ground truth for `{}`", skill.spec.id))?;
            let meta = ready.model.skill(&skill.spec.id.0)?;
            let limits = RankLimits::for_skill(meta, robot.workspace);
            let mut results: Vec<CaseResult> = Vec::new();
            for (i, (trajectory, objects)) in
                truth.trajectories.iter().zip(&truth.contexts).enumerate()
            {
                let options = drom_diffusion::SampleOptions {
                    ddim_steps: args.steps,
                    temperature: args.temperature.unwrap_or(skill.spec.sampling.temperature),
                };
                let candidates = ready.model.sample_with(
                    &skill.spec.id.0,
                    embedding,
                    objects,
                    trajectory.first(),
                    args.n,
                    args.seed.wrapping_add(i as u64),
                    &options,
                )?;
                let ranked = rank(candidates, &limits);
                results.extend(evaluate_case(&ranked, trajectory.waypoints()));
                bar.inc(1);
            }
            per_skill.push(summarize(&skill.spec.id.0, &results));
        }
        reports.push((name.to_string(), per_skill));
    }
    bar.finish_and_clear();
    if cli.json {
        let body: serde_json::Map<String, serde_json::Value> = reports
            .iter()
            .map(|(name, r)| (name.clone(), json!(r)))
            .collect();
        println!("{}", serde_json::Value::Object(body));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn normalizer(object_x_high: f32) -> Normalizer {
        Normalizer {
            waypoint_low: vec![0.0, -0.5, 0.0],
            waypoint_high: vec![1.0, 0.5, 0.8],
            object_low: [0.30, -0.12, 0.0],
            object_high: [object_x_high, 0.52, 0.16],
        }
    }

    #[test]
    fn data_past_a_checkpoints_normalisation_is_named_and_data_inside_is_not() {
        let checkpoint = normalizer(0.70);
        assert!(normalisation_overflow(&checkpoint, &normalizer(0.70)).is_empty());
        // Within 5% of the span (0.40 m): not worth a warning.
        assert!(normalisation_overflow(&checkpoint, &normalizer(0.71)).is_empty());
        let beyond = normalisation_overflow(&checkpoint, &normalizer(0.76));
        assert_eq!(beyond, ["object x 0.300..0.760 (checkpoint 0.300..0.700)"]);
    }
}
