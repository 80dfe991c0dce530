//! Where a skill may start: the set of start poses its augmented trajectories were drawn
//! from, so a caller can bring the hand inside it before asking the model for a motion.

use nalgebra::{UnitQuaternion, Vector3};

use crate::pose::{ObjectPose, Pose};
use crate::skill::{Frame, Skill, StartFrame};

/// How many metres one radian of orientation difference weighs when choosing the nearest
/// start: 10° counts like 1.7 cm.
const METRES_PER_RADIAN: f64 = 0.1;

impl ObjectPose {
    /// The frame keyframes follow for an object at this pose. For a symmetric object the
    /// equivalent yaw nearest the demonstrated one, so a cube turned 80° is handled as one
    /// turned −10°.
    pub fn anchor_frame(&self, recorded_yaw_rad: f64, symmetry_rad: Option<f64>) -> Pose {
        let mut yaw = self.yaw_rad;
        if let Some(step) = symmetry_rad {
            let k = ((recorded_yaw_rad - yaw) / step).round();
            yaw += k * step;
        }
        ObjectPose {
            position: self.position,
            yaw_rad: yaw,
        }
        .to_pose()
    }
}

impl Skill {
    /// The centre of demo `index`'s start distribution for these objects (slot order):
    /// the demo's first pose, moved with the anchor object when the skill starts in the
    /// anchor's frame. `None` for an index out of range or objects missing a slot.
    pub fn demo_start(&self, index: usize, objects: &[ObjectPose]) -> Option<Pose> {
        let demo = self.demos.get(index)?;
        let start = demo.samples.first()?.pose;
        match (self.spec.augmentation.start.frame, self.spec.anchor) {
            (StartFrame::Anchor, Frame::Object(slot)) => {
                let recorded = demo.objects.get(slot)?;
                let symmetry = demo.ranges.get(slot).and_then(|r| r.symmetry_rad);
                let anchor = objects.get(slot)?.anchor_frame(recorded.yaw_rad, symmetry);
                Some(anchor.compose(&recorded.to_pose().inverse().compose(&start)))
            }
            _ => Some(start),
        }
    }

    /// Every demo's start for these objects (see [`demo_start`](Self::demo_start)).
    fn demo_starts<'a>(&'a self, objects: &'a [ObjectPose]) -> impl Iterator<Item = Pose> + 'a {
        (0..self.demos.len()).filter_map(move |index| self.demo_start(index, objects))
    }

    /// The middle of the start distribution nearest `current`: that demo's start (clamped
    /// into the start region), where training trajectories are densest. Where to bring a
    /// hand that is outside the distribution anyway; at its edge a model is least sure.
    pub fn central_start(&self, objects: &[ObjectPose], current: &Pose) -> Option<Pose> {
        let region = self.spec.augmentation.start.region;
        let centres = self.demo_starts(objects).map(|centre| match &region {
            Some(region) => Pose {
                position: clamp(
                    &centre.position,
                    &Vector3::from(region.min),
                    &Vector3::from(region.max),
                ),
                orientation: centre.orientation,
            },
            None => centre,
        });
        closest(current, centres)
    }

    /// The start pose nearest `current` among those augmentation draws from for these
    /// objects: the position clamped into the start region (or the jitter box around a
    /// demo's start), the orientation turned towards `current` by at most the jitter.
    /// Equal to `current` when `current` already lies inside. `None` when no demo's start
    /// can be placed (objects missing a slot).
    pub fn nearest_start(&self, objects: &[ObjectPose], current: &Pose) -> Option<Pose> {
        let settings = &self.spec.augmentation.start;
        let inside = self.demo_starts(objects).map(|centre| {
            let (low, high) = match &settings.region {
                Some(region) => (Vector3::from(region.min), Vector3::from(region.max)),
                None => {
                    let j = Vector3::repeat(settings.jitter_m);
                    (centre.position - j, centre.position + j)
                }
            };
            // Augmentation turns the demo's orientation by a rotation of at most the
            // jitter, applied on the left; keep that rotation's axis, cap its angle.
            let offset = current.orientation * centre.orientation.inverse();
            let capped = match offset.axis_angle() {
                Some((axis, angle)) if angle > settings.jitter_rad => {
                    UnitQuaternion::from_axis_angle(&axis, settings.jitter_rad)
                }
                _ => offset,
            };
            Pose {
                position: clamp(&current.position, &low, &high),
                orientation: capped * centre.orientation,
            }
        });
        closest(current, inside)
    }
}

/// `v` clamped into the box `[low, high]` per axis (an empty interval gives its low end).
fn clamp(v: &Vector3<f64>, low: &Vector3<f64>, high: &Vector3<f64>) -> Vector3<f64> {
    v.zip_zip_map(
        low,
        high,
        |v, lo, hi| if lo <= hi { v.clamp(lo, hi) } else { lo },
    )
}

/// The pose nearest `current`, orientation weighed at [`METRES_PER_RADIAN`].
fn closest(current: &Pose, poses: impl Iterator<Item = Pose>) -> Option<Pose> {
    let cost = |p: &Pose| p.distance_m(current) + METRES_PER_RADIAN * p.angle_rad(current);
    poses.min_by(|a, b| cost(a).total_cmp(&cost(b)))
}
