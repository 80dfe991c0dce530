//! The Cartesian DMP: position (Appendix A) and orientation (quaternion DMP) on one phase.

use drom_core::Pose;
use drom_core::skill::{BasisSpacing, DmpSettings};
use nalgebra::{UnitQuaternion, Vector3};

use crate::DmpError;
use crate::basis::Basis;

/// The phase at `t = τ`; `α_x = -ln(X_END)`.
const X_END: f64 = 0.01;
/// Rollouts keep integrating after `t = τ` until this close to the goal, for at most
/// `SETTLE_FRACTION · τ`: a keyframe the DMP does not reach is a grasp that misses. Speed
/// is not part of it: a demo's own tremor keeps it moving at its end.
const SETTLE_POSITION_M: f64 = 3e-4;
const SETTLE_ANGLE_RAD: f64 = 2e-3;
const SETTLE_FRACTION: f64 = 0.5;
/// Orientation axes that turn less than this in the demo (about 6°) are not scaled: Ude
/// et al.'s `D_o = diag(2 log(g q̄0))` blows up as a component goes to zero.
const MIN_SCALING_ANGLE_RAD: f64 = 0.1;
/// Samples a DMP fit needs at the least.
pub(crate) const MIN_FIT_SAMPLES: usize = 4;

/// DMP parameters (paper, Appendix A).
#[derive(Debug, Clone, PartialEq)]
pub struct DmpParams {
    /// Number of Gaussian basis functions `N`.
    pub n_basis: usize,
    /// Spring gain `α_y`.
    pub alpha_y: f64,
    /// Damper gain `β_y`.
    pub beta_y: f64,
    /// Canonical-system gain `α_x`; the default puts the phase at 0.01 when `t = τ`.
    pub alpha_x: f64,
    /// Where the basis centres sit.
    pub spacing: BasisSpacing,
    /// Integration step, seconds.
    pub dt_s: f64,
    /// Axes whose demonstrated span is below this (metres) are not scaled by `g - y0`.
    pub min_scaling_span_m: f64,
}

impl Default for DmpParams {
    fn default() -> Self {
        DmpParams {
            n_basis: 200,
            alpha_y: 25.0,
            beta_y: 6.25,
            alpha_x: -X_END.ln(),
            spacing: BasisSpacing::Time,
            dt_s: 0.001,
            min_scaling_span_m: 0.02,
        }
    }
}

impl From<&DmpSettings> for DmpParams {
    fn from(s: &DmpSettings) -> Self {
        DmpParams {
            n_basis: s.n_basis,
            alpha_y: s.alpha_y,
            beta_y: s.beta_y,
            alpha_x: -X_END.ln(),
            spacing: s.basis_spacing,
            dt_s: s.dt_s,
            min_scaling_span_m: s.min_scaling_span_m,
        }
    }
}

/// A timed pose, the input of a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Seconds from the start.
    pub t_s: f64,
    /// The pose.
    pub pose: Pose,
}

/// One integration step of a rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Seconds from the rollout's start.
    pub t_s: f64,
    /// The pose.
    pub pose: Pose,
    /// Linear velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Angular velocity in the base frame, rad/s.
    pub angular_velocity: Vector3<f64>,
}

/// How to roll a DMP out.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutOptions {
    /// Duration `τ` (seconds); the fitted duration reproduces the demo's timing, twice
    /// that plays the same path at half the speed.
    pub tau_s: f64,
    /// Velocity at the start, m/s (a chained segment inherits its predecessor's).
    pub initial_velocity: Vector3<f64>,
    /// Angular velocity at the start, rad/s.
    pub initial_angular_velocity: Vector3<f64>,
    /// Keep every n-th integration step (the last is always kept). Integration runs at
    /// `dt_s` regardless; augmentation keeps 10 ms steps, plenty to resample to 64.
    pub record_every: usize,
}

/// A fitted Cartesian DMP: three position DMPs and a quaternion DMP on one phase.
#[derive(Debug, Clone, PartialEq)]
pub struct CartesianDmp {
    params: DmpParams,
    basis: Basis,
    tau_s: f64,
    /// The demonstrated span per axis, `None` where too small to scale by: `g - y0` for
    /// position, the components of `2 log(g q̄0)` for orientation (Ude et al.'s `D_o`).
    span: [Option<f64>; 6],
    /// Per basis: three position weights, then three orientation weights.
    weights: Vec<[f64; 6]>,
    /// Demo start velocities, so that a reproduction starts as the demo did.
    start_velocity: Vector3<f64>,
    start_angular_velocity: Vector3<f64>,
    /// `Σψw/Σψ · x` at every step of a rollout of duration `tau_s` (settling included):
    /// the phase grid is the same for every such rollout, so augmentation pays the basis
    /// only once per demo.
    forcing_table: Vec<[f64; 6]>,
}

impl CartesianDmp {
    /// Fits position weights by locally weighted regression on the target forcing term
    /// `f_d = τ²ÿ − α_y(β_y(g − y) − τẏ)` (Appendix A, with `τ` for temporal scaling), and
    /// orientation weights the same way on `τ²ω̇ − α_y(β_y · 2log(g q̄) − τω)`.
    pub fn fit(samples: &[Sample], params: &DmpParams) -> Result<CartesianDmp, DmpError> {
        if samples.len() < MIN_FIT_SAMPLES {
            return Err(DmpError::TooFewSamples {
                n_samples: samples.len(),
                min: MIN_FIT_SAMPLES,
            });
        }
        let n = samples.len();
        let t0 = samples[0].t_s;
        let t: Vec<f64> = samples.iter().map(|s| s.t_s - t0).collect();
        let tau = t[n - 1];
        let y0 = samples[0].pose.position;
        let g = samples[n - 1].pose.position;
        let gq = samples[n - 1].pose.orientation;

        // Velocities on the half steps, then values and derivatives at the samples.
        let mut v_half = Vec::with_capacity(n - 1);
        let mut w_half = Vec::with_capacity(n - 1);
        for k in 0..n - 1 {
            let dt = t[k + 1] - t[k];
            v_half.push((samples[k + 1].pose.position - samples[k].pose.position) / dt);
            let dq = samples[k + 1].pose.orientation * samples[k].pose.orientation.inverse();
            w_half.push(dq.scaled_axis() / dt);
        }
        let derivative = |half: &[Vector3<f64>], k: usize| -> (Vector3<f64>, Vector3<f64>) {
            let (a, b) = (k.saturating_sub(1).min(n - 2), k.min(n - 2));
            let ta = (t[a] + t[a + 1]) / 2.0;
            let tb = (t[b] + t[b + 1]) / 2.0;
            let value = if a == b {
                half[a]
            } else {
                (half[a] + half[b]) / 2.0
            };
            let accel = if a == b {
                // At the ends, the acceleration of the nearest interior sample.
                let (c, d) = if k == 0 {
                    (0, 1.min(n - 2))
                } else {
                    ((n - 3).min(n - 2), n - 2)
                };
                let tc = (t[c] + t[c + 1]) / 2.0;
                let td = (t[d] + t[d + 1]) / 2.0;
                if d > c {
                    (half[d] - half[c]) / (td - tc)
                } else {
                    Vector3::zeros()
                }
            } else {
                (half[b] - half[a]) / (tb - ta)
            };
            (value, accel)
        };

        let alpha_x = params.alpha_x;
        let e0 = (gq * samples[0].pose.orientation.inverse()).scaled_axis();
        let span: [Option<f64>; 6] = std::array::from_fn(|d| {
            if d < 3 {
                let s = g[d] - y0[d];
                (s.abs() >= params.min_scaling_span_m).then_some(s)
            } else {
                let s = e0[d - 3];
                (s.abs() >= MIN_SCALING_ANGLE_RAD).then_some(s)
            }
        });
        let basis = Basis::new(params.n_basis, alpha_x, params.spacing);
        let mut num = vec![[0.0f64; 6]; basis.len()];
        let mut den = vec![[0.0f64; 6]; basis.len()];
        let mut start_velocity = Vector3::zeros();
        let mut start_angular_velocity = Vector3::zeros();
        for k in 0..n {
            let (dy, ddy) = derivative(&v_half, k);
            let (w, dw) = derivative(&w_half, k);
            if k == 0 {
                start_velocity = dy;
                start_angular_velocity = w;
            }
            let y = samples[k].pose.position;
            let q = samples[k].pose.orientation;
            let e = (gq * q.inverse()).scaled_axis();
            let x = (-alpha_x * t[k] / tau).exp();
            let mut target = [0.0f64; 6];
            let mut scale = [x; 6];
            for d in 0..3 {
                target[d] = tau * tau * ddy[d]
                    - params.alpha_y * (params.beta_y * (g[d] - y[d]) - tau * dy[d]);
                target[3 + d] =
                    tau * tau * dw[d] - params.alpha_y * (params.beta_y * e[d] - tau * w[d]);
            }
            for d in 0..6 {
                if let Some(s) = span[d] {
                    scale[d] = x * s;
                }
            }
            basis.for_each_active(x, |i, psi| {
                for d in 0..6 {
                    num[i][d] += psi * scale[d] * target[d];
                    den[i][d] += psi * scale[d] * scale[d];
                }
            });
        }
        let weights: Vec<[f64; 6]> = num
            .iter()
            .zip(&den)
            .map(|(nu, de)| {
                std::array::from_fn(|d| if de[d] > 1e-12 { nu[d] / de[d] } else { 0.0 })
            })
            .collect();
        let mut dmp = CartesianDmp {
            params: params.clone(),
            basis,
            tau_s: tau,
            span,
            weights,
            start_velocity,
            start_angular_velocity,
            forcing_table: Vec::new(),
        };
        dmp.forcing_table = dmp.build_forcing_table(tau);
        Ok(dmp)
    }

    /// The demonstrated duration `τ`, seconds.
    pub fn tau_s(&self) -> f64 {
        self.tau_s
    }

    /// Options that reproduce the demo's timing and start velocities.
    pub fn rollout_options(&self) -> RolloutOptions {
        RolloutOptions {
            tau_s: self.tau_s,
            initial_velocity: self.start_velocity,
            initial_angular_velocity: self.start_angular_velocity,
            record_every: 1,
        }
    }

    /// Integrates from `start` to `goal` (semi-implicit Euler at `dt_s`) until `t = τ`,
    /// then on until settled at the goal (at most `τ/2` more). Returns every step,
    /// `start` first.
    pub fn rollout(&self, start: &Pose, goal: &Pose, options: &RolloutOptions) -> Vec<State> {
        let p = &self.params;
        let tau = options.tau_s;
        let dt = p.dt_s;
        let n_main = (tau / dt).ceil() as usize;
        let n_max = ((1.0 + SETTLE_FRACTION) * tau / dt).ceil() as usize;
        let table = if (tau - self.tau_s).abs() < 1e-12 {
            None
        } else {
            Some(self.build_forcing_table(tau))
        };
        let table = table.as_deref().unwrap_or(&self.forcing_table);

        let g = goal.position;
        let gq = goal.orientation;
        let y0 = start.position;
        let e0 = (gq * start.orientation.inverse()).scaled_axis();
        let scale: [f64; 6] = std::array::from_fn(|d| match (self.span[d], d < 3) {
            (None, _) => 1.0,
            (Some(_), true) => g[d] - y0[d],
            (Some(_), false) => e0[d - 3],
        });
        let mut y = y0;
        let mut z = options.initial_velocity * tau;
        let mut q = quat_array(&start.orientation);
        let gq = quat_array(&gq);
        let mut eta = options.initial_angular_velocity * tau;
        let stride = options.record_every.max(1);
        let mut out = Vec::with_capacity(n_main / stride + 2);
        out.push(State {
            t_s: 0.0,
            pose: *start,
            velocity: z / tau,
            angular_velocity: eta / tau,
        });
        let state_at =
            |k: usize, y: Vector3<f64>, z: Vector3<f64>, q: [f64; 4], eta: Vector3<f64>| State {
                t_s: (k + 1) as f64 * dt,
                pose: Pose {
                    position: y,
                    orientation: UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                        q[0], q[1], q[2], q[3],
                    )),
                },
                velocity: z / tau,
                angular_velocity: eta / tau,
            };
        let inv_tau = 1.0 / tau;
        let dt_over_tau = dt * inv_tau;
        let mut until_record = stride;
        for k in 0..n_max {
            let f = table.get(k).copied().unwrap_or([0.0; 6]);
            let e = rotation_vector(&quat_mul(&gq, &quat_conj(&q)));
            for d in 0..3 {
                let zdot =
                    (p.alpha_y * (p.beta_y * (g[d] - y[d]) - z[d]) + f[d] * scale[d]) * inv_tau;
                z[d] += zdot * dt;
                y[d] += z[d] * dt_over_tau;
                let etadot =
                    (p.alpha_y * (p.beta_y * e[d] - eta[d]) + f[3 + d] * scale[3 + d]) * inv_tau;
                eta[d] += etadot * dt;
            }
            q = quat_mul(&quat_exp(&(eta * dt_over_tau)), &q);
            let settled = k + 1 >= n_main
                && (g - y).norm_squared() < SETTLE_POSITION_M * SETTLE_POSITION_M
                && e.norm_squared() < SETTLE_ANGLE_RAD * SETTLE_ANGLE_RAD;
            until_record -= 1;
            if settled || k + 1 == n_max || until_record == 0 {
                until_record = stride;
                let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                q = q.map(|v| v / norm);
                out.push(state_at(k, y, z, q, eta));
            }
            if settled {
                break;
            }
        }
        out
    }

    fn build_forcing_table(&self, tau: f64) -> Vec<[f64; 6]> {
        let dt = self.params.dt_s;
        let n_max = ((1.0 + SETTLE_FRACTION) * tau / dt).ceil() as usize;
        (0..n_max)
            .map(|k| {
                let x = (-self.params.alpha_x * (k as f64 * dt) / tau).exp();
                self.basis.normalized(x, &self.weights).map(|v| v * x)
            })
            .collect()
    }
}

// Quaternions as `[w, x, y, z]` in the integration loop: nalgebra's unit wrappers
// renormalise on every operation, which is most of a step's cost.

fn quat_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.quaternion();
    [q.w, q.i, q.j, q.k]
}

fn quat_mul(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn quat_conj(q: &[f64; 4]) -> [f64; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

/// `2 log(q)` on the shortest arc: the rotation vector (axis × angle).
fn rotation_vector(q: &[f64; 4]) -> Vector3<f64> {
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    let v = Vector3::new(q[1], q[2], q[3]) * sign;
    let n = v.norm();
    if n < 1e-12 {
        return v * 2.0;
    }
    v * (2.0 * n.atan2(q[0] * sign) / n)
}

/// The unit quaternion of rotation vector `r`: `exp(r / 2)`.
fn quat_exp(r: &Vector3<f64>) -> [f64; 4] {
    let a2 = r.norm_squared();
    // One integration step turns by ~1e-3 rad: the series is exact to rounding there and
    // spares a sin/cos per step.
    if a2 < 1e-6 {
        let k = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0;
        return [1.0 - a2 / 8.0 + a2 * a2 / 384.0, r.x * k, r.y * k, r.z * k];
    }
    let angle = a2.sqrt();
    let (sin, cos) = (angle / 2.0).sin_cos();
    let k = sin / angle;
    [cos, r.x * k, r.y * k, r.z * k]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn quaternion_exp_series_matches_the_closed_form() {
        for r in [
            Vector3::new(1e-4, -2e-4, 3e-4),
            Vector3::new(6e-4, 5e-4, -4e-4),
            Vector3::new(0.3, 0.2, -0.1),
        ] {
            let expected = quat_array(&UnitQuaternion::from_scaled_axis(r));
            let got = quat_exp(&r);
            for i in 0..4 {
                assert!(
                    (expected[i] - got[i]).abs() < 1e-15,
                    "{r:?}: {expected:?} vs {got:?}"
                );
            }
        }
    }

    /// A pick-like motion: down and sideways with a bump, turning 60° about z, 30 Hz.
    fn demo() -> Vec<Sample> {
        let start = Pose::from_xyz_rpy([0.4, 0.0, 0.4], [PI, 0.0, 0.0]);
        (0..=90)
            .map(|k| {
                let s = k as f64 / 90.0;
                let b = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                let bump = 0.05 * (PI * s).sin();
                let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.0 * b);
                let pose = Pose {
                    position: start.position + Vector3::new(0.1 * b, 0.15 * b + bump, -0.3 * b),
                    orientation: turn * start.orientation,
                };
                Sample { t_s: 3.0 * s, pose }
            })
            .collect()
    }

    fn pose_at(states: &[State], t: f64) -> Pose {
        let k = states.partition_point(|s| s.t_s < t).min(states.len() - 1);
        states[k].pose
    }

    #[test]
    fn reproduces_its_demo() {
        let demo = demo();
        let dmp = CartesianDmp::fit(&demo, &DmpParams::default()).unwrap();
        let rollout = dmp.rollout(
            &demo[0].pose,
            &demo.last().unwrap().pose,
            &dmp.rollout_options(),
        );
        let mut sq = 0.0;
        let mut worst_angle: f64 = 0.0;
        for s in &demo {
            let p = pose_at(&rollout, s.t_s);
            sq += p.distance_m(&s.pose).powi(2);
            worst_angle = worst_angle.max(p.angle_rad(&s.pose));
        }
        let rmse = (sq / demo.len() as f64).sqrt();
        assert!(rmse < 1e-3, "position RMSE {rmse} m");
        assert!(
            worst_angle.to_degrees() < 0.5,
            "orientation error {}°",
            worst_angle.to_degrees()
        );
    }

    #[test]
    fn generalises_to_a_new_goal_and_keeps_the_shape() {
        let demo = demo();
        let dmp = CartesianDmp::fit(&demo, &DmpParams::default()).unwrap();
        let goal = Pose {
            position: demo.last().unwrap().pose.position + Vector3::new(0.08, -0.05, 0.03),
            orientation: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4)
                * demo.last().unwrap().pose.orientation,
        };
        let rollout = dmp.rollout(&demo[0].pose, &goal, &dmp.rollout_options());
        let end = rollout.last().unwrap().pose;
        assert!(
            end.distance_m(&goal) < 1e-3,
            "goal error {} m",
            end.distance_m(&goal)
        );
        assert!(end.angle_rad(&goal).to_degrees() < 0.5);
        // The bump survives: mid-way the path still bulges in y beyond the straight line.
        let mid = pose_at(&rollout, 1.5).position;
        let straight = (demo[0].pose.position + goal.position) / 2.0;
        assert!(
            mid.y - straight.y > 0.02,
            "bump lost: {}",
            mid.y - straight.y
        );
        for pair in rollout.windows(2) {
            assert!(
                pair[0]
                    .pose
                    .orientation
                    .quaternion()
                    .dot(pair[1].pose.orientation.quaternion())
                    > 0.0
            );
            assert!((pair[1].pose.orientation.quaternion().norm() - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn temporal_scaling_replays_the_path_slower() {
        let demo = demo();
        let dmp = CartesianDmp::fit(&demo, &DmpParams::default()).unwrap();
        let goal = demo.last().unwrap().pose;
        let normal = dmp.rollout(&demo[0].pose, &goal, &dmp.rollout_options());
        let slow_options = RolloutOptions {
            tau_s: 2.0 * dmp.tau_s(),
            ..dmp.rollout_options()
        };
        let slow = dmp.rollout(
            &demo[0].pose,
            &goal,
            &RolloutOptions {
                initial_velocity: slow_options.initial_velocity / 2.0,
                initial_angular_velocity: slow_options.initial_angular_velocity / 2.0,
                ..slow_options
            },
        );
        for t in [0.5, 1.0, 2.0, 2.9] {
            let d = pose_at(&normal, t).distance_m(&pose_at(&slow, 2.0 * t));
            assert!(d < 2e-3, "at t = {t}: {d} m apart");
        }
    }
}
