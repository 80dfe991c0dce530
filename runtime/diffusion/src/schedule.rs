//! The forward process: β_t, ᾱ_t, and the DDIM timestep subsequence.

use crate::config::{DiffusionConfig, ScheduleKind};

/// β is capped below 1 so that ᾱ_t stays positive and x̂₀ = (x_t − √(1−ᾱ)ε)/√ᾱ is defined.
const MAX_BETA: f64 = 0.999;

#[derive(Clone, Debug, PartialEq)]
pub struct NoiseSchedule {
    pub betas: Vec<f64>,
    /// ᾱ_t = ∏_{s ≤ t} (1 − β_s), index t = 0..N−1.
    pub alphas_cumprod: Vec<f64>,
}

impl NoiseSchedule {
    pub fn new(config: &DiffusionConfig) -> NoiseSchedule {
        let n = config.steps;
        let betas: Vec<f64> = match config.schedule {
            ScheduleKind::Exponential {
                beta_start,
                beta_end,
            } => {
                // MPD: β(x) = β₀ exp(a x), x evenly spaced on [0, N], a = ln(β_N / β₀) / N.
                let a = (beta_end / beta_start).ln() / n as f64;
                (0..n)
                    .map(|i| {
                        let x = i as f64 * n as f64 / (n - 1).max(1) as f64;
                        (beta_start * (a * x).exp()).min(MAX_BETA)
                    })
                    .collect()
            }
            ScheduleKind::Cosine { s } => {
                let f = |t: f64| {
                    (((t / n as f64) + s) / (1.0 + s) * std::f64::consts::FRAC_PI_2)
                        .cos()
                        .powi(2)
                };
                (0..n)
                    .map(|i| (1.0 - f((i + 1) as f64) / f(i as f64)).clamp(0.0, MAX_BETA))
                    .collect()
            }
        };
        let mut alphas_cumprod = Vec::with_capacity(n);
        let mut product = 1.0;
        for beta in &betas {
            product *= 1.0 - beta;
            alphas_cumprod.push(product);
        }
        NoiseSchedule {
            betas,
            alphas_cumprod,
        }
    }

    pub fn steps(&self) -> usize {
        self.betas.len()
    }

    /// `k` timesteps from N−1 down to 0, evenly spaced (DDIM's subsequence).
    pub fn ddim_timesteps(&self, k: usize) -> Vec<usize> {
        let n = self.steps();
        let k = k.clamp(1, n);
        if k == 1 {
            return vec![n - 1];
        }
        (0..k)
            .rev()
            .map(|i| ((i as f64) * (n - 1) as f64 / (k - 1) as f64).round() as usize)
            .collect()
    }
}
