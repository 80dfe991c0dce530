//! FANUC's units and conventions, converted in this one place.
//!
//! - Positions: the controller speaks millimetres, DROM metres.
//! - Orientations: FANUC's `W, P, R` (degrees) are fixed-axis rotations about x, then y,
//!   then z: `R = Rz(r) · Ry(p) · Rx(w)`. DROM uses unit quaternions `[x, y, z, w]`.
//! - Joints: the controller reports degrees, and J3 measured from the horizontal rather
//!   than from the upper arm (the J2/J3 interaction): `J3_fanuc = J3_urdf − J2`. The
//!   URDF's J3 (`robots/crx25ia/crx25ia.urdf`) is relative to the upper arm, so
//!   `J3_urdf = J3_fanuc + J2`. A controller configured without the interaction is
//!   `j23_coupling: false` in the driver's config.

/// A controller pose: `[x, y, z]` in mm and `[w, p, r]` in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Xyzwpr {
    /// Millimetres.
    pub xyz_mm: [f64; 3],
    /// Degrees, fixed axes x, y, z.
    pub wpr_deg: [f64; 3],
}

/// `[px, py, pz, qx, qy, qz, qw]` (metres) to the controller's pose.
pub fn to_xyzwpr(tcp: &[f64; 7]) -> Xyzwpr {
    let [x, y, z, w] = normalised([tcp[3], tcp[4], tcp[5], tcp[6]]);
    // Rotation matrix entries needed for the ZYX (fixed XYZ) angles.
    let r00 = 1.0 - 2.0 * (y * y + z * z);
    let r10 = 2.0 * (x * y + w * z);
    let r20 = 2.0 * (x * z - w * y);
    let r21 = 2.0 * (y * z + w * x);
    let r22 = 1.0 - 2.0 * (x * x + y * y);
    let pitch = (-r20).clamp(-1.0, 1.0).asin();
    let (roll, yaw) = if r20.abs() < 1.0 - 1e-12 {
        (r21.atan2(r22), r10.atan2(r00))
    } else {
        // Gimbal lock: p = ±90°; put the whole turn about z into r.
        let r01 = 2.0 * (x * y - w * z);
        let r11 = 1.0 - 2.0 * (x * x + z * z);
        (0.0, (-r01).atan2(r11))
    };
    Xyzwpr {
        xyz_mm: [tcp[0] * 1e3, tcp[1] * 1e3, tcp[2] * 1e3],
        wpr_deg: [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()],
    }
}

/// The controller's pose to `[px, py, pz, qx, qy, qz, qw]` (metres).
pub fn from_xyzwpr(pose: &Xyzwpr) -> [f64; 7] {
    let [w, p, r] = pose.wpr_deg.map(f64::to_radians);
    let (sr, cr) = (w / 2.0).sin_cos();
    let (sp, cp) = (p / 2.0).sin_cos();
    let (sy, cy) = (r / 2.0).sin_cos();
    let q = normalised([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]);
    [
        pose.xyz_mm[0] * 1e-3,
        pose.xyz_mm[1] * 1e-3,
        pose.xyz_mm[2] * 1e-3,
        q[0],
        q[1],
        q[2],
        q[3],
    ]
}

fn normalised(q: [f64; 4]) -> [f64; 4] {
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm > 0.0 && norm.is_finite() {
        q.map(|v| v / norm)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

/// The controller's joint angles (degrees, J3 from the horizontal when `coupled`) to the
/// URDF's (radians).
pub fn joints_from_fanuc(fanuc_deg: &[f64], coupled: bool) -> Vec<f64> {
    let mut joints: Vec<f64> = fanuc_deg.iter().map(|d| d.to_radians()).collect();
    if coupled && joints.len() >= 3 {
        joints[2] += joints[1];
    }
    joints
}

/// The URDF's joint angles (radians) to the controller's (degrees).
pub fn joints_to_fanuc(urdf_rad: &[f64], coupled: bool) -> Vec<f64> {
    let mut joints = urdf_rad.to_vec();
    if coupled && joints.len() >= 3 {
        joints[2] -= joints[1];
    }
    joints.into_iter().map(f64::to_degrees).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same_rotation(a: &[f64; 7], b: &[f64; 7]) -> bool {
        let dot: f64 = (3..7).map(|i| a[i] * b[i]).sum();
        dot.abs() > 1.0 - 1e-9
    }

    #[test]
    fn poses_survive_the_round_trip_through_wpr() {
        for wpr in [
            [180.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [-170.0, 12.5, 165.0],
            [30.0, -60.0, -120.0],
            [179.9, 89.0, 45.0],
            [10.0, 90.0, 0.0],
        ] {
            let pose = Xyzwpr {
                xyz_mm: [540.0, -150.0, 500.0],
                wpr_deg: wpr,
            };
            let tcp = from_xyzwpr(&pose);
            let back = from_xyzwpr(&to_xyzwpr(&tcp));
            assert!(same_rotation(&tcp, &back), "{wpr:?}: {tcp:?} vs {back:?}");
            assert!((tcp[0] - 0.540).abs() < 1e-12 && (back[2] - 0.5).abs() < 1e-12);
        }
    }

    #[test]
    fn wpr_are_fixed_axis_rotations_about_x_then_y_then_z() {
        // W = 180°: the tool points down, as FANUC's usual top-down grasp.
        let down = from_xyzwpr(&Xyzwpr {
            xyz_mm: [0.0; 3],
            wpr_deg: [180.0, 0.0, 0.0],
        });
        assert!(same_rotation(&down, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]));
        // R = 90°: a quarter turn about z.
        let turned = from_xyzwpr(&Xyzwpr {
            xyz_mm: [0.0; 3],
            wpr_deg: [0.0, 0.0, 90.0],
        });
        let half = std::f64::consts::FRAC_1_SQRT_2;
        assert!(same_rotation(
            &turned,
            &[0.0, 0.0, 0.0, 0.0, 0.0, half, half]
        ));
        // W then R (fixed axes): Rz(90°)·Rx(90°) maps the tool's y onto the base's z.
        let wpr = to_xyzwpr(&from_xyzwpr(&Xyzwpr {
            xyz_mm: [0.0; 3],
            wpr_deg: [90.0, 0.0, 90.0],
        }));
        for (got, want) in wpr.wpr_deg.iter().zip([90.0, 0.0, 90.0]) {
            assert!((got - want).abs() < 1e-9, "{:?}", wpr.wpr_deg);
        }
    }

    #[test]
    fn j3_is_converted_between_the_horizontal_and_the_upper_arm() {
        // The upper arm leaning 30° forward with the forearm level: FANUC reads J3 = 0,
        // the URDF's J3 (from the upper arm) is 30°.
        let urdf = joints_from_fanuc(&[0.0, 30.0, 0.0, 0.0, -90.0, 0.0], true);
        assert!((urdf[2] - 30f64.to_radians()).abs() < 1e-12, "{urdf:?}");
        assert!((urdf[4] + 90f64.to_radians()).abs() < 1e-12);
        let back = joints_to_fanuc(&urdf, true);
        for (got, want) in back.iter().zip([0.0, 30.0, 0.0, 0.0, -90.0, 0.0]) {
            assert!((got - want).abs() < 1e-9, "{back:?}");
        }
        // Without the interaction only the units change.
        let plain = joints_from_fanuc(&[0.0, 30.0, 10.0], false);
        assert!((plain[2] - 10f64.to_radians()).abs() < 1e-12);
    }
}
