//! The canonical system and the Gaussian basis of the forcing term.

use drom_core::skill::BasisSpacing;

/// `ψ_i` below `exp(-CUTOFF)` are treated as zero (≈ 1e-13 of the peak); this keeps a
/// forcing evaluation to the ~12 basis functions near `x` instead of all `N`.
const CUTOFF: f64 = 30.0;

/// Gaussian basis functions over the phase `x ∈ (0, 1]`, centres sorted decreasing
/// (phase decays over time).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Basis {
    centers: Vec<f64>,
    widths: Vec<f64>,
}

impl Basis {
    pub(crate) fn new(n_basis: usize, alpha_x: f64, spacing: BasisSpacing) -> Basis {
        let last = (n_basis.max(2) - 1) as f64;
        let x_end = (-alpha_x).exp();
        let centers: Vec<f64> = (0..n_basis.max(2))
            .map(|i| {
                let s = i as f64 / last;
                match spacing {
                    BasisSpacing::Time => (-alpha_x * s).exp(),
                    BasisSpacing::Phase => 1.0 - (1.0 - x_end) * s,
                }
            })
            .collect();
        let mut widths: Vec<f64> = centers
            .windows(2)
            .map(|w| 1.0 / (w[0] - w[1]).powi(2))
            .collect();
        let last_width = widths.last().copied().unwrap_or(1.0);
        widths.push(last_width);
        Basis { centers, widths }
    }

    pub(crate) fn len(&self) -> usize {
        self.centers.len()
    }

    /// Calls `visit(i, ψ_i(x))` for every basis function that is not negligible at `x`.
    pub(crate) fn for_each_active(&self, x: f64, mut visit: impl FnMut(usize, f64)) {
        // Centres decrease: find the first centre below x, then walk outwards both ways.
        let split = self.centers.partition_point(|&c| c > x);
        for i in (0..split).rev() {
            let e = self.widths[i] * (x - self.centers[i]).powi(2);
            if e > CUTOFF {
                break;
            }
            visit(i, (-e).exp());
        }
        for i in split..self.centers.len() {
            let e = self.widths[i] * (x - self.centers[i]).powi(2);
            if e > CUTOFF {
                break;
            }
            visit(i, (-e).exp());
        }
    }

    /// `Σ ψ_i w_i / Σ ψ_i` for several weight vectors at once.
    pub(crate) fn normalized<const D: usize>(&self, x: f64, weights: &[[f64; D]]) -> [f64; D] {
        let mut sum = [0.0; D];
        let mut total = 0.0;
        self.for_each_active(x, |i, psi| {
            total += psi;
            for d in 0..D {
                sum[d] += psi * weights[i][d];
            }
        });
        if total > 1e-300 {
            sum.map(|s| s / total)
        } else {
            [0.0; D]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_sum_matches_full_sum() {
        let basis = Basis::new(200, 4.6, BasisSpacing::Time);
        let weights: Vec<[f64; 1]> = (0..200).map(|i| [(i as f64 * 0.37).sin()]).collect();
        for &x in &[1.0, 0.7, 0.2, 0.05, 0.011] {
            let mut num = 0.0;
            let mut den = 0.0;
            for (i, weight) in weights.iter().enumerate() {
                let psi = (-basis.widths[i] * (x - basis.centers[i]).powi(2)).exp();
                num += psi * weight[0];
                den += psi;
            }
            assert!((basis.normalized(x, &weights)[0] - num / den).abs() < 1e-9);
        }
    }
}
