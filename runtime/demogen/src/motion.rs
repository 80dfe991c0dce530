//! Kinesthetic-style motion synthesis.

use std::f64::consts::PI;
use std::fmt::Write as _;

use drom_core::Pose;
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::recipes::{DemoRecipe, KeyFrame};

const RATE_HZ: f64 = 30.0;

pub struct Row {
    pub t_s: f64,
    pub pose: Pose,
    pub gripper: f64,
}

pub struct Recording {
    pub rows: Vec<Row>,
    pub via_s: Vec<f64>,
}

impl Recording {
    pub fn duration_s(&self) -> f64 {
        self.rows.last().map(|r| r.t_s).unwrap_or(0.0)
    }

    pub fn csv(&self) -> String {
        let mut out = String::from("t,px,py,pz,qx,qy,qz,qw,g\n");
        for row in &self.rows {
            let p = row.pose.position;
            let [qx, qy, qz, qw] = row.pose.quat_xyzw();
            let _ = writeln!(
                out,
                "{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.0}",
                row.t_s, p.x, p.y, p.z, qx, qy, qz, qw, row.gripper
            );
        }
        out
    }

    pub fn sidecar(&self, demo: &DemoRecipe) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "# Written by drom-demogen: {}", demo.note);
        let _ = writeln!(out, "note: {:?}", demo.note);
        if !demo.objects.is_empty() {
            out.push_str("objects:\n");
            for (name, pose) in &demo.objects {
                let _ = writeln!(
                    out,
                    "  {name}: {{x: {:.3}, y: {:.3}, z: {:.3}, yaw_deg: {:.1}}}",
                    pose.position[0],
                    pose.position[1],
                    pose.position[2],
                    pose.yaw_rad.to_degrees()
                );
            }
        }
        if !self.via_s.is_empty() {
            let times: Vec<String> = self.via_s.iter().map(|t| format!("{t:.3}")).collect();
            let _ = writeln!(out, "via_s: [{}]", times.join(", "));
        }
        if !demo.ranges.is_empty() {
            out.push_str("ranges:\n");
            for (name, r) in &demo.ranges {
                let _ = writeln!(out, "  {name}:");
                let _ = writeln!(out, "    x: [{}, {}]", r.x[0], r.x[1]);
                let _ = writeln!(out, "    y: [{}, {}]", r.y[0], r.y[1]);
                let _ = writeln!(out, "    z: [{}, {}]", r.z[0], r.z[1]);
                let _ = writeln!(out, "    yaw_deg: [{}, {}]", r.yaw_deg[0], r.yaw_deg[1]);
                if let Some(s) = r.symmetry_deg {
                    let _ = writeln!(out, "    symmetry_deg: {s}");
                }
            }
        }
        out
    }
}

/// Tremor: a few sinusoids in the physiological 6–11 Hz band plus a slow drift.
struct Tremor {
    components: Vec<(f64, f64, Vector3<f64>)>,
}

impl Tremor {
    fn new(rng: &mut ChaCha8Rng, amplitude: f64) -> Tremor {
        let mut components = Vec::new();
        for band in [(6.0, 11.0), (6.0, 11.0), (0.3, 0.8)] {
            let freq = rng.random_range(band.0..band.1);
            let phase = rng.random_range(0.0..2.0 * PI);
            let scale = if band.0 < 1.0 {
                2.0 * amplitude
            } else {
                amplitude
            };
            let dir = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * scale;
            components.push((freq, phase, dir));
        }
        Tremor { components }
    }

    fn at(&self, t: f64) -> Vector3<f64> {
        self.components
            .iter()
            .map(|(f, phase, dir)| dir * (2.0 * PI * f * t + phase).sin())
            .sum()
    }
}

/// Minimum-jerk blend with the velocity peak a little early, as in human reaching.
fn blend(u: f64, skew: f64) -> f64 {
    let u = u.clamp(0.0, 1.0).powf(skew);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

/// Records one demo: the arm starts at rest at `demo.start`, visits every key frame,
/// pausing where the gripper acts or a via-point is, and ends at rest.
pub fn record(demo: &DemoRecipe, seed: u64) -> Recording {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let anchor = demo.anchor_pose();
    let tremor = Tremor::new(&mut rng, 1.2e-4);
    let wobble = Tremor::new(&mut rng, 4e-4);
    // (t, pose, gripper) at a fine step; sampled at 30 Hz at the end.
    let fine_dt = 1.0 / 300.0;
    let mut path: Vec<(f64, Pose, f64)> = Vec::new();
    let mut t = 0.0;
    let mut current = demo.start_in_base();
    let mut gripper = demo.initial_gripper;
    let mut via_s = Vec::new();
    let hold =
        |path: &mut Vec<(f64, Pose, f64)>, t: &mut f64, pose: Pose, duration: f64, gripper: f64| {
            let n = (duration / fine_dt).round() as usize;
            for _ in 0..n {
                *t += fine_dt;
                path.push((*t, pose, gripper));
            }
        };
    path.push((0.0, current, gripper));
    hold(
        &mut path,
        &mut t,
        current,
        0.3 + rng.random_range(0.0..0.2),
        gripper,
    );
    for key in &demo.keys {
        let target = nearest_roll(key.target(&anchor, &current), &current);
        move_to(
            &mut path, &mut t, &anchor, &current, &target, key, gripper, fine_dt, &mut rng,
        );
        current = target;
        let dwell = key.dwell_s * rng.random_range(0.85..1.15);
        if let Some(next) = key.gripper {
            hold(&mut path, &mut t, current, dwell / 2.0, gripper);
            gripper = next;
            hold(&mut path, &mut t, current, dwell / 2.0, gripper);
        } else if key.via {
            hold(&mut path, &mut t, current, dwell / 2.0, gripper);
            via_s.push(t);
            hold(&mut path, &mut t, current, dwell / 2.0, gripper);
        } else {
            hold(&mut path, &mut t, current, dwell, gripper);
        }
    }
    hold(&mut path, &mut t, current, 0.3, gripper);

    let duration = path.last().map(|p| p.0).unwrap_or(0.0);
    let n_rows = (duration * RATE_HZ).floor() as usize + 1;
    let mut rows = Vec::with_capacity(n_rows);
    let mut k = 0usize;
    for row in 0..n_rows {
        let t_row = row as f64 / RATE_HZ;
        while k + 1 < path.len() && path[k + 1].0 <= t_row {
            k += 1;
        }
        let (_, pose, g) = path[k];
        let shake = tremor.at(t_row);
        let turn = wobble.at(t_row + 3.0);
        let orientation = UnitQuaternion::from_scaled_axis(turn) * pose.orientation;
        rows.push(Row {
            t_s: t_row,
            pose: Pose {
                position: pose.position + shake,
                orientation,
            },
            gripper: g,
        });
    }
    // A via time must fall on a recorded sample's neighbourhood; keep them inside.
    via_s.retain(|&v| v < duration - 0.1);
    Recording { rows, via_s }
}

#[allow(clippy::too_many_arguments)]
fn move_to(
    path: &mut Vec<(f64, Pose, f64)>,
    t: &mut f64,
    anchor: &Pose,
    from: &Pose,
    to: &Pose,
    key: &KeyFrame,
    gripper: f64,
    dt: f64,
    rng: &mut ChaCha8Rng,
) {
    let duration = key.move_s * rng.random_range(0.9..1.1);
    let skew = rng.random_range(0.85..1.0);
    let delta = to.position - from.position;
    let length = delta.norm();
    // Hands do not move in straight lines: bulge the path sideways and upwards a little.
    let up = Vector3::z();
    let mut normal = up - delta * (up.dot(&delta) / length.max(1e-9).powi(2));
    if normal.norm() < 1e-6 {
        normal = Vector3::x();
    }
    let normal = normal.normalize();
    let bulge = key.arc * length * rng.random_range(0.7..1.3);
    let n = (duration / dt).round().max(1.0) as usize;
    for step in 1..=n {
        let u = step as f64 / n as f64;
        let s = blend(u, skew);
        let position = match key.circle {
            Some((center_in_anchor, turns)) => {
                let center = anchor
                    .compose(&Pose {
                        position: center_in_anchor,
                        orientation: UnitQuaternion::identity(),
                    })
                    .position;
                let spin =
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2.0 * PI * turns * s);
                center + spin * (from.position - center)
            }
            None => from.position + delta * s + normal * (bulge * (PI * s).sin()),
        };
        let orientation = from.orientation.slerp(&to.orientation, s);
        *t += dt;
        path.push((
            *t,
            Pose {
                position,
                orientation,
            },
            gripper,
        ));
    }
}

/// A parallel gripper grasps the same way turned half a turn about its own axis; a
/// demonstrator turns the wrist the short way. Without this a key could sit 180° from
/// the previous one, where the rotation between them has no unique axis.
fn nearest_roll(target: Pose, current: &Pose) -> Pose {
    let half_turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    let flipped = Pose {
        position: target.position,
        orientation: target.orientation * half_turn,
    };
    if flipped.angle_rad(current) + 1e-6 < target.angle_rad(current) {
        flipped
    } else {
        target
    }
}
