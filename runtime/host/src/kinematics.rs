//! Arm kinematics from a URDF: forward kinematics, damped-least-squares IK, and the
//! feasibility check a trajectory passes before it is sent (every waypoint reachable
//! within joint limits, joint speeds within limits at the planned timing).

use std::path::Path;

use drom_core::Pose;
use drom_core::robot::KinematicsSpec;
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::HostError;

/// Position tolerance IK converges to, metres.
pub const IK_POSITION_TOLERANCE_M: f64 = 1e-4;
/// Orientation tolerance IK converges to, radians.
pub const IK_ORIENTATION_TOLERANCE_RAD: f64 = 1e-3;
/// Along a path, a waypoint counts as reached this close (metres, radians): the
/// controller tracks within millimetres anyway, and a waypoint at a joint limit may be
/// reachable only to a fraction of a degree.
pub const TRACK_POSITION_TOLERANCE_M: f64 = 2e-3;
/// See [`TRACK_POSITION_TOLERANCE_M`].
pub const TRACK_ORIENTATION_TOLERANCE_RAD: f64 = 0.03;
/// Weight of the joint-centring gradient in the IK's null space.
const NULL_SPACE_GAIN: f64 = 0.02;

/// One moving joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainJoint {
    /// Its URDF name.
    pub name: String,
    /// Fixed transform from the previous moving joint's frame (fixed joints folded in).
    pub origin: Isometry3<f64>,
    /// Rotation axis in the joint's frame (unit).
    pub axis: Vector3<f64>,
    /// Lower limit, rad.
    pub lower: f64,
    /// Upper limit, rad.
    pub upper: f64,
    /// Speed limit, rad/s.
    pub max_velocity: f64,
    /// Acceleration limit, rad/s², when the robot gives one.
    pub max_acceleration: Option<f64>,
    /// Jerk limit, rad/s³, when the robot gives one.
    pub max_jerk: Option<f64>,
}

fn limits_note(at_limit: &[String]) -> String {
    if at_limit.is_empty() {
        String::new()
    } else {
        format!("; at its limit: {}", at_limit.join(", "))
    }
}

/// A serial chain of revolute joints from base link to TCP.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The moving joints, base to tip.
    pub joints: Vec<ChainJoint>,
    /// From the last joint's frame to the TCP (fixed joints and the TCP offset).
    pub tip: Isometry3<f64>,
}

/// Why IK or feasibility failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Infeasible {
    /// No joint configuration within limits reaches the pose.
    #[error(
        "waypoint {waypoint}: unreachable (closest {position_error_mm:.1} mm, {orientation_error_deg:.1}° away{})",
        limits_note(.at_limit)
    )]
    Unreachable {
        /// Waypoint index.
        waypoint: usize,
        /// Remaining position error, mm.
        position_error_mm: f64,
        /// Remaining orientation error, degrees.
        orientation_error_deg: f64,
        /// Joints the closest configuration holds at a limit (`name=radians`): usually
        /// why it stops short.
        at_limit: Vec<String>,
    },
    /// The first waypoint's joints are not the measured ones: the arm would jump to
    /// another configuration.
    #[error(
        "waypoint 0: joint `{joint}` is {degrees:.1}° from where it is measured (tolerance {tolerance_deg:.1}°)"
    )]
    AwayFromStart {
        /// Joint name.
        joint: String,
        /// How far, degrees.
        degrees: f64,
        /// The robot's tolerance, degrees.
        tolerance_deg: f64,
    },
    /// A joint's acceleration or jerk would exceed its limit, the arm at rest before the
    /// first sample and after the last.
    #[error("sample {sample}: joint `{joint}` {what} {value:.1}, limit {limit:.1}")]
    JointTooAbrupt {
        /// The sample it happens at.
        sample: usize,
        /// Joint name.
        joint: String,
        /// `acceleration (rad/s²)` or `jerk (rad/s³)`.
        what: &'static str,
        /// The time derivative's order: 2 for acceleration, 3 for jerk.
        order: u8,
        /// Required value.
        value: f64,
        /// Allowed value.
        limit: f64,
    },
    /// A joint would move faster than allowed.
    #[error("waypoints {waypoint}..{}: joint `{joint}` at {speed:.2} rad/s, limit {limit:.2} rad/s", .waypoint + 1)]
    JointTooFast {
        /// First waypoint of the pair.
        waypoint: usize,
        /// Joint name.
        joint: String,
        /// Required speed.
        speed: f64,
        /// Allowed speed.
        limit: f64,
    },
}

fn isometry(origin: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = origin.xyz.0;
    let [roll, pitch, yaw] = origin.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn to_isometry(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(pose.position), pose.orientation)
}

fn to_pose(isometry: &Isometry3<f64>) -> Pose {
    Pose {
        position: isometry.translation.vector,
        orientation: isometry.rotation,
    }
}

impl Chain {
    /// Reads the chain `spec.base_link → spec.tip_link` from `spec.urdf`, with the TCP
    /// offset appended.
    pub fn load(spec: &KinematicsSpec) -> Result<Chain, HostError> {
        let robot = urdf_rs::read_file(&spec.urdf).map_err(|error| HostError::Robot {
            path: spec.urdf.clone(),
            message: format!("cannot read URDF: {error}"),
        })?;
        let mut chain = Chain::from_urdf(
            &robot,
            &spec.urdf,
            &spec.base_link,
            &spec.tip_link,
            &spec.tcp_offset,
        )?;
        chain
            .limit_dynamics(&spec.max_acceleration_rad_s2, &spec.max_jerk_rad_s3)
            .map_err(|message| HostError::Robot {
                path: spec.urdf.clone(),
                message,
            })?;
        Ok(chain)
    }

    /// Sets every joint's acceleration and jerk limits, base to tip; an empty list leaves
    /// that limit unchecked.
    pub fn limit_dynamics(&mut self, acceleration: &[f64], jerk: &[f64]) -> Result<(), String> {
        for (values, what) in [
            (acceleration, "joint_acceleration_rad_s2"),
            (jerk, "joint_jerk_rad_s3"),
        ] {
            if !values.is_empty() && values.len() != self.joints.len() {
                return Err(format!(
                    "robot.yaml `limits.{what}` has {} values for a chain of {} joints",
                    values.len(),
                    self.joints.len()
                ));
            }
        }
        for (index, joint) in self.joints.iter_mut().enumerate() {
            joint.max_acceleration = acceleration.get(index).copied();
            joint.max_jerk = jerk.get(index).copied();
        }
        Ok(())
    }

    /// The chain between two links of a parsed URDF.
    pub fn from_urdf(
        robot: &urdf_rs::Robot,
        path: &Path,
        base_link: &str,
        tip_link: &str,
        tcp_offset: &Pose,
    ) -> Result<Chain, HostError> {
        let error = |message: String| HostError::Robot {
            path: path.to_path_buf(),
            message,
        };
        // Walk up from the tip: each link has at most one parent joint in a tree.
        let mut path_joints = Vec::new();
        let mut link = tip_link.to_string();
        while link != base_link {
            let joint = robot
                .joints
                .iter()
                .find(|joint| joint.child.link == link)
                .ok_or_else(|| {
                    error(format!(
                        "no joint leads to link `{link}`: `{tip_link}` is not below `{base_link}`"
                    ))
                })?;
            path_joints.push(joint);
            link = joint.parent.link.clone();
            if path_joints.len() > robot.joints.len() {
                return Err(error("the URDF's joints form a loop".to_string()));
            }
        }
        path_joints.reverse();
        let mut joints = Vec::new();
        let mut pending = Isometry3::identity();
        for joint in path_joints {
            let origin = pending * isometry(&joint.origin);
            match joint.joint_type {
                urdf_rs::JointType::Fixed => pending = origin,
                urdf_rs::JointType::Revolute => {
                    let axis = Vector3::from(joint.axis.xyz.0);
                    let norm = axis.norm();
                    if norm < 1e-9 {
                        return Err(error(format!("joint `{}` has a zero axis", joint.name)));
                    }
                    if joint.limit.lower >= joint.limit.upper || joint.limit.velocity <= 0.0 {
                        return Err(error(format!(
                            "joint `{}` needs limits with lower < upper and velocity > 0",
                            joint.name
                        )));
                    }
                    joints.push(ChainJoint {
                        name: joint.name.clone(),
                        origin,
                        axis: axis / norm,
                        lower: joint.limit.lower,
                        upper: joint.limit.upper,
                        max_velocity: joint.limit.velocity,
                        max_acceleration: None,
                        max_jerk: None,
                    });
                    pending = Isometry3::identity();
                }
                ref other => {
                    return Err(error(format!(
                        "joint `{}` is {other:?}; only revolute and fixed joints are supported in an arm chain",
                        joint.name
                    )));
                }
            }
        }
        if joints.is_empty() {
            return Err(error(format!(
                "no moving joint between `{base_link}` and `{tip_link}`"
            )));
        }
        Ok(Chain {
            joints,
            tip: pending * to_isometry(tcp_offset),
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The middle of every joint's range.
    pub fn mid_range(&self) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| 0.5 * (j.lower + j.upper))
            .collect()
    }

    /// Whether `q` is within every joint's limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && self
                .joints
                .iter()
                .zip(q)
                .all(|(joint, &value)| value >= joint.lower - 1e-9 && value <= joint.upper + 1e-9)
    }

    /// The joints of `q` within 0.01 rad of a limit, as `name=value` (radians).
    pub fn at_limit(&self, q: &[f64]) -> Vec<String> {
        self.joints
            .iter()
            .zip(q)
            .filter(|(joint, value)| **value <= joint.lower + 0.01 || **value >= joint.upper - 0.01)
            .map(|(joint, v)| format!("{}={v:.2}", joint.name))
            .collect()
    }

    /// The TCP pose at `q`.
    pub fn forward(&self, q: &[f64]) -> Pose {
        to_pose(&self.forward_frames(q).1)
    }

    /// The origins of the joints and the TCP at `q`, base to tip: the arm drawn as a line.
    pub fn link_origins(&self, q: &[f64]) -> Vec<[f64; 3]> {
        let (frames, tcp) = self.forward_frames(q);
        frames
            .iter()
            .chain(std::iter::once(&tcp))
            .map(|frame| {
                let t = frame.translation.vector;
                [t.x, t.y, t.z]
            })
            .collect()
    }

    /// Joint frames (world) and the TCP frame.
    fn forward_frames(&self, q: &[f64]) -> (Vec<Isometry3<f64>>, Isometry3<f64>) {
        let mut frames = Vec::with_capacity(self.dof());
        let mut current = Isometry3::identity();
        for (joint, &angle) in self.joints.iter().zip(q) {
            current *= joint.origin;
            frames.push(current);
            current *= UnitQuaternion::from_scaled_axis(joint.axis * angle);
        }
        (frames, current * self.tip)
    }

    /// The geometric Jacobian at `q` (rows: linear velocity, then angular).
    fn jacobian(&self, q: &[f64]) -> (DMatrix<f64>, Isometry3<f64>) {
        let (frames, tcp) = self.forward_frames(q);
        let p = tcp.translation.vector;
        let mut jacobian = DMatrix::zeros(6, self.dof());
        for (i, (frame, joint)) in frames.iter().zip(&self.joints).enumerate() {
            let axis = frame.rotation * joint.axis;
            let linear = axis.cross(&(p - frame.translation.vector));
            for r in 0..3 {
                jacobian[(r, i)] = linear[r];
                jacobian[(r + 3, i)] = axis[r];
            }
        }
        (jacobian, tcp)
    }

    /// Solves IK for `target` starting at `seed`: damped least squares with joint limits,
    /// then restarts from deterministic pseudo-random seeds. Returns the joints and the
    /// remaining (position m, orientation rad) error of the best attempt on failure.
    #[allow(clippy::type_complexity)]
    pub fn inverse(&self, target: &Pose, seed: &[f64]) -> Result<Vec<f64>, (Vec<f64>, (f64, f64))> {
        let target = to_isometry(target);
        let mut best = (Vec::new(), (f64::INFINITY, f64::INFINITY));
        let mut rng = SplitMix64(0x5eed_d00d);
        let mut start = if seed.len() == self.dof() {
            seed.to_vec()
        } else {
            self.mid_range()
        };
        for attempt in 0..12 {
            match self.solve_from(&target, start.clone()) {
                Ok(q) => return Ok(q),
                Err((q, errors)) => {
                    if errors.0 + 0.1 * errors.1 < best.1.0 + 0.1 * best.1.1 {
                        best = (q, errors);
                    }
                }
            }
            start = if attempt == 0 {
                self.mid_range()
            } else {
                self.joints
                    .iter()
                    .map(|j| j.lower + rng.unit() * (j.upper - j.lower))
                    .collect()
            };
        }
        Err(best)
    }

    #[allow(clippy::type_complexity)]
    fn solve_from(
        &self,
        target: &Isometry3<f64>,
        mut q: Vec<f64>,
    ) -> Result<Vec<f64>, (Vec<f64>, (f64, f64))> {
        let mut errors = (f64::INFINITY, f64::INFINITY);
        for _ in 0..150 {
            let (jacobian, tcp) = self.jacobian(&q);
            let position_error = target.translation.vector - tcp.translation.vector;
            let rotation_error = (target.rotation * tcp.rotation.inverse()).scaled_axis();
            errors = (position_error.norm(), rotation_error.norm());
            if errors.0 < IK_POSITION_TOLERANCE_M && errors.1 < IK_ORIENTATION_TOLERANCE_RAD {
                return Ok(q);
            }
            let error = Vector6::new(
                position_error.x,
                position_error.y,
                position_error.z,
                rotation_error.x,
                rotation_error.y,
                rotation_error.z,
            );
            // Damping grows near singularities and far from the goal, where steps overshoot.
            let damping = 1e-4 + 0.05 * errors.0.min(0.1);
            let jjt: Matrix6<f64> = {
                let product = &jacobian * jacobian.transpose();
                Matrix6::from_iterator(product.iter().copied())
            } + Matrix6::identity() * damping;
            let Some(inverse) = jjt.try_inverse() else {
                break;
            };
            let pseudo =
                jacobian.transpose() * DMatrix::from_iterator(6, 6, inverse.iter().copied());
            let task: DVector<f64> = &pseudo * DVector::from_iterator(6, error.iter().copied());
            // The arm's redundancy goes to staying off the joint limits, as the simulator's
            // controller does: a centring gradient projected into the null space.
            let centring = DVector::from_iterator(
                self.dof(),
                self.joints.iter().zip(&q).map(|(joint, value)| {
                    let span = joint.upper - joint.lower;
                    NULL_SPACE_GAIN * (0.5 * (joint.lower + joint.upper) - value) / (span * span)
                }),
            );
            let null = (DMatrix::identity(self.dof(), self.dof()) - &pseudo * &jacobian) * centring;
            let step: DVector<f64> = task + null;
            let scale = (0.5 / step.amax().max(1e-12)).min(1.0);
            for ((value, joint), delta) in q.iter_mut().zip(&self.joints).zip(step.iter()) {
                *value = (*value + scale * delta).clamp(joint.lower, joint.upper);
            }
        }
        Err((q, errors))
    }

    /// Solves every pose in order, each from the previous solution, and checks the
    /// joint speeds at the given times (`times_s`, same length) against
    /// `speed_fraction × max_velocity`.
    pub fn track(
        &self,
        poses: &[Pose],
        times_s: &[f64],
        seed: &[f64],
        speed_fraction: f64,
    ) -> Result<Vec<Vec<f64>>, Infeasible> {
        let mut solutions: Vec<Vec<f64>> = Vec::with_capacity(poses.len());
        for (waypoint, pose) in poses.iter().enumerate() {
            // The first pose may need any branch; later ones must follow continuously from
            // the previous solution, as a controller tracking the path would.
            let solved = match solutions.last() {
                None => self.inverse(pose, seed),
                Some(previous) => match self.solve_from(&to_isometry(pose), previous.clone()) {
                    Ok(q) => Ok(q),
                    Err((q, (position, orientation)))
                        if position <= TRACK_POSITION_TOLERANCE_M
                            && orientation <= TRACK_ORIENTATION_TOLERANCE_RAD =>
                    {
                        Ok(q)
                    }
                    Err(failure) => Err(failure),
                },
            };
            let q =
                solved.map_err(
                    |(closest, (position, orientation))| Infeasible::Unreachable {
                        waypoint,
                        position_error_mm: position * 1e3,
                        orientation_error_deg: orientation.to_degrees(),
                        at_limit: self.at_limit(&closest),
                    },
                )?;
            if let (Some(previous), Some(&t1)) = (solutions.last(), times_s.get(waypoint))
                && waypoint > 0
            {
                let dt = (t1 - times_s[waypoint - 1]).max(1e-9);
                for ((joint, a), b) in self.joints.iter().zip(previous).zip(&q) {
                    let speed = (b - a).abs() / dt;
                    let limit = speed_fraction * joint.max_velocity;
                    if speed > limit {
                        return Err(Infeasible::JointTooFast {
                            waypoint: waypoint - 1,
                            joint: joint.name.clone(),
                            speed,
                            limit,
                        });
                    }
                }
            }
            solutions.push(q);
        }
        if times_s.len() == solutions.len() {
            self.check_dynamics(&solutions, times_s)?;
        }
        Ok(solutions)
    }

    /// Joint accelerations and jerks along `path` at `times_s`, by finite differences with
    /// the arm at rest before the first sample and after the last, against each joint's
    /// limits (those it has).
    pub fn check_dynamics(&self, path: &[Vec<f64>], times_s: &[f64]) -> Result<(), Infeasible> {
        if path.len() < 2 || times_s.len() != path.len() {
            return Ok(());
        }
        for (index, joint) in self.joints.iter().enumerate() {
            if joint.max_acceleration.is_none() && joint.max_jerk.is_none() {
                continue;
            }
            let derivatives = joint_derivatives(path, times_s, index);
            for (sample, acceleration, jerk) in derivatives {
                for (what, order, value, limit) in [
                    (
                        "acceleration (rad/s²)",
                        2,
                        acceleration,
                        joint.max_acceleration,
                    ),
                    ("jerk (rad/s³)", 3, jerk, joint.max_jerk),
                ] {
                    if let (Some(value), Some(limit)) = (value, limit)
                        && value.abs() > limit
                    {
                        return Err(Infeasible::JointTooAbrupt {
                            sample,
                            joint: joint.name.clone(),
                            what,
                            order,
                            value: value.abs(),
                            limit,
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// The joint of `solution` farthest from `measured`, with its distance, radians; `None`
    /// when the two are not of this chain's length.
    pub fn farthest_joint(&self, solution: &[f64], measured: &[f64]) -> Option<(String, f64)> {
        if solution.len() != self.joints.len() || measured.len() != self.joints.len() {
            return None;
        }
        self.joints
            .iter()
            .zip(solution.iter().zip(measured))
            .map(|(joint, (a, b))| (joint.name.clone(), (a - b).abs()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }
}

/// One joint's acceleration at each sample and jerk between samples (attributed to the
/// later one), from its positions at `times`, at rest before and after. Velocities are
/// the segments' slopes at their midpoints; the rest before and after are velocities
/// of zero at the first and last sample.
fn joint_derivatives(
    path: &[Vec<f64>],
    times: &[f64],
    joint: usize,
) -> Vec<(usize, Option<f64>, Option<f64>)> {
    let n = path.len();
    // (time, velocity), with the rests at both ends.
    let mut velocities = vec![(times[0], 0.0)];
    for k in 0..n - 1 {
        let dt = (times[k + 1] - times[k]).max(1e-9);
        velocities.push((
            0.5 * (times[k] + times[k + 1]),
            (path[k + 1][joint] - path[k][joint]) / dt,
        ));
    }
    velocities.push((times[n - 1], 0.0));
    // Acceleration between consecutive velocities, at sample k (0..n).
    let accelerations: Vec<(f64, f64)> = velocities
        .windows(2)
        .map(|pair| {
            let dt = (pair[1].0 - pair[0].0).max(1e-9);
            (0.5 * (pair[0].0 + pair[1].0), (pair[1].1 - pair[0].1) / dt)
        })
        .collect();
    accelerations
        .iter()
        .enumerate()
        .map(|(sample, &(t, a))| {
            let jerk = sample.checked_sub(1).map(|previous| {
                let (t0, a0) = accelerations[previous];
                (a - a0) / (t - t0).max(1e-9)
            });
            (sample.min(n - 1), Some(a), jerk)
        })
        .collect()
}

/// A tiny deterministic generator for IK restarts (no need for a crate here).
struct SplitMix64(u64);

impl SplitMix64 {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}
