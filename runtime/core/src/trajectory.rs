use crate::Pose;

/// The paper's fixed trajectory horizon (MPD's `H = 64`).
pub const DEFAULT_HORIZON: usize = 64;

/// Quaternions further than this from unit norm are rejected.
const UNIT_NORM_TOLERANCE: f64 = 1e-3;

/// One waypoint `[px, py, pz, qx, qy, qz, qw, g]`: metres, a unit quaternion, and the
/// gripper command (`-1` open, `+1` closed), in the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Waypoint(pub [f64; 8]);

impl Waypoint {
    /// A waypoint at `pose` with gripper command `gripper`.
    pub fn from_pose(pose: &Pose, gripper: f64) -> Waypoint {
        let p = pose.position;
        let [qx, qy, qz, qw] = pose.quat_xyzw();
        Waypoint([p.x, p.y, p.z, qx, qy, qz, qw, gripper])
    }

    /// The pose part (the quaternion is normalised).
    pub fn pose(&self) -> Pose {
        let w = &self.0;
        Pose::from_xyz_quat([w[0], w[1], w[2]], [w[3], w[4], w[5], w[6]])
    }

    /// The gripper command.
    pub fn gripper(&self) -> f64 {
        self.0[7]
    }

    /// The quaternion part `[qx, qy, qz, qw]` as stored.
    pub fn quat_xyzw(&self) -> [f64; 4] {
        [self.0[3], self.0[4], self.0[5], self.0[6]]
    }
}

/// Why a sequence of waypoints is not a [`Trajectory`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrajectoryDefect {
    /// No waypoints at all.
    #[error("trajectory has no waypoints")]
    Empty,
    /// A NaN or infinity.
    #[error("waypoint {index}: value is not finite")]
    NonFinite {
        /// The waypoint's index.
        index: usize,
    },
    /// A quaternion whose norm is not 1.
    #[error("waypoint {index}: quaternion norm is {norm:.6}, expected 1")]
    NonUnitQuaternion {
        /// The waypoint's index.
        index: usize,
        /// Its norm.
        norm: f64,
    },
    /// A quaternion on the other hemisphere from its predecessor.
    #[error("waypoint {index}: quaternion flips sign from the previous waypoint")]
    SignFlip {
        /// The waypoint's index.
        index: usize,
    },
    /// A gripper command outside `[-1, 1]`.
    #[error("waypoint {index}: gripper command {value} is outside [-1, 1]")]
    BadGripper {
        /// The waypoint's index.
        index: usize,
        /// The command.
        value: f64,
    },
}

/// A checked sequence of waypoints: finite, unit quaternions, sign-continuous, gripper in
/// `[-1, 1]`. Build it with [`Trajectory::new`]; everything downstream may rely on that.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    waypoints: Vec<Waypoint>,
}

impl Trajectory {
    /// Checks the waypoints and wraps them.
    pub fn new(waypoints: Vec<Waypoint>) -> Result<Trajectory, TrajectoryDefect> {
        if waypoints.is_empty() {
            return Err(TrajectoryDefect::Empty);
        }
        let mut previous: Option<[f64; 4]> = None;
        for (index, waypoint) in waypoints.iter().enumerate() {
            if waypoint.0.iter().any(|v| !v.is_finite()) {
                return Err(TrajectoryDefect::NonFinite { index });
            }
            let q = waypoint.quat_xyzw();
            let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > UNIT_NORM_TOLERANCE {
                return Err(TrajectoryDefect::NonUnitQuaternion { index, norm });
            }
            if let Some(p) = previous
                && dot4(&p, &q) < 0.0
            {
                return Err(TrajectoryDefect::SignFlip { index });
            }
            let gripper = waypoint.gripper();
            if !(-1.0..=1.0).contains(&gripper) {
                return Err(TrajectoryDefect::BadGripper {
                    index,
                    value: gripper,
                });
            }
            previous = Some(q);
        }
        Ok(Trajectory { waypoints })
    }

    /// The waypoints.
    pub fn waypoints(&self) -> &[Waypoint] {
        &self.waypoints
    }

    /// Number of waypoints.
    pub fn len(&self) -> usize {
        self.waypoints.len()
    }

    /// Always false: a trajectory has at least one waypoint.
    pub fn is_empty(&self) -> bool {
        self.waypoints.is_empty()
    }

    /// The first waypoint.
    pub fn first(&self) -> &Waypoint {
        &self.waypoints[0]
    }

    /// The last waypoint.
    pub fn last(&self) -> &Waypoint {
        &self.waypoints[self.waypoints.len() - 1]
    }

    /// The gripper commands snapped to `±1`, with consecutive repeats removed: the
    /// skill's gripper pattern, e.g. `[-1, 1]` for a pick.
    pub fn gripper_pattern(&self) -> Vec<i8> {
        gripper_pattern(self.waypoints.iter().map(Waypoint::gripper))
    }
}

/// The sequence of distinct gripper states (snapped to `±1`) in a series of commands.
pub fn gripper_pattern(commands: impl IntoIterator<Item = f64>) -> Vec<i8> {
    let mut pattern: Vec<i8> = Vec::new();
    for command in commands {
        let state = if command > 0.0 { 1 } else { -1 };
        if pattern.last() != Some(&state) {
            pattern.push(state);
        }
    }
    pattern
}

fn dot4(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn waypoint(q: [f64; 4], g: f64) -> Waypoint {
        Waypoint([0.0, 0.0, 0.0, q[0], q[1], q[2], q[3], g])
    }

    fn check(waypoints: Vec<Waypoint>, expected: Result<(), TrajectoryDefect>) {
        assert_eq!(Trajectory::new(waypoints).map(|_| ()), expected);
    }

    #[test]
    fn validation() {
        let id = [0.0, 0.0, 0.0, 1.0];
        check(vec![waypoint(id, -1.0), waypoint(id, 1.0)], Ok(()));
        check(vec![], Err(TrajectoryDefect::Empty));
        check(
            vec![waypoint(id, -1.0), waypoint([0.0, 0.0, 0.0, f64::NAN], 1.0)],
            Err(TrajectoryDefect::NonFinite { index: 1 }),
        );
        check(
            vec![waypoint([0.0, 0.0, 0.0, 0.0], 1.0)],
            Err(TrajectoryDefect::NonUnitQuaternion {
                index: 0,
                norm: 0.0,
            }),
        );
        check(
            vec![waypoint(id, 1.0), waypoint([0.0, 0.0, 0.0, -1.0], 1.0)],
            Err(TrajectoryDefect::SignFlip { index: 1 }),
        );
        check(
            vec![waypoint(id, 2.0)],
            Err(TrajectoryDefect::BadGripper {
                index: 0,
                value: 2.0,
            }),
        );
    }

    #[test]
    fn gripper_pattern_collapses_repeats() {
        assert_eq!(
            gripper_pattern([-1.0, -1.0, 1.0, 1.0, -1.0]),
            vec![-1, 1, -1]
        );
    }
}
