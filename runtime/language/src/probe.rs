//! A linear classifier over sentence embeddings: which skill a request is most like, as a
//! whole, rather than which single example it is nearest.
//!
//! The nearest example decides the prediction set (the paper's score), but it is a poor
//! judge between two skills whose examples interleave ("put it on the blue one" is near
//! both `stack_cube`'s and `pick_cube`'s). A ridge regression onto ±1 skill indicators
//! weighs every example of every skill and separates them along the directions that
//! matter. Resolving sets by it routes more single-skill requests right than resolving
//! them by the nearest examples' similarities (`drom eval language` on the three
//! `tests/data/utterances_*` sets, seeds 0–2: 1,194 against 1,186 of 1,326). It is
//! fitted in closed form (one 385 × 385 Cholesky solve), so recalibrating on a skill
//! edit stays fast.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::Embedding;

/// L2 penalty of the ridge regression (on unit-norm embeddings).
pub const RIDGE: f64 = 1.0;

/// One linear output per skill over `[embedding, 1]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    /// Per skill, in the router's order: a weight per embedding dimension, then the bias.
    pub weights: Vec<Vec<f64>>,
}

impl Probe {
    /// Fits the probe on each class's embeddings (`classes[k]` are skill `k`'s). Also
    /// returns, for every embedding in input order, the outputs of the probe fitted
    /// without it (ridge regression's closed-form leave-one-out), for calibration that
    /// must not see its own point.
    pub fn fit(classes: &[&[Embedding]], ridge: f64) -> Option<(Probe, Vec<Vec<f64>>)> {
        let k = classes.len();
        let dim = classes.iter().flat_map(|c| c.first()).next()?.len();
        let n: usize = classes.iter().map(|c| c.len()).sum();
        let features = dim + 1;
        let x = DMatrix::from_fn(n, features, {
            let rows: Vec<&Embedding> = classes.iter().flat_map(|c| c.iter()).collect();
            move |i, j| {
                if j == dim {
                    1.0
                } else {
                    f64::from(rows[i].get(j).copied().unwrap_or(0.0))
                }
            }
        });
        let labels: Vec<usize> = classes
            .iter()
            .enumerate()
            .flat_map(|(c, members)| std::iter::repeat_n(c, members.len()))
            .collect();
        let y = DMatrix::from_fn(n, k, |i, c| if labels[i] == c { 1.0 } else { -1.0 });
        let gram = x.tr_mul(&x) + DMatrix::identity(features, features) * ridge;
        let cholesky = gram.cholesky()?;
        let weights = cholesky.solve(&x.tr_mul(&y)); // [features, k]
        let fitted = &x * &weights; // [n, k]
        // Leverages hᵢᵢ = xᵢᵀ·A⁻¹·xᵢ, all rows in one product.
        let spread = &x * cholesky.inverse(); // [n, features]
        let leave_one_out = (0..n)
            .map(|i| {
                let leverage = spread.row(i).dot(&x.row(i));
                // ŷ₋ᵢ = (ŷᵢ − hᵢᵢ·yᵢ) / (1 − hᵢᵢ); hᵢᵢ < 1 for ridge > 0.
                (0..k)
                    .map(|c| (fitted[(i, c)] - leverage * y[(i, c)]) / (1.0 - leverage))
                    .collect()
            })
            .collect();
        let weights = (0..k)
            .map(|c| weights.column(c).iter().copied().collect())
            .collect();
        Some((Probe { weights }, leave_one_out))
    }

    /// The probe's output for each skill: near 1 for the skill a query is like, near −1
    /// for the others.
    pub fn outputs(&self, query: &[f32]) -> Vec<f64> {
        self.weights
            .iter()
            .map(|w| {
                let (bias, weights) = w.split_last().map_or((0.0, &w[..0]), |(b, w)| (*b, w));
                bias + weights
                    .iter()
                    .zip(query)
                    .map(|(w, x)| w * f64::from(*x))
                    .sum::<f64>()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(v: [f32; 3]) -> Embedding {
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        v.iter().map(|x| x / n).collect()
    }

    #[test]
    fn the_probe_ranks_a_query_with_the_class_it_lies_among() {
        let a = [
            unit([1.0, 0.1, 0.0]),
            unit([1.0, -0.1, 0.1]),
            unit([0.9, 0.0, -0.1]),
        ];
        let b = [
            unit([0.0, 1.0, 0.1]),
            unit([0.1, 1.0, 0.0]),
            unit([-0.1, 0.9, 0.0]),
        ];
        let (probe, _) = Probe::fit(&[&a, &b], 0.1).unwrap();
        let out = probe.outputs(&unit([0.8, 0.3, 0.0]));
        assert!(out[0] > out[1], "{out:?}");
        let out = probe.outputs(&unit([0.2, 0.9, 0.0]));
        assert!(out[1] > out[0], "{out:?}");
    }

    #[test]
    fn leave_one_out_outputs_are_those_of_a_probe_fitted_without_the_point() {
        let a = [
            unit([1.0, 0.1, 0.0]),
            unit([1.0, -0.3, 0.2]),
            unit([0.7, 0.2, -0.1]),
        ];
        let b = [
            unit([0.0, 1.0, 0.1]),
            unit([0.3, 1.0, 0.0]),
            unit([-0.1, 0.9, 0.4]),
        ];
        let (_, held_out) = Probe::fit(&[&a, &b], 0.5).unwrap();
        // Point 4 is b[1]: refit without it and ask the smaller probe.
        let (without, _) = Probe::fit(&[&a, &[b[0].clone(), b[2].clone()]], 0.5).unwrap();
        let direct = without.outputs(&b[1]);
        for (closed_form, refitted) in held_out[4].iter().zip(&direct) {
            assert!(
                (closed_form - refitted).abs() < 1e-9,
                "{:?} against {direct:?}",
                held_out[4]
            );
        }
    }
}
