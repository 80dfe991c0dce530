//! Training orchestration: datasets built where missing, a fresh run, a resumed one or a
//! fine-tune from another checkpoint (its known skills served by their networks,
//! distilled into one, or relearned), and the checkpoint written.

use std::path::{Path, PathBuf};
use std::time::Duration;

use burn::prelude::Device;
use drom_core::DEFAULT_HORIZON;
use drom_core::skill::Skill;
use drom_dataset::{BuildOptions, Cache, Manifest, build_with, read_dataset};
use drom_diffusion::checkpoint::{self, CHECKPOINT_FORMAT, CheckpointManifest, ServedNetworks};
use drom_diffusion::normalize::Normalizer;
use drom_diffusion::{
    Config, EpochRecord, Keep, SkillConditioning, SkillMeta, TrainObserver, TrainOptions,
    TrainOutcome, TrainingSet, train,
};
use drom_language::{Encoder, embed_utterances};

use crate::{Home, Registry, SessionError};

/// Turns any error into a [`SessionError::Training`] that says what was being done.
trait Context<T> {
    fn context(self, what: impl FnOnce() -> String) -> Result<T, SessionError>;
}

impl<T, E: std::fmt::Display> Context<T> for Result<T, E> {
    fn context(self, what: impl FnOnce() -> String) -> Result<T, SessionError> {
        self.map_err(|e| SessionError::Training(format!("{}: {e}", what())))
    }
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
fn distil_known_skills(
    set: &TrainingSet,
    kept: Vec<bool>,
    from: &Path,
    note: &dyn Fn(&str),
) -> Keep {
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
    note(&format!(
        "distilling the {} skill(s) {} already knows into one network; learning from their \
         data: {}, beside the nearest phrased {} (--relearn-all retrains every skill)",
        keep.kept.len() - fresh.len(),
        from.display(),
        fresh.join(", "),
        neighbours.join(", ")
    ));
    keep
}

/// Loads the MiniLM encoder and embeds each skill's description and utterances.
fn skill_conditioning(
    home: &Home,
    skills: &[Skill],
) -> Result<Vec<SkillConditioning>, SessionError> {
    let encoder = Encoder::load(&home.minilm_dir(), &Device::flex())?;
    let utterances = embed_utterances(skills, &encoder, home.path())?;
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

fn read_manifest(path: &Path) -> Result<Manifest, SessionError> {
    let bytes = std::fs::read(path).context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_slice(&bytes)
        .context(|| format!("{} is not a dataset manifest", path.display()))
}

/// One training run: what `drom train`'s flags say, or what a dev session's `:train` asks.
pub struct TrainJob {
    /// Where the checkpoint is written (and resumed from).
    pub dir: PathBuf,
    /// The compute device.
    pub device: Device,
    /// A YAML config; the paper's when absent.
    pub config: Option<PathBuf>,
    /// Overrides `train.epochs`.
    pub epochs: Option<usize>,
    /// Stop after this long.
    pub time_budget: Option<Duration>,
    /// Continue the run in `dir`.
    pub resume: bool,
    /// Overrides `train.seed`.
    pub seed: Option<u64>,
    /// The datasets' augmentation seed.
    pub data_seed: u64,
    /// Build missing datasets with the simulator replay.
    pub replay: bool,
    /// Start from this checkpoint's weights, config and normalisation.
    pub init_from: Option<PathBuf>,
    /// Overrides `train.learning_rate`.
    pub learning_rate: Option<f64>,
    /// Overrides `train.ema_decay`; 0 turns the average off.
    pub ema_decay: Option<f64>,
    /// With `init_from`: what becomes of the skills unchanged since that checkpoint.
    pub known: Known,
    /// Save the run's state this often while it trains (each save a new generation of
    /// `dir`, so `--resume` after a kill loses at most this long); `None`: at the end only.
    pub checkpoint_every: Option<Duration>,
}

/// The least share of a fine-tune's items drawn from the skills it teaches (and their
/// nearest kept skills) while it keeps the others: one new skill is about 6% of eighteen
/// skills' data, too little to learn in a ten-minute budget.
const FRESH_SHARE: f64 = 0.4;

/// The lowest loss of any epoch (validation where there is one).
fn best_loss_of(history: &[EpochRecord]) -> f64 {
    history
        .iter()
        .map(|r| r.val_loss.unwrap_or(r.train_loss))
        .fold(f64::INFINITY, f64::min)
}

/// An observer that also saves the run every [`TrainJob::checkpoint_every`].
struct Durable<'a> {
    inner: &'a mut dyn TrainObserver,
    every: Option<Duration>,
    save: &'a dyn Fn(&TrainOutcome) -> Result<CheckpointManifest, SessionError>,
    note: &'a (dyn Fn(&str) + Sync),
}

impl TrainObserver for Durable<'_> {
    fn on_start(&mut self, planned_steps: usize, parameters: usize) {
        self.inner.on_start(planned_steps, parameters);
    }
    fn on_step(&mut self, step: usize, loss: f32, learning_rate: f64) {
        self.inner.on_step(step, loss, learning_rate);
    }
    fn on_epoch(&mut self, record: &EpochRecord) {
        self.inner.on_epoch(record);
    }
    fn should_stop(&self) -> bool {
        self.inner.should_stop()
    }
    fn checkpoint_every(&self) -> Option<Duration> {
        self.every
    }
    fn on_checkpoint(
        &mut self,
        state: &TrainOutcome,
    ) -> Result<(), drom_diffusion::DiffusionError> {
        (self.save)(state).map_err(|e| drom_diffusion::DiffusionError::Checkpoint {
            path: "checkpoint".into(),
            reason: e.to_string(),
        })?;
        if let Some(last) = state.history.last() {
            (self.note)(&format!(
                "checkpoint saved at step {} (epoch {}); `--resume` continues from here",
                last.step, last.epoch
            ));
        }
        Ok(())
    }
}

/// A finished run's checkpoint manifest and its best loss.
pub struct Trained {
    /// What was written beside the weights.
    pub manifest: CheckpointManifest,
    /// The lowest loss of any epoch (validation where there is one).
    pub best_loss: f64,
    /// Every epoch's losses, for a loss curve.
    pub history: Vec<EpochRecord>,
}

/// What a training run tells its caller besides its observer's steps.
#[derive(Clone, Copy)]
pub struct TrainEvents<'a> {
    /// Each dataset built or found failing before training starts.
    pub augmented: &'a (dyn Fn(&drom_dataset::SkillReport) + Sync),
    /// Warnings and decisions for people: what a fine-tune keeps, where data reaches
    /// past a checkpoint's normalisation.
    pub note: &'a (dyn Fn(&str) + Sync),
}

/// Builds what datasets are missing, trains as `job` says and writes the checkpoint.
pub fn run_training(
    home: &Home,
    registry: &Registry,
    job: &TrainJob,
    observer: &mut dyn TrainObserver,
    events: &TrainEvents<'_>,
) -> Result<Trained, SessionError> {
    let TrainEvents { augmented, note } = *events;
    let loaded = registry;
    let dir = job.dir.clone();
    let device = job.device.clone();
    // A bad config is named before minutes of augmentation, not after.
    let requested_config = job
        .config
        .as_ref()
        .map(|path| -> Result<Config, SessionError> {
            let text = std::fs::read_to_string(path)
                .context(|| format!("cannot read {}", path.display()))?;
            Config::from_yaml(&text).context(|| format!("in {}", path.display()))
        })
        .transpose()?;
    let cache = Cache::new(home.path());
    let replay = crate::SimReplay {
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
        return Err(SessionError::Training(format!(
            "{} skill(s) could not be augmented; run `drom augment` for details",
            report.n_failed()
        )));
    }
    let dataset = read_dataset(&cache.dataset_path())
        .context(|| format!("cannot read {}", cache.dataset_path().display()))?;
    let manifest = read_manifest(&cache.manifest_path())?;

    let mut init = None;
    let mut known = None;
    // Skills the resumed checkpoint leaves to other networks: they stay so.
    let mut resumed_served: Vec<String> = Vec::new();
    // Networks the starting checkpoint serves skills from besides its own.
    let mut from_serving = 0;
    let (mut config, resume) = if let Some(from) = &job.init_from {
        let (model, previous) = checkpoint::load(from, &device)
            .context(|| format!("cannot start from {}", from.display()))?;
        if previous.config.model.max_objects != dataset.n_objects
            || previous.config.model.horizon != dataset.horizon
        {
            return Err(SessionError::Training(format!(
                "{} was trained on {} objects × {} waypoints, the datasets hold {} × {}; train anew",
                from.display(),
                previous.config.model.max_objects,
                previous.config.model.horizon,
                dataset.n_objects,
                dataset.horizon
            )));
        }
        let fitted = Normalizer::fit(
            &dataset.trajectories,
            previous.normalizer.dim(),
            &dataset.context,
            &dataset.context_mask,
        );
        let beyond = normalisation_overflow(&previous.normalizer, &fitted);
        if !beyond.is_empty() {
            note(&format!(
                "warning: the datasets reach past {}'s normalisation, so the network sees \
                 inputs beyond those it was trained on: {} (train anew without --init-from \
                 for a normalisation that covers them)",
                from.display(),
                beyond.join("; ")
            ));
        }
        known = Some(previous.skills.clone());
        from_serving = previous.served_by.len();
        init = Some((model, previous.normalizer));
        (previous.config, None)
    } else if job.resume {
        let (state, previous) = checkpoint::load_resume(&dir, &device)
            .context(|| format!("cannot resume from {}", dir.display()))?;
        if previous.skill_set_hash != manifest.skill_set_hash {
            return Err(SessionError::Training(format!(
                "{} was trained on other skill data (skill-set hash differs); train anew without --resume",
                dir.display()
            )));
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
    let conditioning = skill_conditioning(home, &loaded.skills.skills)?;
    let (init, normalizer) = init.unzip();
    let set = TrainingSet::with_normalizer(&dataset, &manifest, conditioning, normalizer)?;
    let kept = known.as_deref().and_then(|known| known_skills(&set, known));
    let (mut keep, mut learn_only, mut served) = (None, None, ServedNetworks::default());
    match (kept, &job.init_from, job.known) {
        (Some(kept), Some(from), Known::Served) => {
            let kept_ids = skill_ids(&set, &kept, true);
            served = checkpoint::networks_serving(from, &kept_ids)
                .context(|| format!("cannot keep the skills {} serves", from.display()))?;
            note(&format!(
                "the {} skill(s) {} already knows stay served by its network(s), unchanged; \
                 learning: {} (--one-network distils them into one network, --relearn-all \
                 retrains every skill)",
                kept_ids.len(),
                from.display(),
                skill_ids(&set, &kept, false).join(", ")
            ));
            learn_only = Some(kept.iter().map(|k| !k).collect());
        }
        (Some(kept), Some(from), Known::Distilled) => {
            keep = Some(distil_known_skills(&set, kept, from, note));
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
                note(&format!(
                    "training one network for every skill from {}'s own; the {from_serving} \
                     other network(s) it serves skills from are not kept",
                    from.display()
                ));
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
    let manifest_of = |outcome: &TrainOutcome| -> Result<CheckpointManifest, SessionError> {
        let last = outcome
            .history
            .last()
            .ok_or_else(|| SessionError::Training("training ran no epoch".to_string()))?;
        Ok(CheckpointManifest {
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
            best_loss: best_loss_of(&outcome.history),
            elapsed_s: last.elapsed_s,
            served_by: Vec::new(),
            weights_sha256: None,
        })
    };
    let save = |outcome: &TrainOutcome| -> Result<CheckpointManifest, SessionError> {
        Ok(checkpoint::save_serving(
            &dir,
            &outcome.model,
            outcome.training.as_ref(),
            &outcome.optimizer,
            &outcome.history,
            &manifest_of(outcome)?,
            &served,
        )?)
    };
    let mut durable = Durable {
        inner: observer,
        every: job.checkpoint_every,
        save: &save,
        note,
    };
    let outcome = train(&set, &config, options, &mut durable)?;
    let ckpt = save(&outcome)?;
    let best_loss = ckpt.best_loss;
    Ok(Trained {
        manifest: ckpt,
        best_loss,
        history: outcome.history,
    })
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
