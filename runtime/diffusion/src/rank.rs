//! Candidate ranking: reject what the robot must not run, then pick the consensus.
//!
//! A candidate is rejected when a waypoint leaves the robot's workspace box, when one step
//! between waypoints is longer than the skill ever moves in its data (× 1.5 + 5 mm), or when
//! its gripper pattern (open/close sequence) differs from the skill's. Among the accepted,
//! the **score** is the mean RMS position distance to the other accepted candidates, and
//! the lowest wins: the medoid, the trajectory the model agrees on most, which keeps a
//! lone outlier from being chosen.
//!
//! The candidates then vote: the waypoint-by-waypoint mean of the medoid's cluster (the
//! accepted candidates within [`CLUSTER_RADIUS`] × the lower-median distance to it, so a distant
//! mode is not averaged in) joins them as one more candidate, checked and scored like the
//! others. Each sample's goal scatters around what the model means; the mean of several
//! scatters less: on the kinematic report card (`drom eval kinematic --cases 4`, a model
//! trained 38 000 steps) the median over the 17 skills of their median goal errors is
//! 2.2 mm with it and 4.5 mm with the medoid, and the orientation errors about halve.

use drom_core::Waypoint;
use drom_core::robot::Aabb;
use serde::Serialize;

use crate::data::SkillMeta;

#[derive(Clone, Debug, PartialEq)]
pub struct RankLimits {
    pub workspace: Aabb,
    pub max_step_m: f64,
    pub gripper_pattern: Vec<i8>,
}

impl RankLimits {
    pub fn for_skill(skill: &SkillMeta, workspace: Aabb) -> RankLimits {
        RankLimits {
            workspace,
            max_step_m: f64::from(skill.max_step_m) * 1.5 + 0.005,
            gripper_pattern: skill.gripper_pattern.clone(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Rejection {
    NonFinite { waypoint: usize },
    Workspace { waypoint: usize, position: [f64; 3] },
    Jump { waypoint: usize, step_m: f64 },
    Gripper { found: Vec<i8>, expected: Vec<i8> },
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::NonFinite { waypoint } => {
                write!(f, "non-finite value at waypoint {waypoint}")
            }
            Rejection::Workspace { waypoint, position } => write!(
                f,
                "waypoint {waypoint} at ({:.3}, {:.3}, {:.3}) leaves the workspace",
                position[0], position[1], position[2]
            ),
            Rejection::Jump { waypoint, step_m } => {
                write!(
                    f,
                    "jump of {:.1} mm before waypoint {waypoint}",
                    step_m * 1e3
                )
            }
            Rejection::Gripper { found, expected } => {
                write!(f, "gripper pattern {found:?}, expected {expected:?}")
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Candidate {
    pub waypoints: Vec<Waypoint>,
    pub rejection: Option<Rejection>,
    /// Consensus distance (m) for accepted candidates; lower is better.
    pub score: Option<f64>,
    /// For the mean of the medoid's cluster: how many sampled candidates it averages.
    /// `None` for a sampled candidate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_of: Option<usize>,
}

/// Accepted candidates within this multiple of the lower-median distance to the medoid
/// are averaged into the consensus candidate. At 3 the cluster held every accepted
/// candidate of the kinematic report card's calls (the errors of averaging them all);
/// 1.5 left some out and did a little worse.
pub const CLUSTER_RADIUS: f64 = 3.0;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ranked {
    pub candidates: Vec<Candidate>,
    /// Index of the chosen candidate; `None` when every candidate was rejected.
    pub best: Option<usize>,
}

impl Ranked {
    /// Sampled candidates the checks accepted (the consensus candidate not counted).
    pub fn accepted(&self) -> usize {
        self.candidates
            .iter()
            .filter(|c| c.rejection.is_none() && c.mean_of.is_none())
            .count()
    }

    /// Candidates the model sampled (the consensus candidate not counted).
    pub fn sampled(&self) -> usize {
        self.candidates
            .iter()
            .filter(|c| c.mean_of.is_none())
            .count()
    }

    pub fn best_candidate(&self) -> Option<&Candidate> {
        self.best.map(|i| &self.candidates[i])
    }
}

pub fn check(waypoints: &[Waypoint], limits: &RankLimits) -> Option<Rejection> {
    for (i, w) in waypoints.iter().enumerate() {
        if w.0.iter().any(|v| !v.is_finite()) {
            return Some(Rejection::NonFinite { waypoint: i });
        }
        let p = [w.0[0], w.0[1], w.0[2]];
        if !limits.workspace.contains(p) {
            return Some(Rejection::Workspace {
                waypoint: i,
                position: p,
            });
        }
    }
    for (i, pair) in waypoints.windows(2).enumerate() {
        let step = distance(&pair[0], &pair[1]);
        if step > limits.max_step_m {
            return Some(Rejection::Jump {
                waypoint: i + 1,
                step_m: step,
            });
        }
    }
    let found = drom_core::gripper_pattern(waypoints.iter().map(Waypoint::gripper));
    if !limits.gripper_pattern.is_empty() && found != limits.gripper_pattern {
        return Some(Rejection::Gripper {
            found,
            expected: limits.gripper_pattern.clone(),
        });
    }
    None
}

pub fn rank(trajectories: Vec<Vec<Waypoint>>, limits: &RankLimits) -> Ranked {
    let mut candidates: Vec<Candidate> = trajectories
        .into_iter()
        .map(|waypoints| Candidate {
            rejection: check(&waypoints, limits),
            waypoints,
            score: None,
            mean_of: None,
        })
        .collect();
    let mut accepted: Vec<usize> = (0..candidates.len())
        .filter(|&i| candidates[i].rejection.is_none())
        .collect();
    for &i in &accepted {
        let others = accepted.iter().filter(|&&j| j != i);
        let (sum, n) = others.fold((0.0, 0usize), |(s, n), &j| {
            (
                s + rms_distance(&candidates[i].waypoints, &candidates[j].waypoints),
                n + 1,
            )
        });
        candidates[i].score = Some(if n == 0 { 0.0 } else { sum / n as f64 });
    }
    let medoid = best_scored(&candidates, &accepted);
    if let Some(mean) = medoid.and_then(|m| consensus(&candidates, &accepted, m, limits)) {
        if mean.rejection.is_none() {
            accepted.push(candidates.len());
        }
        candidates.push(mean);
    }
    let best = best_scored(&candidates, &accepted);
    Ranked { candidates, best }
}

/// The accepted candidate with the lowest score.
fn best_scored(candidates: &[Candidate], accepted: &[usize]) -> Option<usize> {
    accepted.iter().copied().min_by(|&a, &b| {
        let (sa, sb) = (candidates[a].score, candidates[b].score);
        sa.partial_cmp(&sb).unwrap_or(std::cmp::Ordering::Equal)
    })
}

/// The mean of the medoid's cluster, checked and, when accepted, scored against the sampled
/// accepted candidates as they are scored against each other; `None` when the cluster is
/// the medoid alone.
fn consensus(
    candidates: &[Candidate],
    accepted: &[usize],
    medoid: usize,
    limits: &RankLimits,
) -> Option<Candidate> {
    let centre = &candidates[medoid].waypoints;
    let mut distances: Vec<f64> = accepted
        .iter()
        .filter(|&&j| j != medoid)
        .map(|&j| rms_distance(centre, &candidates[j].waypoints))
        .collect();
    if distances.is_empty() {
        return None;
    }
    distances.sort_by(f64::total_cmp);
    // The lower median: of two others, the nearer, so an outlier does not set the radius.
    let radius = CLUSTER_RADIUS * distances[(distances.len() - 1) / 2];
    let members: Vec<&[Waypoint]> = accepted
        .iter()
        .map(|&j| candidates[j].waypoints.as_slice())
        .filter(|w| w.len() == centre.len() && rms_distance(centre, w) <= radius)
        .collect();
    if members.len() < 2 {
        return None;
    }
    let waypoints = mean_trajectory(centre, &members);
    let rejection = check(&waypoints, limits);
    let score = rejection.is_none().then(|| {
        let sum: f64 = accepted
            .iter()
            .map(|&j| rms_distance(&waypoints, &candidates[j].waypoints))
            .sum();
        sum / accepted.len() as f64
    });
    Some(Candidate {
        rejection,
        waypoints,
        score,
        mean_of: Some(members.len()),
    })
}

/// Waypoint by waypoint: mean positions, the mean of quaternions put on `centre`'s
/// hemisphere (renormalised), the majority gripper command (`centre`'s on a tie), and
/// `centre`'s first waypoint exactly (every candidate starts at the given pose).
fn mean_trajectory(centre: &[Waypoint], members: &[&[Waypoint]]) -> Vec<Waypoint> {
    let n = members.len() as f64;
    let mut out: Vec<Waypoint> = centre
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let mut w = [0.0; 8];
            for m in members {
                let flip = if (3..7).map(|k| m[i].0[k] * c.0[k]).sum::<f64>() < 0.0 {
                    -1.0
                } else {
                    1.0
                };
                (0..3).for_each(|k| w[k] += m[i].0[k] / n);
                (3..7).for_each(|k| w[k] += flip * m[i].0[k] / n);
                w[7] += m[i].0[7].signum();
            }
            let norm = (3..7).map(|k| w[k] * w[k]).sum::<f64>().sqrt();
            if norm > 1e-9 {
                (3..7).for_each(|k| w[k] /= norm);
            } else {
                w[3..7].copy_from_slice(&c.0[3..7]);
            }
            w[7] = if w[7] == 0.0 { c.0[7] } else { w[7].signum() };
            Waypoint(w)
        })
        .collect();
    if let (Some(first), Some(start)) = (out.first_mut(), centre.first()) {
        *first = *start;
    }
    out
}

fn distance(a: &Waypoint, b: &Waypoint) -> f64 {
    (0..3)
        .map(|i| (a.0[i] - b.0[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn rms_distance(a: &[Waypoint], b: &[Waypoint]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    let sum: f64 = a.iter().zip(b).map(|(x, y)| distance(x, y).powi(2)).sum();
    (sum / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn waypoint(x: f64, q: [f64; 4], gripper: f64) -> Waypoint {
        Waypoint([x, 0.0, 0.3, q[0], q[1], q[2], q[3], gripper])
    }

    #[test]
    fn the_mean_aligns_quaternion_signs_and_takes_the_majority_gripper() {
        let half = std::f64::consts::FRAC_1_SQRT_2;
        let centre = vec![
            waypoint(0.1, [0.0, 0.0, 0.0, 1.0], -1.0),
            waypoint(0.2, [0.0, 0.0, half, half], 1.0),
        ];
        // The same rotation written with the other sign must not cancel out.
        let flipped = vec![
            waypoint(0.1, [0.0, 0.0, 0.0, 1.0], -1.0),
            waypoint(0.4, [0.0, 0.0, -half, -half], 1.0),
        ];
        let third = vec![
            waypoint(0.1, [0.0, 0.0, 0.0, 1.0], -1.0),
            waypoint(0.3, [0.0, 0.0, half, half], -1.0),
        ];
        let mean = mean_trajectory(&centre, &[&centre, &flipped, &third]);
        assert_eq!(mean[0], centre[0]);
        let last = mean[1].0;
        assert!((last[0] - 0.3).abs() < 1e-12, "{last:?}");
        assert!((last[5] - half).abs() < 1e-12 && (last[6] - half).abs() < 1e-12);
        assert_eq!(last[7], 1.0);
    }
}
