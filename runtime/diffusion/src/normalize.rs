//! Per-dimension normalisation to [−1, 1] (MPD's limits normaliser), stored with the model.

use drom_core::ObjectPose;
use serde::{Deserialize, Serialize};

use crate::model::OBJECT_FEATURES;

/// Below this range a dimension is only centred, not scaled (a constant gripper, say).
const MIN_RANGE: f32 = 1e-6;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    pub waypoint_low: Vec<f32>,
    pub waypoint_high: Vec<f32>,
    /// Object position bounds (x, y, z) over every present slot.
    pub object_low: [f32; 3],
    pub object_high: [f32; 3],
}

fn to_unit(x: f32, low: f32, high: f32) -> f32 {
    if high - low < MIN_RANGE {
        x - 0.5 * (low + high)
    } else {
        2.0 * (x - low) / (high - low) - 1.0
    }
}

fn from_unit(y: f32, low: f32, high: f32) -> f32 {
    if high - low < MIN_RANGE {
        y + 0.5 * (low + high)
    } else {
        (y + 1.0) * 0.5 * (high - low) + low
    }
}

impl Normalizer {
    /// Bounds of `trajectories` (`[N·H, dim]` flattened) and of the present objects in
    /// `context` (`[N·K, 4]` flattened, x y z yaw) where `mask` is 1.
    pub fn fit(trajectories: &[f32], dim: usize, context: &[f32], mask: &[u8]) -> Normalizer {
        let mut low = vec![f32::INFINITY; dim];
        let mut high = vec![f32::NEG_INFINITY; dim];
        for waypoint in trajectories.chunks_exact(dim) {
            for (d, &v) in waypoint.iter().enumerate() {
                low[d] = low[d].min(v);
                high[d] = high[d].max(v);
            }
        }
        let mut object_low = [f32::INFINITY; 3];
        let mut object_high = [f32::NEG_INFINITY; 3];
        for (slot, &present) in context.chunks_exact(4).zip(mask) {
            if present == 0 {
                continue;
            }
            for d in 0..3 {
                object_low[d] = object_low[d].min(slot[d]);
                object_high[d] = object_high[d].max(slot[d]);
            }
        }
        for d in 0..3 {
            if !object_low[d].is_finite() {
                object_low[d] = 0.0;
                object_high[d] = 0.0;
            }
        }
        Normalizer {
            waypoint_low: low,
            waypoint_high: high,
            object_low,
            object_high,
        }
    }

    pub fn dim(&self) -> usize {
        self.waypoint_low.len()
    }

    pub fn normalize_waypoints(&self, data: &mut [f32]) {
        let dim = self.dim();
        for waypoint in data.chunks_exact_mut(dim) {
            for (d, v) in waypoint.iter_mut().enumerate() {
                *v = to_unit(*v, self.waypoint_low[d], self.waypoint_high[d]);
            }
        }
    }

    pub fn denormalize_waypoints(&self, data: &mut [f32]) {
        let dim = self.dim();
        for waypoint in data.chunks_exact_mut(dim) {
            for (d, v) in waypoint.iter_mut().enumerate() {
                *v = from_unit(*v, self.waypoint_low[d], self.waypoint_high[d]);
            }
        }
    }

    /// Token features of one object: normalised position, sin and cos of yaw.
    pub fn object_features(&self, position: [f32; 3], yaw: f32) -> [f32; OBJECT_FEATURES] {
        [
            to_unit(position[0], self.object_low[0], self.object_high[0]),
            to_unit(position[1], self.object_low[1], self.object_high[1]),
            to_unit(position[2], self.object_low[2], self.object_high[2]),
            yaw.sin(),
            yaw.cos(),
        ]
    }

    pub fn object_pose_features(&self, pose: &ObjectPose) -> [f32; OBJECT_FEATURES] {
        let p = pose.position;
        self.object_features([p[0] as f32, p[1] as f32, p[2] as f32], pose.yaw_rad as f32)
    }
}
