//! The safety envelope: every trajectory is checked here before any driver sees it.
//! A trajectory that breaks a limit is refused, never clamped.

use drom_core::Pose;
use drom_core::robot::{Aabb, MotionLimits};
use drom_plugin_sdk::{
    Driver, ExecutionReport, Flow, PluginError, ResetRequest, RobotDescription, RobotState,
    SAMPLE_WIDTH, TimedTrajectory,
};

use crate::kinematics::{Chain, Infeasible};

/// Why a trajectory was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Violation {
    /// No samples.
    #[error("trajectory has no samples")]
    Empty,
    /// A NaN or infinity.
    #[error("sample {sample}: value {index} is not finite")]
    NonFinite {
        /// Sample index.
        sample: usize,
        /// Value index within the sample.
        index: usize,
    },
    /// Time does not start at 0 or does not increase.
    #[error("sample {sample}: time {t} s does not increase from 0")]
    Time {
        /// Sample index.
        sample: usize,
        /// Its time.
        t: f64,
    },
    /// A TCP position outside the workspace box.
    #[error(
        "sample {sample}: TCP at ({:.3}, {:.3}, {:.3}) m is outside the workspace x [{:.2}, {:.2}] y [{:.2}, {:.2}] z [{:.2}, {:.2}]",
        .position[0], .position[1], .position[2],
        .workspace.min[0], .workspace.max[0], .workspace.min[1], .workspace.max[1], .workspace.min[2], .workspace.max[2]
    )]
    OutsideWorkspace {
        /// Sample index.
        sample: usize,
        /// The position.
        position: [f64; 3],
        /// The box.
        workspace: Aabb,
    },
    /// A quaternion that is not unit.
    #[error("sample {sample}: quaternion norm {norm:.4}, expected 1")]
    Quaternion {
        /// Sample index.
        sample: usize,
        /// Its norm.
        norm: f64,
    },
    /// A gripper command outside [−1, 1].
    #[error("sample {sample}: gripper command {value} outside [-1, 1]")]
    Gripper {
        /// Sample index.
        sample: usize,
        /// The command.
        value: f64,
    },
    /// The first sample is not where the arm is: the arm would jump there.
    #[error(
        "the trajectory starts {distance_mm:.1} mm and {angle_deg:.1}° from the measured TCP (tolerance {tolerance_mm:.1} mm, {tolerance_deg:.1}°)"
    )]
    AwayFromStart {
        /// Distance of the first sample from the measured TCP, mm.
        distance_mm: f64,
        /// Its angle from the measured orientation, degrees.
        angle_deg: f64,
        /// The robot's tolerance, mm.
        tolerance_mm: f64,
        /// The robot's tolerance, degrees.
        tolerance_deg: f64,
    },
    /// Too fast between two samples.
    #[error("samples {sample}..{}: TCP {what} {value:.3} exceeds the limit {limit:.3}", .sample + 1)]
    TooFast {
        /// First sample of the pair.
        sample: usize,
        /// `speed (m/s)` or `angular speed (rad/s)`.
        what: &'static str,
        /// The speed.
        value: f64,
        /// The limit.
        limit: f64,
    },
}

/// The limits every trajectory of one robot must respect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyEnvelope {
    /// The box the TCP stays in.
    pub workspace: Aabb,
    /// Cartesian speed limits.
    pub limits: MotionLimits,
}

impl SafetyEnvelope {
    /// Checks raw samples `[t, px, py, pz, qx, qy, qz, qw, g]`, then builds the
    /// trajectory a driver accepts.
    pub fn admit(&self, samples: Vec<[f64; SAMPLE_WIDTH]>) -> Result<TimedTrajectory, Violation> {
        self.check(&samples)?;
        TimedTrajectory::new(samples).map_err(|_| Violation::Empty)
    }

    /// Checks raw samples against every limit; the first violation is returned.
    pub fn check(&self, samples: &[[f64; SAMPLE_WIDTH]]) -> Result<(), Violation> {
        if samples.is_empty() {
            return Err(Violation::Empty);
        }
        for (sample, values) in samples.iter().enumerate() {
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(Violation::NonFinite { sample, index });
            }
            let position = [values[1], values[2], values[3]];
            if !self.workspace.contains(position) {
                return Err(Violation::OutsideWorkspace {
                    sample,
                    position,
                    workspace: self.workspace,
                });
            }
            let norm = values[4..8].iter().map(|q| q * q).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > 1e-3 {
                return Err(Violation::Quaternion { sample, norm });
            }
            if !(-1.0..=1.0).contains(&values[8]) {
                return Err(Violation::Gripper {
                    sample,
                    value: values[8],
                });
            }
        }
        if samples[0][0].abs() > 1e-9 {
            return Err(Violation::Time {
                sample: 0,
                t: samples[0][0],
            });
        }
        for (sample, pair) in samples.windows(2).enumerate() {
            let (a, b) = (&pair[0], &pair[1]);
            let dt = b[0] - a[0];
            if dt <= 0.0 {
                return Err(Violation::Time {
                    sample: sample + 1,
                    t: b[0],
                });
            }
            let distance =
                ((b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2) + (b[3] - a[3]).powi(2)).sqrt();
            let speed = distance / dt;
            // A hair of tolerance: timing is computed to sit exactly at the limit.
            if speed > self.limits.max_tcp_speed_m_s * (1.0 + 1e-6) {
                return Err(Violation::TooFast {
                    sample,
                    what: "speed (m/s)",
                    value: speed,
                    limit: self.limits.max_tcp_speed_m_s,
                });
            }
            let dot: f64 = (4..8).map(|i| a[i] * b[i]).sum::<f64>().abs().min(1.0);
            let angular = 2.0 * dot.acos() / dt;
            if angular > self.limits.max_tcp_angular_speed_rad_s * (1.0 + 1e-6) {
                return Err(Violation::TooFast {
                    sample,
                    what: "angular speed (rad/s)",
                    value: angular,
                    limit: self.limits.max_tcp_angular_speed_rad_s,
                });
            }
        }
        Ok(())
    }

    /// Checks that `samples` start where the arm is: the first sample within the
    /// robot's start tolerance of the measured TCP `[x, y, z, qx, qy, qz, qw]`.
    pub fn check_start(
        &self,
        samples: &[[f64; SAMPLE_WIDTH]],
        tcp: &[f64; 7],
    ) -> Result<(), Violation> {
        let first = samples.first().ok_or(Violation::Empty)?;
        let pose = |p: &[f64]| Pose::from_xyz_quat([p[0], p[1], p[2]], [p[3], p[4], p[5], p[6]]);
        let (planned, measured) = (pose(&first[1..8]), pose(tcp));
        let (distance, angle) = (planned.distance_m(&measured), planned.angle_rad(&measured));
        let limits = &self.limits;
        if distance > limits.start_tolerance_m || angle > limits.start_tolerance_rad {
            return Err(Violation::AwayFromStart {
                distance_mm: distance * 1e3,
                angle_deg: angle.to_degrees(),
                tolerance_mm: limits.start_tolerance_m * 1e3,
                tolerance_deg: limits.start_tolerance_rad.to_degrees(),
            });
        }
        Ok(())
    }
}

/// Wraps any driver: refuses every trajectory outside the envelope, or one that does not
/// start where the arm is (its state read just before), before the driver is called;
/// with the arm's kinematics, also one whose joints would leave their limits, start in
/// another configuration, or move, accelerate or jerk beyond their limits. Forwards
/// everything else unchanged.
pub struct Guarded<D> {
    inner: D,
    envelope: SafetyEnvelope,
    chain: Option<Chain>,
}

impl<D: Driver> Guarded<D> {
    /// Guards `inner` with `envelope`.
    pub fn new(inner: D, envelope: SafetyEnvelope) -> Guarded<D> {
        Guarded {
            inner,
            envelope,
            chain: None,
        }
    }

    /// Also checks every trajectory in joint space, tracked by `chain` from the measured
    /// joints.
    pub fn with_chain(mut self, chain: Chain) -> Guarded<D> {
        self.chain = Some(chain);
        self
    }

    /// The driver inside.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// The envelope.
    pub fn envelope(&self) -> &SafetyEnvelope {
        &self.envelope
    }

    /// The driver inside.
    pub fn inner_mut(&mut self) -> &mut D {
        &mut self.inner
    }
}

impl<D: Driver> Driver for Guarded<D> {
    fn describe(&self) -> Result<RobotDescription, PluginError> {
        self.inner.describe()
    }

    fn state(&mut self) -> Result<RobotState, PluginError> {
        self.inner.state()
    }

    fn execute(
        &mut self,
        trajectory: &TimedTrajectory,
        progress: &mut dyn FnMut(f64) -> Flow,
    ) -> Result<ExecutionReport, PluginError> {
        let refused = |violation: Violation| {
            PluginError::invalid(format!("refused by the safety envelope: {violation}"))
        };
        self.envelope.check(trajectory.samples()).map_err(refused)?;
        let measured = self.inner.state()?;
        self.envelope
            .check_start(trajectory.samples(), &measured.tcp)
            .map_err(refused)?;
        if let Some(chain) = &self.chain {
            check_joints(
                chain,
                &self.envelope.limits,
                trajectory.samples(),
                &measured,
            )
            .map_err(|infeasible| {
                PluginError::invalid(format!(
                    "refused by the safety envelope (joints): {infeasible}"
                ))
            })?;
        }
        self.inner.execute(trajectory, progress)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        self.inner.stop()
    }

    fn reset(&mut self, request: &ResetRequest) -> Result<(), PluginError> {
        self.inner.reset(request)
    }

    fn query(&mut self, question: &serde_json::Value) -> Result<serde_json::Value, PluginError> {
        self.inner.query(question)
    }
}

/// Tracks `samples` from the measured joints and checks them against the chain's limits.
/// A driver whose joints are not this chain's (another length, or not where its TCP is)
/// is judged by its TCP alone.
fn check_joints(
    chain: &Chain,
    limits: &MotionLimits,
    samples: &[[f64; SAMPLE_WIDTH]],
    measured: &RobotState,
) -> Result<(), Infeasible> {
    if measured.joints.len() != chain.dof() {
        return Ok(());
    }
    let tcp = measured.tcp;
    let reported = Pose::from_xyz_quat([tcp[0], tcp[1], tcp[2]], [tcp[3], tcp[4], tcp[5], tcp[6]]);
    let here = chain.forward(&measured.joints);
    if here.distance_m(&reported) > limits.start_tolerance_m
        || here.angle_rad(&reported) > limits.start_tolerance_rad
    {
        return Ok(());
    }
    let poses: Vec<Pose> = samples
        .iter()
        .map(|s| Pose::from_xyz_quat([s[1], s[2], s[3]], [s[4], s[5], s[6], s[7]]))
        .collect();
    let times: Vec<f64> = samples.iter().map(|s| s[0]).collect();
    let path = chain.track(
        &poses,
        &times,
        &measured.joints,
        limits.joint_speed_fraction,
    )?;
    match path.first() {
        Some(first) => crate::timing::near_measured_joints(chain, first, &measured.joints, limits),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use drom_plugin_sdk::testing::FakeDriver;

    use super::*;

    fn envelope() -> SafetyEnvelope {
        SafetyEnvelope {
            workspace: Aabb {
                min: [-0.1, -0.7, -0.01],
                max: [0.85, 0.7, 0.9],
            },
            limits: MotionLimits {
                max_tcp_speed_m_s: 0.5,
                max_tcp_angular_speed_rad_s: 2.0,
                ..MotionLimits::default()
            },
        }
    }

    /// 0.2 m along x in `duration` seconds, 5 samples.
    fn samples(duration: f64) -> Vec<[f64; SAMPLE_WIDTH]> {
        (0..5)
            .map(|i| {
                let s = i as f64 / 4.0;
                [
                    s * duration,
                    0.3 + 0.2 * s,
                    0.0,
                    0.3,
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    -1.0,
                ]
            })
            .collect()
    }

    fn check(samples: Vec<[f64; SAMPLE_WIDTH]>) -> (Result<(), String>, usize) {
        let driver = FakeDriver::at([0.3, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0]);
        let executed = driver.executed.clone();
        let mut guarded = Guarded::new(driver, envelope());
        let result = match envelope().admit(samples.clone()) {
            Err(violation) => Err(violation.to_string()),
            Ok(trajectory) => guarded
                .execute(&trajectory, &mut |_| Flow::Continue)
                .map(|_| ())
                .map_err(|e| e.to_string()),
        };
        // The decorator refuses on its own too, whatever the caller checked (from the
        // same start: the fake moved to the trajectory's end).
        guarded.inner_mut().state.tcp = [0.3, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0];
        if let Ok(unchecked) = TimedTrajectory::new(samples) {
            let direct = guarded.execute(&unchecked, &mut |_| Flow::Continue);
            assert_eq!(direct.is_ok(), result.is_ok());
        }
        (result, executed.lock().unwrap().len())
    }

    #[test]
    fn a_slow_trajectory_in_the_box_reaches_the_driver() {
        let (result, executed) = check(samples(1.0));
        assert_eq!(result, Ok(()));
        assert_eq!(executed, 2);
    }

    #[test]
    fn a_trajectory_that_starts_away_from_the_arm_is_refused_before_the_driver() {
        let mut away = samples(1.0);
        for sample in &mut away {
            sample[2] += 0.02;
        }
        let (result, executed) = check(away);
        let message = result.unwrap_err();
        assert!(
            message.contains("starts 20.0 mm and 0.0° from the measured TCP"),
            "{message}"
        );
        assert_eq!(executed, 0);
        // Within the tolerance: sent.
        let mut near = samples(1.0);
        for sample in &mut near {
            sample[2] += 0.003;
        }
        assert_eq!(check(near), (Ok(()), 2));
    }

    #[test]
    fn nan_is_refused_before_the_driver() {
        let mut bad = samples(1.0);
        bad[2][2] = f64::NAN;
        let (result, executed) = check(bad);
        assert_eq!(result.unwrap_err(), "sample 2: value 2 is not finite");
        assert_eq!(executed, 0);
    }

    #[test]
    fn leaving_the_workspace_is_refused_before_the_driver() {
        let mut bad = samples(1.0);
        bad[4][3] = -0.05;
        let (result, executed) = check(bad);
        let message = result.unwrap_err();
        assert!(
            message.starts_with("sample 4: TCP at (0.500, 0.000, -0.050) m is outside"),
            "{message}"
        );
        assert_eq!(executed, 0);
    }

    #[test]
    fn too_fast_is_refused_before_the_driver() {
        // 0.05 m per 0.05 s = 1 m/s against 0.5 m/s.
        let (result, executed) = check(samples(0.2));
        let message = result.unwrap_err();
        assert!(
            message.contains("TCP speed (m/s) 1.000 exceeds the limit 0.500"),
            "{message}"
        );
        assert_eq!(executed, 0);
    }

    #[test]
    fn spinning_too_fast_is_refused() {
        let mut bad = samples(1.0);
        // Half a turn about z between samples 1 and 2, 0.25 s apart: 12.6 rad/s.
        for sample in bad.iter_mut().skip(2) {
            sample[4..8].copy_from_slice(&[0.0, 1.0, 0.0, 0.0]);
        }
        let (result, executed) = check(bad);
        assert!(result.unwrap_err().contains("angular speed"));
        assert_eq!(executed, 0);
    }

    #[test]
    fn time_must_increase() {
        let mut bad = samples(1.0);
        bad[3][0] = bad[2][0];
        let (result, executed) = check(bad);
        assert!(result.unwrap_err().starts_with("sample 3: time"));
        assert_eq!(executed, 0);
    }
}
