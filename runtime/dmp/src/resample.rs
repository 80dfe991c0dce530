//! Resampling a timed rollout to a fixed horizon.

use drom_core::{Pose, Waypoint};

/// `horizon` waypoints evenly spaced in time over `timed` (sorted by time): positions
/// interpolated linearly, orientations by slerp, the gripper held from the sample before.
/// Quaternions come out sign-continuous.
pub fn resample(timed: &[(f64, Waypoint)], horizon: usize) -> Vec<Waypoint> {
    let Some(&(t_first, first)) = timed.first() else {
        return Vec::new();
    };
    let t_last = timed[timed.len() - 1].0;
    let mut out: Vec<Waypoint> = Vec::with_capacity(horizon);
    let mut k = 0usize;
    for j in 0..horizon {
        let t = if horizon > 1 {
            t_first + (t_last - t_first) * j as f64 / (horizon - 1) as f64
        } else {
            t_first
        };
        while k + 2 < timed.len() && timed[k + 1].0 <= t {
            k += 1;
        }
        let (t0, a) = timed[k];
        let (t1, b) = timed.get(k + 1).copied().unwrap_or((t0, a));
        let s = if t1 > t0 {
            ((t - t0) / (t1 - t0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (pa, pb) = (a.pose(), b.pose());
        let position = pa.position.lerp(&pb.position, s);
        let orientation = pa
            .orientation
            .try_slerp(&pb.orientation, s, 1e-12)
            .unwrap_or(pa.orientation);
        let gripper = if s >= 1.0 { b.gripper() } else { a.gripper() };
        let mut waypoint = Waypoint::from_pose(
            &Pose {
                position,
                orientation,
            },
            gripper,
        );
        let previous = out
            .last()
            .map(Waypoint::quat_xyzw)
            .unwrap_or_else(|| first.quat_xyzw());
        if previous
            .iter()
            .zip(&waypoint.quat_xyzw())
            .map(|(x, y)| x * y)
            .sum::<f64>()
            < 0.0
        {
            for v in &mut waypoint.0[3..7] {
                *v = -*v;
            }
        }
        out.push(waypoint);
    }
    if let Some(last) = out.last_mut() {
        last.0[7] = timed[timed.len() - 1].1.gripper();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resamples_ends_and_keeps_the_gripper_switch() {
        let timed: Vec<(f64, Waypoint)> = (0..=100)
            .map(|k| {
                let t = k as f64 * 0.01;
                (
                    t,
                    Waypoint([
                        t,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        1.0,
                        if t < 0.5 { -1.0 } else { 1.0 },
                    ]),
                )
            })
            .collect();
        let out = resample(&timed, 11);
        assert_eq!(out.len(), 11);
        assert!((out[0].0[0] - 0.0).abs() < 1e-12 && (out[10].0[0] - 1.0).abs() < 1e-12);
        assert!((out[3].0[0] - 0.3).abs() < 1e-9);
        let pattern: Vec<f64> = out.iter().map(Waypoint::gripper).collect();
        assert_eq!(pattern[4], -1.0);
        assert_eq!(pattern[5], 1.0);
    }
}
