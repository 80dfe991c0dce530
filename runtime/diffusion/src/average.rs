//! An exponential moving average of the weights during training: the network sampled.
//!
//! The last weights of a run carry the noise of its last few hundred gradient steps; their
//! average over those steps sits nearer the minimum the steps circle (DDPM, MPD and most
//! diffusion models sample from such an average). The average is passive: training itself
//! follows the raw weights, so a run with it is the same run as without it.

use burn::module::{ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;

use crate::DiffusionError;
use crate::model::TemporalUnet;

pub struct WeightAverage {
    average: TemporalUnet,
    decay: f64,
    updates: usize,
    /// A fresh average warms up; one resumed from an earlier run does not.
    warm_up: bool,
}

impl WeightAverage {
    /// An average that starts at `start` (moved off autodiff) and forgets at `decay` per
    /// step once warmed up.
    pub fn new(start: &TemporalUnet, decay: f64) -> WeightAverage {
        WeightAverage {
            average: start.valid(),
            decay,
            updates: 0,
            warm_up: true,
        }
    }

    /// An earlier run's average, continued at `decay` from its first update.
    pub fn resume(average: &TemporalUnet, decay: f64) -> WeightAverage {
        WeightAverage {
            warm_up: false,
            ..WeightAverage::new(average, decay)
        }
    }

    /// The decay of the next update: short memory at first, so the average does not hold
    /// on to the weights it started from (as TensorFlow's and timm's averages warm up).
    fn next_decay(&self) -> f64 {
        if !self.warm_up {
            return self.decay;
        }
        let n = self.updates as f64;
        self.decay.min((1.0 + n) / (10.0 + n))
    }

    /// Moves the average towards `weights` (same structure, autodiff or not).
    pub fn update(&mut self, weights: &TemporalUnet) -> Result<(), DiffusionError> {
        let decay = self.next_decay();
        let mut collect = Collect(Vec::new());
        weights.valid().visit(&mut collect);
        let mut blend = Blend {
            raw: collect.0.into_iter(),
            keep: decay,
            mismatch: None,
        };
        let average = self.average.clone().map(&mut blend);
        if let Some(why) = blend.mismatch.or_else(|| {
            blend
                .raw
                .next()
                .map(|_| "the weights have more parameters than the average".to_string())
        }) {
            return Err(DiffusionError::Config(format!(
                "weight average does not match the network: {why}"
            )));
        }
        self.average = average;
        self.updates += 1;
        Ok(())
    }

    pub fn model(&self) -> &TemporalUnet {
        &self.average
    }
}

/// Every float parameter, flattened, in visiting order (the same order for every network
/// of one config, whatever their parameter ids).
struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value = param.val();
        let numel = value.shape().num_elements();
        self.0.push(value.reshape([numel]));
    }
}

/// `average ← keep · average + (1 − keep) · raw`, parameter by parameter in visiting order.
struct Blend {
    raw: std::vec::IntoIter<Tensor<1>>,
    keep: f64,
    mismatch: Option<String>,
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(raw) = self.raw.next() else {
            self.mismatch
                .get_or_insert_with(|| "the weights have fewer parameters".into());
            return param;
        };
        let keep = self.keep;
        let mut mismatch = None;
        let param = param.map(|average| {
            let shape = average.shape();
            if raw.shape().num_elements() != shape.num_elements() {
                mismatch = Some(format!(
                    "a parameter of {} values against {}",
                    shape.num_elements(),
                    raw.shape().num_elements()
                ));
                return average;
            }
            average.mul_scalar(keep) + raw.reshape(shape).mul_scalar(1.0 - keep)
        });
        if let Some(m) = mismatch {
            self.mismatch.get_or_insert(m);
        }
        param
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::config::UnetConfig;

    fn flat(model: &TemporalUnet) -> Vec<f32> {
        let mut collect = Collect(Vec::new());
        model.visit(&mut collect);
        collect
            .0
            .into_iter()
            .flat_map(|t| t.into_data().try_to_vec::<f32>().unwrap())
            .collect()
    }

    #[test]
    fn the_average_blends_by_the_warming_decay_whatever_the_parameter_ids() {
        let device = Device::flex();
        device.seed(1);
        let config = UnetConfig::tiny();
        let (a, b) = (
            TemporalUnet::new(&config, &device),
            TemporalUnet::new(&config, &device),
        );
        let mut average = WeightAverage::new(&a, 0.99);
        // First update: decay min(0.99, 1/10).
        average.update(&b).unwrap();
        let (fa, fb, fm) = (flat(&a), flat(&b), flat(average.model()));
        assert_eq!(fm.len(), fa.len());
        let gap = fa
            .iter()
            .zip(&fb)
            .zip(&fm)
            .map(|((x, y), m)| (0.1 * x + 0.9 * y - m).abs())
            .fold(0.0, f32::max);
        assert!(gap < 1e-6, "blend is {gap} off");
        assert!(fa != fb);
        // Far into a run the decay is the configured one.
        average.updates = 10_000;
        assert!((average.next_decay() - 0.99).abs() < 1e-12);
        // A resumed average keeps what it had learned from its first update.
        assert!((WeightAverage::resume(&a, 0.99).next_decay() - 0.99).abs() < 1e-12);
    }

    #[test]
    fn a_network_of_another_size_is_refused() {
        let device = Device::flex();
        let small = TemporalUnet::new(&UnetConfig::tiny(), &device);
        let wider = TemporalUnet::new(
            &UnetConfig {
                base_channels: UnetConfig::tiny().base_channels * 2,
                ..UnetConfig::tiny()
            },
            &device,
        );
        let mut average = WeightAverage::new(&small, 0.9);
        let err = average.update(&wider).unwrap_err().to_string();
        assert!(err.contains("does not match"), "{err}");
    }
}
