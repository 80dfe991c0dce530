//! DDPM training with ε- or v-prediction: Adam, warm-up + cosine (or constant) learning rate,
//! a validation split with early stopping, a NaN guard that refuses to checkpoint, and
//! fine-tunes that keep what the starting weights do for known skills ([`Keep`]).

use std::time::{Duration, Instant};

use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::DiffusionError;
use crate::average::WeightAverage;
use crate::config::{Config, Prediction};
use crate::data::TrainingSet;
use crate::model::{Conditioning, OBJECT_FEATURES, TemporalUnet, timestep_embedding};
use crate::parallel;
use crate::schedule::NoiseSchedule;

/// One epoch's summary, as written to `loss.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    pub epoch: usize,
    pub step: usize,
    pub train_loss: f64,
    /// `None` without a validation split.
    pub val_loss: Option<f64>,
    pub learning_rate: f64,
    pub elapsed_s: f64,
}

/// Progress reports while training (the CLI draws a progress bar from them).
pub trait TrainObserver {
    fn on_start(&mut self, _planned_steps: usize, _parameters: usize) {}
    fn on_step(&mut self, _step: usize, _loss: f32, _learning_rate: f64) {}
    fn on_epoch(&mut self, _record: &EpochRecord) {}
    /// Asked after every step: true ends the run there (Ctrl-C), with its epoch recorded
    /// and its state returned for saving, as when the time budget runs out.
    fn should_stop(&self) -> bool {
        false
    }
    /// How often the run's state is saved while it trains (durable training); `None`:
    /// only at the end.
    fn checkpoint_every(&self) -> Option<Duration> {
        None
    }
    /// Saves the run's state so far: called after the first epoch that ends once
    /// [`TrainObserver::checkpoint_every`] has passed since the last; an error ends the run.
    fn on_checkpoint(&mut self, _state: &TrainOutcome) -> Result<(), DiffusionError> {
        Ok(())
    }
}

/// Observes nothing.
pub struct Quiet;
impl TrainObserver for Quiet {}

/// State a run continues from (`drom train --resume`).
pub struct ResumeState {
    /// The weights training continues from.
    pub model: TemporalUnet,
    /// The run's moving average of the weights, where it kept one apart from `model`;
    /// otherwise an average starts from `model`.
    pub average: Option<TemporalUnet>,
    pub optimizer: Vec<u8>,
    pub history: Vec<EpochRecord>,
}

pub struct TrainOptions {
    pub device: Device,
    /// Stop after this much wall time (checked after each step).
    pub time_budget: Option<Duration>,
    pub resume: Option<ResumeState>,
    /// Weights to start from with a fresh optimiser and history (fine-tuning); ignored
    /// when resuming.
    pub init: Option<TemporalUnet>,
    /// With `init`: skills whose behaviour the fine-tune keeps.
    pub keep: Option<Keep>,
    /// Per skill of the training set: train and validate on these skills' items only.
    /// A fine-tune whose other skills stay served by the weights it started from learns
    /// its new skills with the whole budget.
    pub learn_only: Option<Vec<bool>>,
}

/// A fine-tune that leaves the skills the starting weights already know as they are.
///
/// Plain replay (every skill learning from its data again) lets a fresh optimiser at the
/// peak rate random-walk the shared weights along noisy per-sample gradients, and the
/// known skills' goals move. Instead a kept skill's target is the starting model's own
/// prediction on the same noisy input (distillation, as in learning without forgetting):
/// its gradient is zero until the weights drift, and pulls them back when they do. The
/// other skills (new, or changed since) learn from their data.
#[derive(Clone, Debug)]
pub struct Keep {
    /// Per skill of the training set, in context order: true where the starting model's
    /// prediction is the target.
    pub kept: Vec<bool>,
    /// The least share of each epoch's items from the skills not kept and their nearest
    /// kept skills ([`CONTRAST_NEIGHBOURS`] each, by phrasing); their items are repeated to
    /// reach it, so one new skill among many is learned in a short budget.
    pub fresh_share: f64,
}

/// Kept skills repeated alongside each fresh one: those whose phrasings are nearest its
/// own. The denoiser is a smooth function of the language embedding, so teaching a new
/// skill moves what it does for similar phrasings too; taught alone at a quarter of each
/// batch, "raise the cube high" moved pick_cube's goals by 7 cm. Its neighbours at the
/// same weight make the fine-tune learn the difference.
pub const CONTRAST_NEIGHBOURS: usize = 2;

/// Why training stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Epochs,
    TimeBudget,
    EarlyStopping,
    /// [`TrainObserver::should_stop`] said so.
    Interrupted,
    /// A checkpoint saved while the run went on (the run was killed after it, if this is
    /// the last one).
    Checkpoint,
}

pub struct TrainOutcome {
    /// The weights to sample: those with the best validation loss (or the last, without
    /// validation), averaged over the last steps when `train.ema_decay` is set.
    pub model: TemporalUnet,
    /// With an average: the last raw weights, which a resumed run continues from.
    pub training: Option<TemporalUnet>,
    pub optimizer: Vec<u8>,
    pub history: Vec<EpochRecord>,
    pub stop: StopReason,
    pub parameters: usize,
}

/// One batch of training inputs on the host: trajectories noised at random steps, their
/// targets and conditioning, drawn as [`train`] draws them.
pub struct TrainBatch {
    x_noisy: Vec<f32>,
    /// What the denoiser should output: ε or v, per [`Prediction`].
    target: Vec<f32>,
    steps: Vec<usize>,
    language: Vec<f32>,
    objects: Vec<f32>,
    absent: Vec<bool>,
    len: usize,
}

impl TrainBatch {
    /// The items `indices` of `set`, each noised at a random step of `schedule` and paired
    /// with one of its skill's phrasings, drawn from `rng`.
    pub fn draw(
        set: &TrainingSet,
        indices: &[usize],
        schedule: &NoiseSchedule,
        config: &Config,
        rng: &mut ChaCha8Rng,
    ) -> TrainBatch {
        let (h, d, k) = (set.horizon, set.dim, set.max_objects);
        let len = indices.len();
        let mut batch = TrainBatch {
            x_noisy: Vec::with_capacity(len * h * d),
            target: Vec::with_capacity(len * h * d),
            steps: Vec::with_capacity(len),
            language: Vec::with_capacity(len * set.language_dim()),
            objects: Vec::with_capacity(len * k * OBJECT_FEATURES),
            absent: Vec::with_capacity(len * k),
            len,
        };
        for &i in indices {
            let t = rng.random_range(0..schedule.steps());
            let ab = schedule.alphas_cumprod[t];
            let (a, b) = (ab.sqrt() as f32, (1.0 - ab).sqrt() as f32);
            let x0 = &set.trajectories[i * h * d..(i + 1) * h * d];
            for (j, &x) in x0.iter().enumerate() {
                let eps: f32 = rng.sample(StandardNormal);
                batch.target.push(match config.diffusion.prediction {
                    Prediction::Epsilon => eps,
                    Prediction::V => a * eps - b * x,
                });
                // Inpainting: the first waypoint is the known start, never noised.
                batch.x_noisy.push(if j < d { x } else { a * x + b * eps });
            }
            batch.steps.push(t);
            let cond = &set.conditioning[set.skill_index[i] as usize];
            let use_description =
                cond.utterances.is_empty() || rng.random_bool(config.train.description_probability);
            let language = if use_description {
                &cond.description
            } else {
                &cond.utterances[rng.random_range(0..cond.utterances.len())]
            };
            batch.language.extend_from_slice(language);
            batch.objects.extend_from_slice(
                &set.objects[i * k * OBJECT_FEATURES..(i + 1) * k * OBJECT_FEATURES],
            );
            batch
                .absent
                .extend_from_slice(&set.object_absent[i * k..(i + 1) * k]);
        }
        batch
    }

    /// Replaces the targets of the items at `rows` by `teacher`'s predictions.
    fn distill(
        &mut self,
        rows: &[usize],
        teacher: &TemporalUnet,
        config: &Config,
        device: &Device,
    ) -> Result<(), DiffusionError> {
        if rows.is_empty() {
            return Ok(());
        }
        let predicted = forward(teacher, &self.select(rows), config, device)
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| DiffusionError::Request(format!("reading the teacher's output: {e:?}")))?;
        let per_item = self.target.len() / self.len.max(1);
        for (&row, prediction) in rows.iter().zip(predicted.chunks_exact(per_item)) {
            self.target[row * per_item..(row + 1) * per_item].copy_from_slice(prediction);
        }
        Ok(())
    }

    /// The items at `rows`, in that order.
    fn select(&self, rows: &[usize]) -> TrainBatch {
        let per_item = |v: &[f32]| v.len() / self.len.max(1);
        let (traj, lang, objs) = (
            per_item(&self.x_noisy),
            per_item(&self.language),
            per_item(&self.objects),
        );
        let slots = self.absent.len() / self.len.max(1);
        fn gather<T: Copy>(v: &[T], rows: &[usize], width: usize) -> Vec<T> {
            rows.iter()
                .flat_map(|&r| v[r * width..(r + 1) * width].iter().copied())
                .collect()
        }
        TrainBatch {
            x_noisy: gather(&self.x_noisy, rows, traj),
            target: gather(&self.target, rows, traj),
            steps: rows.iter().map(|&r| self.steps[r]).collect(),
            language: gather(&self.language, rows, lang),
            objects: gather(&self.objects, rows, objs),
            absent: gather(&self.absent, rows, slots),
            len: rows.len(),
        }
    }

    /// The first `at` items and the rest.
    fn split(&self, at: usize) -> (TrainBatch, TrainBatch) {
        let rows: Vec<usize> = (0..self.len).collect();
        (self.select(&rows[..at]), self.select(&rows[at..]))
    }
}

pub fn train(
    set: &TrainingSet,
    config: &Config,
    options: TrainOptions,
    observer: &mut dyn TrainObserver,
) -> Result<TrainOutcome, DiffusionError> {
    config.validate()?;
    check_compatible(set, config)?;
    let train_cfg = &config.train;
    let device = options.device.clone().autodiff();
    let schedule = NoiseSchedule::new(&config.diffusion);
    let started = Instant::now();

    let mut order: Vec<usize> = (0..set.n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(train_cfg.seed ^ 0x5eed_5917));
    let n_val = ((set.n as f64) * train_cfg.validation_fraction).round() as usize;
    let n_val = n_val.min(set.n.saturating_sub(1));
    let (val_idx, train_idx) = order.split_at(n_val);
    let (mut val_idx, mut train_idx) = (val_idx.to_vec(), train_idx.to_vec());
    if let Some(only) = &options.learn_only {
        if only.len() != set.skills.len() {
            return Err(DiffusionError::Config(format!(
                "learn_only names {} skills, the data has {}",
                only.len(),
                set.skills.len()
            )));
        }
        let learned = |i: &usize| only[set.skill_index[*i] as usize];
        train_idx.retain(learned);
        val_idx.retain(learned);
        if train_idx.is_empty() {
            return Err(DiffusionError::Config(
                "learn_only leaves no training data".into(),
            ));
        }
    }
    let teacher = match (&options.keep, &options.init, &options.resume) {
        (Some(keep), Some(init), None) => {
            if keep.kept.len() != set.skills.len() {
                return Err(DiffusionError::Config(format!(
                    "keep names {} skills, the data has {}",
                    keep.kept.len(),
                    set.skills.len()
                )));
            }
            oversample_fresh(&mut train_idx, set, keep);
            Some((init.clone(), keep.kept.clone()))
        }
        (Some(_), None, _) => {
            return Err(DiffusionError::Config(
                "keeping skills needs the weights they are kept from".into(),
            ));
        }
        _ => None,
    };
    // Validation uses fixed noise and steps so its loss is comparable across epochs.
    let val_batches: Vec<TrainBatch> = {
        let mut rng = ChaCha8Rng::seed_from_u64(train_cfg.seed ^ 0x7a11_da7e);
        val_idx
            .chunks(train_cfg.batch_size)
            .map(|chunk| TrainBatch::draw(set, chunk, &schedule, config, &mut rng))
            .collect()
    };

    let (mut model, mut optimizer, mut history, average_start) = match options.resume {
        Some(state) => {
            let optimizer = adam(train_cfg)
                .from_bytes(burn::tensor::Bytes::from_bytes_vec(state.optimizer))
                .map_err(|e| DiffusionError::Checkpoint {
                    path: "optimizer.bin".into(),
                    reason: format!("cannot restore the optimiser state: {e:?}"),
                })?;
            (
                state.model.fork(&device).train(),
                optimizer,
                state.history,
                state.average,
            )
        }
        None => (
            match options.init {
                Some(model) => model.fork(&device).train(),
                None => {
                    // Weight initialisation draws from the backend's generator: seed it too.
                    device.seed(train_cfg.seed);
                    TemporalUnet::new(&config.model, &device)
                }
            },
            adam(train_cfg),
            Vec::new(),
            None,
        ),
    };
    let mut average = train_cfg.ema_decay.map(|decay| match &average_start {
        Some(earlier) => WeightAverage::resume(earlier, decay),
        None => WeightAverage::new(&model, decay),
    });
    let parameters = model.parameter_count();
    let first_epoch = history.last().map_or(0, |r| r.epoch + 1);
    // A resumed run's records continue the earlier run's clock.
    let (resumed_records, earlier_s) = (history.len(), history.last().map_or(0.0, |r| r.elapsed_s));
    let mut step = history.last().map_or(0, |r| r.step);
    let batches_per_epoch = train_idx.len().div_ceil(train_cfg.batch_size);
    let planned_steps = train_cfg.epochs.saturating_sub(first_epoch) * batches_per_epoch;
    let planned_total = step + planned_steps;
    observer.on_start(planned_steps, parameters);

    let mut best: Option<(f64, TemporalUnet)> = None;
    let mut since_best = 0usize;
    let mut stop = StopReason::Epochs;
    let mut last_checkpoint = Instant::now();
    for epoch in first_epoch..train_cfg.epochs {
        let mut rng =
            ChaCha8Rng::seed_from_u64(train_cfg.seed.wrapping_add(epoch as u64 * 0x9e37_79b9));
        train_idx.shuffle(&mut rng);
        let mut loss_sum = 0f64;
        let mut loss_count = 0usize;
        let mut lr = train_cfg.learning_rate;
        for (batch_no, chunk) in train_idx.chunks(train_cfg.batch_size).enumerate() {
            let mut host = TrainBatch::draw(set, chunk, &schedule, config, &mut rng);
            if let Some((teacher, kept)) = &teacher {
                let rows: Vec<usize> = (0..chunk.len())
                    .filter(|&r| kept[set.skill_index[chunk[r]] as usize])
                    .collect();
                host.distill(&rows, teacher, config, &options.device)?;
            }
            let (value, grads) = loss_and_gradients(&model, &host, config, &device);
            if !value.is_finite() {
                return Err(DiffusionError::NonFiniteLoss {
                    epoch,
                    step: batch_no,
                    loss: value,
                });
            }
            let progress = progress(step, planned_total, started.elapsed(), options.time_budget);
            lr = train_cfg.lr_at(step, progress);
            model = optimizer.step(lr, model, grads);
            if let Some(average) = &mut average {
                average.update(&model)?;
            }
            step += 1;
            loss_sum += f64::from(value);
            loss_count += 1;
            observer.on_step(step, value, lr);
            if options.time_budget.is_some_and(|b| started.elapsed() >= b) {
                stop = StopReason::TimeBudget;
                break;
            }
            if observer.should_stop() {
                stop = StopReason::Interrupted;
                break;
            }
        }
        let sampled = average.as_ref().map_or(&model, WeightAverage::model);
        record_epoch(
            &mut history,
            observer,
            epoch,
            step,
            loss_sum,
            loss_count,
            lr,
            sampled,
            &val_batches,
            config,
            started,
        );
        let improved = consider_best(&mut best, &history, sampled);
        if matches!(stop, StopReason::TimeBudget | StopReason::Interrupted) {
            break;
        }
        if observer
            .checkpoint_every()
            .is_some_and(|every| last_checkpoint.elapsed() >= every)
        {
            let mut records = history.clone();
            for record in &mut records[resumed_records..] {
                record.elapsed_s += earlier_s;
            }
            let state = TrainOutcome {
                model: weights_to_sample(&best, &average, &model),
                training: average.is_some().then(|| model.valid()),
                optimizer: optimizer_bytes(&optimizer)?,
                history: records,
                stop: StopReason::Checkpoint,
                parameters,
            };
            observer.on_checkpoint(&state)?;
            last_checkpoint = Instant::now();
        }
        if improved {
            since_best = 0;
        } else {
            since_best += 1;
            // Early stopping needs a validation loss; a noisy training loss would stop too soon.
            if !val_batches.is_empty() && since_best >= train_cfg.patience {
                stop = StopReason::EarlyStopping;
                break;
            }
        }
    }
    for record in &mut history[resumed_records..] {
        record.elapsed_s += earlier_s;
    }
    let optimizer = optimizer_bytes(&optimizer)?;
    let training = average.is_some().then(|| model.valid());
    let model = weights_to_sample(&best, &average, &model);
    Ok(TrainOutcome {
        model,
        training,
        optimizer,
        history,
        stop,
        parameters,
    })
}

/// Repeats the items of the skills not kept, and of their nearest kept skills, until
/// they are `keep.fresh_share` of `train_idx`.
fn oversample_fresh(train_idx: &mut Vec<usize>, set: &TrainingSet, keep: &Keep) {
    let taught = taught_skills(set, &keep.kept);
    let repeated: Vec<usize> = train_idx
        .iter()
        .copied()
        .filter(|&i| taught[set.skill_index[i] as usize])
        .collect();
    let rest = train_idx.len() - repeated.len();
    let share = keep.fresh_share.clamp(0.0, 0.95);
    if repeated.is_empty() || rest == 0 || share <= 0.0 || keep.kept.iter().all(|k| *k) {
        return;
    }
    let wanted = share / (1.0 - share) * rest as f64;
    let copies = (wanted / repeated.len() as f64).ceil() as usize;
    for _ in 1..copies {
        train_idx.extend_from_slice(&repeated);
    }
}

impl Keep {
    /// Per skill of `set`: repeated to [`Keep::fresh_share`] (see [`taught_skills`]).
    pub fn taught(&self, set: &TrainingSet) -> Vec<bool> {
        taught_skills(set, &self.kept)
    }
}

/// Per skill: not kept, or among the [`CONTRAST_NEIGHBOURS`] kept skills nearest one that
/// is not (cosine of the mean of their phrasings' embeddings).
fn taught_skills(set: &TrainingSet, kept: &[bool]) -> Vec<bool> {
    let centroids: Vec<Vec<f32>> = set.conditioning.iter().map(language_centroid).collect();
    let mut taught: Vec<bool> = kept.iter().map(|k| !k).collect();
    for fresh in (0..kept.len()).filter(|&f| !kept[f]) {
        let mut near: Vec<(f32, usize)> = (0..kept.len())
            .filter(|&k| kept[k])
            .map(|k| (dot(&centroids[fresh], &centroids[k]), k))
            .collect();
        near.sort_by(|a, b| b.0.total_cmp(&a.0));
        for &(_, k) in near.iter().take(CONTRAST_NEIGHBOURS) {
            taught[k] = true;
        }
    }
    taught
}

/// The unit-length mean of a skill's description and utterance embeddings.
fn language_centroid(cond: &crate::data::SkillConditioning) -> Vec<f32> {
    let mut sum = cond.description.clone();
    for u in &cond.utterances {
        for (s, x) in sum.iter_mut().zip(u) {
            *s += x;
        }
    }
    let norm = dot(&sum, &sum).sqrt().max(1e-12);
    sum.iter().map(|x| x / norm).collect()
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The weights a run samples: those with the best validation loss, else the moving
/// average, else the raw weights.
fn weights_to_sample(
    best: &Option<(f64, TemporalUnet)>,
    average: &Option<WeightAverage>,
    model: &TemporalUnet,
) -> TemporalUnet {
    match (best, average) {
        (Some((_, best)), _) => best.clone(),
        (None, Some(average)) => average.model().clone(),
        (None, None) => model.valid(),
    }
}

fn optimizer_bytes(optimizer: &ModuleOptimizer) -> Result<Vec<u8>, DiffusionError> {
    Ok(optimizer
        .into_bytes()
        .map_err(|e| DiffusionError::Checkpoint {
            path: "optimizer.bin".into(),
            reason: format!("cannot serialise the optimiser state: {e:?}"),
        })?
        .to_vec())
}

fn adam(cfg: &crate::config::TrainConfig) -> ModuleOptimizer {
    AdamConfig::new()
        .with_epsilon(1e-8)
        .with_grad_clipping(
            cfg.grad_clip
                .map(|c| GradientClippingConfig::Norm(c as f32)),
        )
        .init()
}

fn check_compatible(set: &TrainingSet, config: &Config) -> Result<(), DiffusionError> {
    let m = &config.model;
    let bad = |what: &str, model: usize, data: usize| {
        Err(DiffusionError::Config(format!(
            "model.{what} is {model} but the data has {data}"
        )))
    };
    if m.horizon != set.horizon {
        return bad("horizon", m.horizon, set.horizon);
    }
    if m.state_dim != set.dim {
        return bad("state_dim", m.state_dim, set.dim);
    }
    if m.max_objects != set.max_objects {
        return bad("max_objects", m.max_objects, set.max_objects);
    }
    if m.language_dim != set.language_dim() {
        return bad("language_dim", m.language_dim, set.language_dim());
    }
    Ok(())
}

fn progress(step: usize, planned: usize, elapsed: Duration, budget: Option<Duration>) -> f64 {
    let by_steps = step as f64 / planned.max(1) as f64;
    let by_time = budget.map_or(0.0, |b| elapsed.as_secs_f64() / b.as_secs_f64().max(1e-9));
    by_steps.max(by_time)
}

/// The first waypoint is given (inpainted), so its noise is not part of the loss.
fn loss_weight(horizon: usize, dim: usize) -> Vec<f32> {
    let mut w = vec![1.0; horizon * dim];
    w[..dim].fill(0.0);
    w
}

/// The batch's loss and its gradients. On the CPU the batch's halves run at the same time
/// (see [`parallel`]), each through its own copy of the parameters: burn keeps graphs that
/// share leaves as one graph behind one lock, which would run the two backward passes in
/// turn. Each half's loss is normalised by the whole batch, so the two sum to its loss.
pub fn loss_and_gradients(
    model: &TemporalUnet,
    host: &TrainBatch,
    config: &Config,
    device: &Device,
) -> (f32, GradientsParams) {
    let count = loss_count(host.len, config);
    let Some(at) = parallel::split_point(host.len, device) else {
        return one_graph(model, host, config, device, count);
    };
    let (first, second) = host.split(at);
    let twin = model.clone().fork(device);
    let ((value_a, grads_a), (value_b, grads_b)) = parallel::join(
        || one_graph(model, &first, config, device, count),
        || one_graph(&twin, &second, config, device, count),
    );
    let mut sum = GradientsAccumulator::<TemporalUnet>::new();
    sum.accumulate(model, grads_a);
    sum.accumulate(model, grads_b);
    (value_a + value_b, sum.grads())
}

/// The loss of `host` over `count` terms and its gradients, in one autodiff graph.
fn one_graph(
    model: &TemporalUnet,
    host: &TrainBatch,
    config: &Config,
    device: &Device,
    count: f32,
) -> (f32, GradientsParams) {
    let loss = weighted_loss(model, host, config, device, count);
    let value = scalar(&loss);
    (value, GradientsParams::from_grads(loss.backward(), model))
}

/// How many loss terms a batch of `len` has: the first waypoint is never noised.
fn loss_count(len: usize, config: &Config) -> f32 {
    (len * (config.model.horizon - 1) * config.model.state_dim) as f32
}

fn batch_loss(
    model: &TemporalUnet,
    host: &TrainBatch,
    config: &Config,
    device: &Device,
) -> Tensor<1> {
    let count = loss_count(host.len, config);
    weighted_loss(model, host, config, device, count)
}

/// The weighted squared error summed over `host` and divided by `count`.
fn weighted_loss(
    model: &TemporalUnet,
    host: &TrainBatch,
    config: &Config,
    device: &Device,
    count: f32,
) -> Tensor<1> {
    let (h, d) = (config.model.horizon, config.model.state_dim);
    let predicted = forward(model, host, config, device);
    let target = Tensor::<3>::from_data(
        TensorData::new(host.target.clone(), [host.len, h, d]),
        device,
    );
    let weight = loss_weight(h, d);
    let w = Tensor::<3>::from_data(TensorData::new(weight, [1, h, d]), device);
    let diff = predicted - target;
    (diff.clone() * diff * w).sum().div_scalar(count)
}

/// The denoiser's output for `host`'s inputs.
fn forward(model: &TemporalUnet, host: &TrainBatch, config: &Config, device: &Device) -> Tensor<3> {
    let m = &config.model;
    let (b, h, d, k) = (host.len, m.horizon, m.state_dim, m.max_objects);
    let x = Tensor::<3>::from_data(TensorData::new(host.x_noisy.clone(), [b, h, d]), device);
    let cond = Conditioning {
        language: Tensor::<2>::from_data(
            TensorData::new(host.language.clone(), [b, m.language_dim]),
            device,
        ),
        objects: Tensor::<3>::from_data(
            TensorData::new(host.objects.clone(), [b, k, OBJECT_FEATURES]),
            device,
        ),
        object_absent: Tensor::<2, Bool>::from_data(
            TensorData::new(host.absent.clone(), [b, k]),
            device,
        ),
    };
    let t = timestep_embedding(&host.steps, m.base_channels, device);
    model.forward(x, t, &cond)
}

fn scalar(t: &Tensor<1>) -> f32 {
    t.clone()
        .into_data()
        .try_to_vec::<f32>()
        .ok()
        .and_then(|v| v.first().copied())
        .unwrap_or(f32::NAN)
}

#[allow(clippy::too_many_arguments)]
fn record_epoch(
    history: &mut Vec<EpochRecord>,
    observer: &mut dyn TrainObserver,
    epoch: usize,
    step: usize,
    loss_sum: f64,
    loss_count: usize,
    lr: f64,
    model: &TemporalUnet,
    val_batches: &[TrainBatch],
    config: &Config,
    started: Instant,
) {
    let val_loss = validation_loss(model, val_batches, config);
    let record = EpochRecord {
        epoch,
        step,
        train_loss: loss_sum / loss_count.max(1) as f64,
        val_loss,
        learning_rate: lr,
        elapsed_s: started.elapsed().as_secs_f64(),
    };
    observer.on_epoch(&record);
    history.push(record);
}

fn validation_loss(model: &TemporalUnet, batches: &[TrainBatch], config: &Config) -> Option<f64> {
    if batches.is_empty() {
        return None;
    }
    let model = model.valid();
    let device = model_device(&model);
    let mut total = 0f64;
    let mut count = 0usize;
    for batch in batches {
        total += f64::from(scalar(&batch_loss(&model, batch, config, &device))) * batch.len as f64;
        count += batch.len;
    }
    Some(total / count as f64)
}

fn model_device(model: &TemporalUnet) -> Device {
    model.devices().into_iter().next().unwrap_or_default()
}

/// Keeps the best weights by validation loss (training loss without a validation split).
fn consider_best(
    best: &mut Option<(f64, TemporalUnet)>,
    history: &[EpochRecord],
    model: &TemporalUnet,
) -> bool {
    let Some(last) = history.last() else {
        return false;
    };
    let score = last.val_loss.unwrap_or(last.train_loss);
    if best.as_ref().is_none_or(|(b, _)| score < *b) {
        *best = Some((score, model.valid()));
        true
    } else {
        false
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::data::{SkillConditioning, SkillMeta};
    use crate::normalize::Normalizer;

    fn random_set(config: &Config, n: usize) -> TrainingSet {
        let m = &config.model;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut uniform =
            |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
        TrainingSet {
            horizon: m.horizon,
            dim: m.state_dim,
            max_objects: m.max_objects,
            n,
            trajectories: uniform(n * m.horizon * m.state_dim),
            objects: uniform(n * m.max_objects * OBJECT_FEATURES),
            object_absent: (0..n * m.max_objects).map(|i| i % 3 == 2).collect(),
            skill_index: vec![0; n],
            skills: vec![SkillMeta {
                id: "reach".into(),
                folder_hash: String::new(),
                objects: vec!["cube".into()],
                gripper_pattern: vec![-1, 1],
                max_step_m: 0.05,
                start_orientation: None,
            }],
            conditioning: vec![SkillConditioning {
                id: "reach".into(),
                description: uniform(m.language_dim),
                utterances: vec![uniform(m.language_dim)],
            }],
            normalizer: Normalizer {
                waypoint_low: vec![-1.0; m.state_dim],
                waypoint_high: vec![1.0; m.state_dim],
                object_low: [-1.0; 3],
                object_high: [1.0; 3],
            },
            skill_set_hash: String::new(),
        }
    }

    #[test]
    fn a_fresh_skill_and_its_nearest_kept_skills_are_repeated_to_their_share() {
        let config = Config::tiny();
        let mut set = random_set(&config, 40);
        // Skills 0..3 have 10 items each; 3 is new, 1 and 2 phrase nearest it.
        set.skill_index = (0..40).map(|i| i / 10).collect();
        let dim = config.model.language_dim;
        let along = |weights: &[f32]| -> Vec<f32> {
            (0..dim)
                .map(|d| weights.get(d).copied().unwrap_or(0.0))
                .collect()
        };
        set.conditioning = [
            [1.0, 0.0, 0.0],
            [0.2, 1.0, 0.0],
            [0.0, 1.0, 0.3],
            [0.0, 1.0, 0.1],
        ]
        .iter()
        .enumerate()
        .map(|(i, w)| SkillConditioning {
            id: format!("s{i}"),
            description: along(w),
            utterances: vec![along(w)],
        })
        .collect();
        let kept = vec![true, true, true, false];
        assert_eq!(taught_skills(&set, &kept), vec![false, true, true, true]);

        let keep = Keep {
            kept,
            fresh_share: 0.5,
        };
        let mut order: Vec<usize> = (0..40).collect();
        oversample_fresh(&mut order, &set, &keep);
        let count = |skill: usize| order.iter().filter(|&&i| i / 10 == skill).count();
        assert_eq!((count(0), count(1), count(2), count(3)), (10, 10, 10, 10));
        keep_share(&set, 0.8, &[10, 20, 20, 20]);

        // Nothing is repeated when every skill is kept.
        let mut order: Vec<usize> = (0..40).collect();
        let all = Keep {
            kept: vec![true; 4],
            fresh_share: 0.5,
        };
        oversample_fresh(&mut order, &set, &all);
        assert_eq!(order.len(), 40);
    }

    fn keep_share(set: &TrainingSet, share: f64, expected: &[usize]) {
        let keep = Keep {
            kept: vec![true, true, true, false],
            fresh_share: share,
        };
        let mut order: Vec<usize> = (0..40).collect();
        oversample_fresh(&mut order, set, &keep);
        let counts: Vec<usize> = (0..4)
            .map(|skill| order.iter().filter(|&&i| i / 10 == skill).count())
            .collect();
        assert_eq!(counts, expected);
    }

    #[test]
    fn distilled_rows_take_the_teachers_prediction_and_the_others_keep_their_data() {
        let config = Config::tiny();
        let device = Device::flex();
        device.seed(4);
        let teacher = TemporalUnet::new(&config.model, &device);
        let set = random_set(&config, 3);
        let schedule = NoiseSchedule::new(&config.diffusion);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let drawn = TrainBatch::draw(&set, &[0, 1, 2], &schedule, &config, &mut rng);
        let mut batch = drawn.select(&[0, 1, 2]);
        batch.distill(&[0, 2], &teacher, &config, &device).unwrap();
        let predicted = forward(&teacher, &drawn, &config, &device)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let per_item = batch.target.len() / 3;
        let row = |v: &[f32], r: usize| v[r * per_item..(r + 1) * per_item].to_vec();
        for r in [0, 2] {
            let (got, want) = (row(&batch.target, r), row(&predicted, r));
            let gap = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(gap < 1e-5, "row {r} is {gap} from the teacher's prediction");
        }
        assert_eq!(row(&batch.target, 1), row(&drawn.target, 1));
        assert_ne!(row(&batch.target, 0), row(&drawn.target, 0));
    }

    #[test]
    fn gradients_of_parallel_halves_are_the_whole_batchs() {
        let config = Config::tiny();
        let device = Device::flex().autodiff();
        device.seed(11);
        let model = TemporalUnet::new(&config.model, &device);
        let set = random_set(&config, 7);
        let schedule = NoiseSchedule::new(&config.diffusion);
        let indices: Vec<usize> = (0..7).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let batch = TrainBatch::draw(&set, &indices, &schedule, &config, &mut rng);
        assert_eq!(parallel::split_point(batch.len, &device), Some(4));

        let (value_split, mut split) = loss_and_gradients(&model, &batch, &config, &device);
        let count = loss_count(batch.len, &config);
        let (value_whole, mut whole) = one_graph(&model, &batch, &config, &device, count);
        assert!((value_split - value_whole).abs() <= 1e-5 * value_whole.abs());

        struct Compare<'a> {
            split: &'a mut GradientsParams,
            whole: &'a mut GradientsParams,
            compared: usize,
        }
        impl burn::module::ModuleVisitor for Compare<'_> {
            fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
                let a = self.split.remove::<D>(param.id).unwrap();
                let b = self.whole.remove::<D>(param.id).unwrap();
                // A gradient near zero is a sum of larger terms that nearly cancel: its f32
                // rounding is relative to those terms, not to the sum (one such gradient
                // of the tiny model, at most 1e-6, differed by 1.1e-10).
                let scale = scalar(&b.clone().abs().max().reshape([1])).max(1e-5);
                let gap = scalar(&(a - b).abs().max().reshape([1]));
                assert!(
                    gap <= 1e-4 * scale,
                    "gradient differs by {gap} (scale {scale})"
                );
                self.compared += 1;
            }
        }
        let mut compare = Compare {
            split: &mut split,
            whole: &mut whole,
            compared: 0,
        };
        model.visit(&mut compare);
        assert!(
            compare.compared > 50,
            "only {} parameters",
            compare.compared
        );
    }
}
