//! Counting and summarising, shared by the harnesses.

use drom_core::plan::PlanStep;
use serde::Serialize;

/// Right answers out of all.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Tally {
    /// Lines counted.
    pub n: usize,
    /// Lines right.
    pub correct: usize,
}

impl Tally {
    /// Counts one line.
    pub fn add(&mut self, correct: bool) {
        self.n += 1;
        self.correct += usize::from(correct);
    }

    /// `correct` as a percentage of `n` (0 for none).
    pub fn percent(&self) -> f64 {
        100.0 * self.correct as f64 / self.n.max(1) as f64
    }

    /// The sum of several tallies.
    pub fn total<'a>(tallies: impl Iterator<Item = &'a Tally>) -> Tally {
        tallies.fold(Tally::default(), |a, t| Tally {
            n: a.n + t.n,
            correct: a.correct + t.correct,
        })
    }
}

/// The `q` quantile (0..1) of `sorted` by the nearest rank; NaN when empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[index]
}

/// A produced plan (`None`: a refusal) is right when it equals one of the gold plans, or
/// when both refuse.
pub fn matches_gold(gold: &Option<Vec<Vec<PlanStep>>>, produced: &Option<Vec<PlanStep>>) -> bool {
    match (gold, produced) {
        (None, None) => true,
        (Some(gold), Some(plan)) => gold.iter().any(|g| g == plan),
        _ => false,
    }
}
