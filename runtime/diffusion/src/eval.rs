//! The model's report card against DMP ground truth: goal position error, goal
//! orientation error, gripper switch timing and candidate acceptance, per skill.

use drom_core::Waypoint;
use serde::Serialize;

use crate::rank::Ranked;

/// How one sampled call compares with the ground-truth trajectory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CaseResult {
    pub goal_error_mm: f64,
    pub orientation_error_deg: f64,
    /// Mean |Δ index| of the gripper switches; `None` when the switch count differs.
    pub switch_error: Option<f64>,
    pub accepted: usize,
    pub candidates: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SkillReport {
    pub skill: String,
    pub cases: usize,
    pub median_goal_error_mm: f64,
    pub median_orientation_error_deg: f64,
    /// Mean over the cases whose switch count matched.
    pub mean_switch_error: Option<f64>,
    /// Fraction of all candidates the ranking accepted.
    pub accepted_fraction: f64,
    /// Calls where no candidate was accepted (the first candidate was scored instead).
    pub none_accepted: usize,
}

fn switches(waypoints: &[Waypoint]) -> Vec<usize> {
    waypoints
        .windows(2)
        .enumerate()
        .filter(|(_, w)| (w[0].gripper() > 0.0) != (w[1].gripper() > 0.0))
        .map(|(i, _)| i + 1)
        .collect()
}

pub fn angle_deg(a: &Waypoint, b: &Waypoint) -> f64 {
    let (qa, qb) = (a.quat_xyzw(), b.quat_xyzw());
    let dot: f64 = qa
        .iter()
        .zip(&qb)
        .map(|(x, y)| x * y)
        .sum::<f64>()
        .abs()
        .min(1.0);
    (2.0 * dot.acos()).to_degrees()
}

/// Scores the ranking's best candidate (or the first, when none was accepted).
pub fn evaluate_case(ranked: &Ranked, truth: &[Waypoint]) -> Option<CaseResult> {
    let chosen = ranked
        .best_candidate()
        .or_else(|| ranked.candidates.first())?;
    let (goal, truth_goal) = (chosen.waypoints.last()?, truth.last()?);
    let goal_error_mm = (0..3)
        .map(|i| (goal.0[i] - truth_goal.0[i]).powi(2))
        .sum::<f64>()
        .sqrt()
        * 1e3;
    let (s_pred, s_true) = (switches(&chosen.waypoints), switches(truth));
    let switch_error = (s_pred.len() == s_true.len() && !s_true.is_empty()).then(|| {
        s_pred
            .iter()
            .zip(&s_true)
            .map(|(a, b)| a.abs_diff(*b) as f64)
            .sum::<f64>()
            / s_true.len() as f64
    });
    Some(CaseResult {
        goal_error_mm,
        orientation_error_deg: angle_deg(goal, truth_goal),
        switch_error,
        accepted: ranked.accepted(),
        candidates: ranked.sampled(),
    })
}

pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let mid = values.len() / 2;
    if values.len() % 2 == 1 {
        values[mid]
    } else {
        0.5 * (values[mid - 1] + values[mid])
    }
}

pub fn summarize(skill: &str, results: &[CaseResult]) -> SkillReport {
    let mut goal: Vec<f64> = results.iter().map(|r| r.goal_error_mm).collect();
    let mut orientation: Vec<f64> = results.iter().map(|r| r.orientation_error_deg).collect();
    let switch: Vec<f64> = results.iter().filter_map(|r| r.switch_error).collect();
    let accepted: usize = results.iter().map(|r| r.accepted).sum();
    let candidates: usize = results.iter().map(|r| r.candidates).sum();
    SkillReport {
        skill: skill.to_string(),
        cases: results.len(),
        median_goal_error_mm: median(&mut goal),
        median_orientation_error_deg: median(&mut orientation),
        mean_switch_error: (!switch.is_empty())
            .then(|| switch.iter().sum::<f64>() / switch.len() as f64),
        accepted_fraction: accepted as f64 / candidates.max(1) as f64,
        none_accepted: results.iter().filter(|r| r.accepted == 0).count(),
    }
}
