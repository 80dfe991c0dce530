use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A rigid pose: position in metres and a unit-quaternion orientation, in a frame the
/// name of the variable states (`goal_in_base`, `grasp_in_object`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position, metres.
    pub position: Vector3<f64>,
    /// Orientation.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// The identity pose.
    pub fn identity() -> Pose {
        Pose {
            position: Vector3::zeros(),
            orientation: UnitQuaternion::identity(),
        }
    }

    /// A pose from a position and a quaternion given as `[qx, qy, qz, qw]` (normalised here).
    pub fn from_xyz_quat(position: [f64; 3], quat_xyzw: [f64; 4]) -> Pose {
        let [x, y, z, w] = quat_xyzw;
        Pose {
            position: Vector3::from(position),
            orientation: UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        }
    }

    /// A pose from a position and roll, pitch, yaw in radians (extrinsic x, y, z).
    pub fn from_xyz_rpy(position: [f64; 3], rpy_rad: [f64; 3]) -> Pose {
        Pose {
            position: Vector3::from(position),
            orientation: UnitQuaternion::from_euler_angles(rpy_rad[0], rpy_rad[1], rpy_rad[2]),
        }
    }

    /// The quaternion as `[qx, qy, qz, qw]`.
    pub fn quat_xyzw(&self) -> [f64; 4] {
        let q = self.orientation.quaternion();
        [q.i, q.j, q.k, q.w]
    }

    /// This pose moved by `delta` metres in its parent frame.
    pub fn translated(&self, delta: [f64; 3]) -> Pose {
        Pose {
            position: self.position + Vector3::from(delta),
            orientation: self.orientation,
        }
    }

    /// `self ∘ other`: `other` expressed in the frame `self` is expressed in.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose::from_isometry(&(self.to_isometry() * other.to_isometry()))
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        Pose::from_isometry(&self.to_isometry().inverse())
    }

    /// Distance between the two positions, metres.
    pub fn distance_m(&self, other: &Pose) -> f64 {
        (self.position - other.position).norm()
    }

    /// Rotation angle between the two orientations, radians in `[0, π]`.
    pub fn angle_rad(&self, other: &Pose) -> f64 {
        self.orientation.angle_to(&other.orientation)
    }

    fn to_isometry(self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position), self.orientation)
    }

    fn from_isometry(iso: &Isometry3<f64>) -> Pose {
        Pose {
            position: iso.translation.vector,
            orientation: iso.rotation,
        }
    }
}

/// The pose of an object on a work surface as perception reports it and as the models are
/// conditioned on it: position in metres and yaw about the base frame's z axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPose {
    /// Position in the robot base frame, metres.
    pub position: [f64; 3],
    /// Rotation about the vertical axis, radians.
    pub yaw_rad: f64,
}

impl ObjectPose {
    /// The full pose of the object frame in the base frame.
    pub fn to_pose(&self) -> Pose {
        Pose::from_xyz_rpy(self.position, [0.0, 0.0, self.yaw_rad])
    }

    /// `[x, y, z, yaw]`, the layout of one context token.
    pub fn to_array(&self) -> [f64; 4] {
        [
            self.position[0],
            self.position[1],
            self.position[2],
            self.yaw_rad,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_with_inverse_is_identity() {
        let a = Pose::from_xyz_rpy([0.3, -0.2, 0.1], [0.1, 0.5, -1.2]);
        let b = a.compose(&a.inverse());
        assert!(b.distance_m(&Pose::identity()) < 1e-12);
        assert!(b.angle_rad(&Pose::identity()) < 1e-9);
    }

    #[test]
    fn quaternion_round_trips_through_xyzw() {
        let a = Pose::from_xyz_rpy([0.0; 3], [0.3, 0.2, 0.1]);
        let b = Pose::from_xyz_quat([0.0; 3], a.quat_xyzw());
        assert!(a.angle_rad(&b) < 1e-9);
    }
}
