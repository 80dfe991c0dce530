//! Model, noise and training settings. Every size comes from here, so tests run a tiny
//! model and the demo and benchmarks the paper's.

use serde::{Deserialize, Serialize};

use crate::DiffusionError;

/// The temporal U-Net's shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnetConfig {
    /// Waypoint width: `[px, py, pz, qx, qy, qz, qw, g]`.
    pub state_dim: usize,
    /// Waypoints per trajectory; divisible by 2^(levels − 1).
    pub horizon: usize,
    /// Channels of the first level; level i has `base_channels × channel_mults[i]`.
    pub base_channels: usize,
    pub channel_mults: Vec<usize>,
    pub kernel_size: usize,
    /// GroupNorm groups; must divide every level's channels.
    pub norm_groups: usize,
    pub attention_heads: usize,
    pub attention_head_dim: usize,
    /// Width of the context tokens (language + one per object).
    pub context_dim: usize,
    /// Width of the language embedding (all-MiniLM-L6-v2: 384).
    pub language_dim: usize,
    /// Object slots; a skill with fewer objects masks the rest.
    pub max_objects: usize,
}

/// Noise schedule of the forward process.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ScheduleKind {
    /// MPD's schedule: β grows exponentially from `beta_start` to `beta_end` (capped at 0.999).
    Exponential { beta_start: f64, beta_end: f64 },
    /// Nichol & Dhariwal's cosine schedule with offset `s`.
    Cosine { s: f64 },
}

/// What the denoiser predicts from x_t.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// The added noise ε (DDPM, MPD). At the schedule's noisy end x̂₀ = (x_t − √(1−ᾱ)ε̂)/√ᾱ
    /// multiplies every error in ε̂ by 1/√ᾱ (10⁵ at MPD's last step), so a model trained for
    /// minutes samples noise. The default of checkpoints written before `v` existed.
    #[default]
    Epsilon,
    /// v = √ᾱ ε − √(1−ᾱ) x₀ (Salimans & Ho 2022): ε at low noise, −x₀ at high noise, so
    /// x̂₀ = √ᾱ x_t − √(1−ᾱ) v̂ never amplifies an error.
    V,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionConfig {
    /// Diffusion steps N of the forward process.
    pub steps: usize,
    pub schedule: ScheduleKind,
    /// DDIM steps at sampling time.
    pub ddim_steps: usize,
    /// The training target (MSE loss either way).
    #[serde(default)]
    pub prediction: Prediction,
}

/// Learning-rate schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LrSchedule {
    Constant,
    /// Linear warm-up over `warmup_steps`, then cosine decay to `min_factor × lr`.
    WarmupCosine {
        warmup_steps: usize,
        min_factor: f64,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub batch_size: usize,
    /// Peak learning rate. The paper trains with 1e-5 (see [`TrainConfig::paper`]);
    /// the default here is faster (warm-up + cosine, 1e-3) so a CPU run converges in hours.
    pub learning_rate: f64,
    pub lr_schedule: LrSchedule,
    pub epochs: usize,
    /// Fraction of trajectories held out for validation.
    pub validation_fraction: f64,
    /// Stop after this many epochs without a better validation loss.
    pub patience: usize,
    /// Probability that a sample is paired with the skill's description instead of one
    /// of its utterances.
    pub description_probability: f64,
    /// Gradient-norm clipping; `None` disables it.
    pub grad_clip: Option<f64>,
    pub seed: u64,
    /// Decay per step of the moving average of the weights that is validated, kept and
    /// sampled (see `average`); `None` keeps the raw weights. Absent from checkpoints
    /// trained before the average existed, which therefore resume without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ema_decay: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub model: UnetConfig,
    pub diffusion: DiffusionConfig,
    pub train: TrainConfig,
}

impl UnetConfig {
    /// MPD's temporal U-Net at the paper's size: 32 → 64 → 128 → 256 channels.
    pub fn paper() -> UnetConfig {
        UnetConfig {
            state_dim: 8,
            horizon: 64,
            base_channels: 32,
            channel_mults: vec![1, 2, 4, 8],
            kernel_size: 5,
            norm_groups: 8,
            attention_heads: 4,
            attention_head_dim: 32,
            context_dim: 128,
            language_dim: 384,
            max_objects: 2,
        }
    }

    /// A model small enough for unit tests (about 70 k parameters). MPD's layout does not
    /// use the first level's skip, so everything at full resolution passes the first
    /// strided conv: its channels must be well above twice the waypoint width.
    pub fn tiny() -> UnetConfig {
        UnetConfig {
            state_dim: 8,
            horizon: 16,
            base_channels: 8,
            channel_mults: vec![4, 4],
            kernel_size: 3,
            norm_groups: 4,
            attention_heads: 2,
            attention_head_dim: 4,
            context_dim: 8,
            language_dim: 16,
            max_objects: 2,
        }
    }

    pub fn level_channels(&self) -> Vec<usize> {
        self.channel_mults
            .iter()
            .map(|m| m * self.base_channels)
            .collect()
    }

    pub fn validate(&self) -> Result<(), DiffusionError> {
        let bad = |m: String| Err(DiffusionError::Config(m));
        if self.channel_mults.is_empty() {
            return bad("model.channel_mults is empty".into());
        }
        let down = 1usize << (self.channel_mults.len() - 1);
        if self.horizon == 0 || !self.horizon.is_multiple_of(down) {
            return bad(format!(
                "model.horizon {} must be a positive multiple of {down} (2^(levels − 1))",
                self.horizon
            ));
        }
        if self.kernel_size.is_multiple_of(2) {
            return bad(format!(
                "model.kernel_size {} must be odd",
                self.kernel_size
            ));
        }
        for c in self.level_channels() {
            if self.norm_groups == 0 || c % self.norm_groups != 0 {
                return bad(format!(
                    "model.norm_groups {} must divide every level's channels ({c})",
                    self.norm_groups
                ));
            }
        }
        if self.attention_heads == 0 || self.attention_head_dim == 0 || self.context_dim == 0 {
            return bad("model attention sizes must be positive".into());
        }
        Ok(())
    }
}

impl DiffusionConfig {
    pub fn paper() -> DiffusionConfig {
        DiffusionConfig {
            steps: 100,
            schedule: ScheduleKind::Exponential {
                beta_start: 1e-4,
                beta_end: 1.0,
            },
            ddim_steps: 25,
            prediction: Prediction::V,
        }
    }

    pub fn validate(&self) -> Result<(), DiffusionError> {
        if self.steps < 2 || self.ddim_steps == 0 || self.ddim_steps > self.steps {
            return Err(DiffusionError::Config(format!(
                "diffusion.steps ({}) must be ≥ 2 and diffusion.ddim_steps ({}) in 1..=steps",
                self.steps, self.ddim_steps
            )));
        }
        Ok(())
    }
}

impl TrainConfig {
    /// The default: warm-up + cosine decay from 1e-3, which converges on a 2-core CPU.
    pub fn fast() -> TrainConfig {
        TrainConfig {
            batch_size: 32,
            learning_rate: 1e-3,
            lr_schedule: LrSchedule::WarmupCosine {
                warmup_steps: 200,
                min_factor: 0.05,
            },
            epochs: 200,
            validation_fraction: 0.1,
            patience: 20,
            description_probability: 0.2,
            grad_clip: Some(1.0),
            seed: 0,
            ema_decay: Some(0.999),
        }
    }

    /// The paper's setting: Adam at a constant 1e-5, batch 32.
    pub fn paper() -> TrainConfig {
        TrainConfig {
            learning_rate: 1e-5,
            lr_schedule: LrSchedule::Constant,
            epochs: 5000,
            ..TrainConfig::fast()
        }
    }

    /// Learning rate at optimiser step `step`, `progress` ∈ [0, 1] through the run (the
    /// larger of steps done over steps planned and time spent over the time budget).
    pub fn lr_at(&self, step: usize, progress: f64) -> f64 {
        match &self.lr_schedule {
            LrSchedule::Constant => self.learning_rate,
            LrSchedule::WarmupCosine {
                warmup_steps,
                min_factor,
            } => {
                if step < *warmup_steps {
                    return self.learning_rate * (step + 1) as f64 / *warmup_steps as f64;
                }
                let cosine = 0.5 * (1.0 + (std::f64::consts::PI * progress.clamp(0.0, 1.0)).cos());
                self.learning_rate * (min_factor + (1.0 - min_factor) * cosine)
            }
        }
    }

    pub fn validate(&self) -> Result<(), DiffusionError> {
        if self.batch_size == 0 || self.learning_rate.is_nan() || self.learning_rate <= 0.0 {
            return Err(DiffusionError::Config(
                "train.batch_size and train.learning_rate must be positive".into(),
            ));
        }
        if !(0.0..1.0).contains(&self.validation_fraction) {
            return Err(DiffusionError::Config(format!(
                "train.validation_fraction {} must be in [0, 1)",
                self.validation_fraction
            )));
        }
        if let Some(decay) = self.ema_decay.filter(|d| !(0.0..1.0).contains(d)) {
            return Err(DiffusionError::Config(format!(
                "train.ema_decay {decay} must be in [0, 1)"
            )));
        }
        Ok(())
    }
}

impl Config {
    /// The paper's model and noise schedule with the fast training schedule.
    pub fn paper() -> Config {
        Config {
            model: UnetConfig::paper(),
            diffusion: DiffusionConfig::paper(),
            train: TrainConfig::fast(),
        }
    }

    pub fn tiny() -> Config {
        Config {
            model: UnetConfig::tiny(),
            diffusion: DiffusionConfig {
                steps: 20,
                ddim_steps: 5,
                ..DiffusionConfig::paper()
            },
            train: TrainConfig {
                batch_size: 4,
                lr_schedule: LrSchedule::Constant,
                epochs: 1,
                validation_fraction: 0.0,
                // A few hundred steps are too few for an average to settle.
                ema_decay: None,
                ..TrainConfig::fast()
            },
        }
    }

    pub fn validate(&self) -> Result<(), DiffusionError> {
        self.model.validate()?;
        self.diffusion.validate()?;
        self.train.validate()
    }

    /// Reads a YAML (or JSON) config file; unknown keys are errors.
    pub fn from_yaml(text: &str) -> Result<Config, DiffusionError> {
        let config: Config =
            serde_yaml::from_str(text).map_err(|e| DiffusionError::Config(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }
}
