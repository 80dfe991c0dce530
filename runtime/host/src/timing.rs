//! Giving an untimed trajectory (the diffusion model's or a DMP rollout's `H` waypoints)
//! its timing, and checking it against the arm's joints.
//!
//! Waypoints come resampled uniformly in time from motions with bell-shaped speed
//! profiles, so the spacing already says where the motion is slow. Timing keeps that:
//! one uniform step, the smallest at which the fastest segment moves at the nominal
//! speed, plus a pause wherever the gripper switches so it can close or open. If the
//! joints would still move too fast, or accelerate or jerk beyond their limits, the step
//! grows until they do not.

use drom_core::robot::MotionLimits;
use drom_core::{Pose, Waypoint};

use crate::kinematics::{Chain, Infeasible};

/// How to time a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingOptions {
    /// Fraction of the robot's TCP speed limits the fastest segment runs at.
    pub nominal_fraction: f64,
    /// Pause where the gripper command switches, seconds.
    pub gripper_pause_s: f64,
    /// The shortest step between waypoints, seconds.
    pub min_step_s: f64,
}

impl Default for TimingOptions {
    fn default() -> TimingOptions {
        TimingOptions {
            nominal_fraction: 0.5,
            gripper_pause_s: 0.6,
            min_step_s: 0.02,
        }
    }
}

/// Samples `[t, px, py, pz, qx, qy, qz, qw, g]` for `waypoints`, and the joint path when
/// a chain is given (checked against joint limits and speeds).
pub fn time_waypoints(
    waypoints: &[Waypoint],
    limits: &MotionLimits,
    chain: Option<(&Chain, &[f64])>,
    options: &TimingOptions,
) -> Result<Vec<[f64; 9]>, Infeasible> {
    let mut step = options.min_step_s;
    for pair in waypoints.windows(2) {
        let (a, b) = (pair[0].pose(), pair[1].pose());
        step = step
            .max(a.distance_m(&b) / (options.nominal_fraction * limits.max_tcp_speed_m_s))
            .max(a.angle_rad(&b) / (options.nominal_fraction * limits.max_tcp_angular_speed_rad_s));
    }
    let Some((chain, seed)) = chain else {
        return Ok(with_pauses(waypoints, step, options.gripper_pause_s));
    };
    check_start_joints(waypoints, limits, chain, seed)?;
    // Stretch a few times; a path still too fast after that needs a joint to jump.
    let mut stretches = 0;
    loop {
        let samples = with_pauses(waypoints, step, options.gripper_pause_s);
        let poses: Vec<Pose> = samples
            .iter()
            .map(|s| Pose::from_xyz_quat([s[1], s[2], s[3]], [s[4], s[5], s[6], s[7]]))
            .collect();
        let times: Vec<f64> = samples.iter().map(|s| s[0]).collect();
        match chain.track(&poses, &times, seed, limits.joint_speed_fraction) {
            Ok(_) => return Ok(samples),
            Err(Infeasible::JointTooFast { speed, limit, .. }) if stretches < 6 => {
                step *= 1.1 * speed / limit;
                stretches += 1;
            }
            // Acceleration falls with the square of the stretch, jerk with its cube
            // (pauses do not stretch, so a few rounds may be needed).
            Err(Infeasible::JointTooAbrupt {
                value,
                limit,
                order,
                ..
            }) if stretches < 6 => {
                step *= 1.1 * (value / limit).powf(1.0 / f64::from(order));
                stretches += 1;
            }
            Err(other) => return Err(other),
        }
    }
}

/// A path that starts where the arm is must start in the configuration it is in, not in
/// another the first pose's IK finds (the other elbow of a redundant arm, joints kept
/// inside the URDF's limits the arm is measured outside of): the arm would jump. Seeds
/// that are not where the path starts (a fake driver's zeros, a mid-range guess) say
/// nothing about that and are not checked.
fn check_start_joints(
    waypoints: &[Waypoint],
    limits: &MotionLimits,
    chain: &Chain,
    seed: &[f64],
) -> Result<(), Infeasible> {
    let Some(first) = waypoints.first().map(Waypoint::pose) else {
        return Ok(());
    };
    if chain.joints.len() != seed.len() {
        return Ok(());
    }
    let here = chain.forward(seed);
    if here.distance_m(&first) > limits.start_tolerance_m
        || here.angle_rad(&first) > limits.start_tolerance_rad
    {
        return Ok(());
    }
    let Ok(solution) = chain.inverse(&first, seed) else {
        return Ok(());
    };
    near_measured_joints(chain, &solution, seed, limits)
}

/// Refuses a first solution beyond the robot's joint start tolerance of the measured
/// joints: the arm would jump to another branch.
pub(crate) fn near_measured_joints(
    chain: &Chain,
    solution: &[f64],
    measured: &[f64],
    limits: &MotionLimits,
) -> Result<(), Infeasible> {
    match chain.farthest_joint(solution, measured) {
        Some((joint, off)) if off > limits.start_joint_tolerance_rad => {
            Err(Infeasible::AwayFromStart {
                joint,
                degrees: off.to_degrees(),
                tolerance_deg: limits.start_joint_tolerance_rad.to_degrees(),
            })
        }
        _ => Ok(()),
    }
}

fn with_pauses(waypoints: &[Waypoint], step: f64, pause: f64) -> Vec<[f64; 9]> {
    let mut samples: Vec<[f64; 9]> = Vec::with_capacity(waypoints.len() + 4);
    let mut t = 0.0;
    for (index, waypoint) in waypoints.iter().enumerate() {
        let w = waypoint.0;
        if index > 0 {
            t += step;
            let previous = waypoints[index - 1].0;
            if (previous[7] > 0.0) != (w[7] > 0.0) {
                // Arrive with the old command, then hold still while the gripper acts.
                samples.push([t, w[0], w[1], w[2], w[3], w[4], w[5], w[6], previous[7]]);
                t += pause;
            }
        }
        samples.push([t, w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
    }
    samples
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, switch_at: usize) -> Vec<Waypoint> {
        (0..n)
            .map(|i| {
                let g = if i < switch_at { -1.0 } else { 1.0 };
                Waypoint([0.3 + 0.01 * i as f64, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, g])
            })
            .collect()
    }

    #[test]
    fn the_fastest_segment_runs_at_the_nominal_speed_and_the_gripper_gets_its_pause() {
        let limits = MotionLimits::default();
        let samples =
            time_waypoints(&line(11, 5), &limits, None, &TimingOptions::default()).unwrap();
        // 1 cm per step at 0.25 m/s: 0.04 s; ten steps plus one 0.6 s pause.
        assert_eq!(samples.len(), 12);
        assert!((samples.last().unwrap()[0] - (10.0 * 0.04 + 0.6)).abs() < 1e-9);
        let pause = samples.windows(2).find(|w| w[0][1] == w[1][1]).unwrap();
        assert_eq!((pause[0][8], pause[1][8]), (-1.0, 1.0));
        assert!((pause[1][0] - pause[0][0] - 0.6).abs() < 1e-9);
    }
}
