//! Candidate ranking: reject what the robot must not run, then pick the consensus.
//!
//! A candidate is rejected when a waypoint leaves the robot's workspace box, when one step
//! between waypoints is longer than the skill ever moves in its data (× 1.5 + 5 mm), or when
//! its gripper pattern (open/close sequence) differs from the skill's. Among the accepted,
//! the **score** is the mean RMS position distance to the other accepted candidates, and
//! the lowest wins: the medoid, the trajectory the model agrees on most, which keeps a
//! lone outlier from being chosen.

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
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ranked {
    pub candidates: Vec<Candidate>,
    /// Index of the chosen candidate; `None` when every candidate was rejected.
    pub best: Option<usize>,
}

impl Ranked {
    pub fn accepted(&self) -> usize {
        self.candidates
            .iter()
            .filter(|c| c.rejection.is_none())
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
        })
        .collect();
    let accepted: Vec<usize> = (0..candidates.len())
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
    let best = accepted.iter().copied().min_by(|&a, &b| {
        let (sa, sb) = (candidates[a].score, candidates[b].score);
        sa.partial_cmp(&sb).unwrap_or(std::cmp::Ordering::Equal)
    });
    Ranked { candidates, best }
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
