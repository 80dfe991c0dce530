//! DMP augmentation: `M` validated trajectories per skill.

use std::time::{Duration, Instant};

use drom_core::robot::Aabb;
use drom_core::skill::{Frame, PoseRange, Skill, SkillId, StartFrame, StartSettings};
use drom_core::{ObjectPose, Pose, Trajectory, Waypoint};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::demo_model::{DemoModel, fit_skill};
use crate::{DmpError, resample};

/// Augmentation options.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentOptions {
    /// The run's seed; each trajectory derives its own from it, so the result does not
    /// depend on how work is spread over threads.
    pub seed: u64,
    /// Waypoints per trajectory, `H`.
    pub horizon: usize,
}

/// Draws rejected, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejections {
    /// A NaN or infinity appeared.
    pub non_finite: usize,
    /// A quaternion was not unit or flipped sign.
    pub quaternion: usize,
    /// The TCP left the robot's workspace.
    pub workspace: usize,
    /// The gripper pattern differs from the demo's.
    pub gripper: usize,
}

impl Rejections {
    /// All rejections.
    pub fn total(&self) -> usize {
        self.non_finite + self.quaternion + self.workspace + self.gripper
    }

    fn add(&mut self, other: &Rejections) {
        self.non_finite += other.non_finite;
        self.quaternion += other.quaternion;
        self.workspace += other.workspace;
        self.gripper += other.gripper;
    }
}

/// One skill's augmented data.
#[derive(Debug, Clone)]
pub struct SkillSamples {
    /// The skill.
    pub skill: SkillId,
    /// `M` trajectories of `H` waypoints.
    pub trajectories: Vec<Trajectory>,
    /// The object poses each trajectory was generated for, in slot order.
    pub contexts: Vec<Vec<ObjectPose>>,
    /// Which demo produced each trajectory.
    pub demo_index: Vec<usize>,
    /// Draws rejected on the way.
    pub rejections: Rejections,
    /// Wall time.
    pub elapsed: Duration,
}

/// A per-trajectory seed from the run's seed, the skill and the trajectory's index.
pub fn derive_seed(seed: u64, skill: &SkillId, index: usize) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in skill.0.bytes() {
        h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
    }
    splitmix64(splitmix64(seed ^ h) ^ index as u64)
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Generates `skill.spec.augmentation.count` trajectories, shared equally among the demos
/// (the first demos take the remainder), each inside `workspace`.
pub fn augment_skill(
    skill: &Skill,
    workspace: &Aabb,
    options: &AugmentOptions,
) -> Result<SkillSamples, DmpError> {
    let started = Instant::now();
    let model = fit_skill(skill)?;
    let spec = &skill.spec;
    let count = spec.augmentation.count;
    let n_demos = model.demos.len();
    let results: Vec<Result<Drawn, DmpError>> = (0..count)
        .into_par_iter()
        .map(|index| {
            let demo_idx = index * n_demos / count;
            let demo = &model.demos[demo_idx];
            let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(options.seed, &spec.id, index));
            let mut rejections = Rejections::default();
            let mut last_reason = String::new();
            for _ in 0..spec.augmentation.max_attempts {
                let objects: Vec<ObjectPose> = demo
                    .ranges
                    .iter()
                    .map(|range| draw_object(&mut rng, range))
                    .collect();
                let anchor = match spec.anchor {
                    Frame::Base => Pose::identity(),
                    Frame::Object(idx) => objects[idx].anchor_frame(
                        demo.recorded_objects[idx].yaw_rad,
                        demo.ranges[idx].symmetry_rad,
                    ),
                };
                let demo_start = match spec.augmentation.start.frame {
                    StartFrame::Base => demo.start,
                    StartFrame::Anchor => {
                        anchor.compose(&demo.anchor_at_recording.inverse().compose(&demo.start))
                    }
                };
                let start = draw_start(&mut rng, &demo_start, &spec.augmentation.start);
                match check(
                    demo,
                    &demo.generate(&start, &anchor),
                    workspace,
                    options.horizon,
                ) {
                    Ok(trajectory) => return Ok((trajectory, objects, demo_idx, rejections)),
                    Err(reason) => {
                        last_reason = reason.describe();
                        reason.count(&mut rejections);
                    }
                }
            }
            Err(DmpError::Exhausted {
                skill: spec.id.0.clone(),
                demo: demo.name.clone(),
                attempts: spec.augmentation.max_attempts,
                last_reason,
            })
        })
        .collect();
    let mut out = SkillSamples {
        skill: spec.id.clone(),
        trajectories: Vec::with_capacity(count),
        contexts: Vec::with_capacity(count),
        demo_index: Vec::with_capacity(count),
        rejections: Rejections::default(),
        elapsed: Duration::ZERO,
    };
    for result in results {
        let (trajectory, objects, demo_idx, rejections) = result?;
        out.trajectories.push(trajectory);
        out.contexts.push(objects);
        out.demo_index.push(demo_idx);
        out.rejections.add(&rejections);
    }
    out.elapsed = started.elapsed();
    Ok(out)
}

/// One accepted draw: the trajectory, its object poses, its demo, what was rejected first.
type Drawn = (Trajectory, Vec<ObjectPose>, usize, Rejections);

enum Rejection {
    NonFinite,
    Quaternion(String),
    Workspace([f64; 3]),
    Gripper(Vec<i8>, Vec<i8>),
}

impl Rejection {
    fn describe(&self) -> String {
        match self {
            Rejection::NonFinite => "a value was not finite".into(),
            Rejection::Quaternion(why) => why.clone(),
            Rejection::Workspace(p) => format!(
                "the TCP left the workspace at [{:.3}, {:.3}, {:.3}]",
                p[0], p[1], p[2]
            ),
            Rejection::Gripper(want, got) => format!("gripper pattern {got:?} instead of {want:?}"),
        }
    }

    fn count(&self, rejections: &mut Rejections) {
        match self {
            Rejection::NonFinite => rejections.non_finite += 1,
            Rejection::Quaternion(_) => rejections.quaternion += 1,
            Rejection::Workspace(_) => rejections.workspace += 1,
            Rejection::Gripper(..) => rejections.gripper += 1,
        }
    }
}

fn check(
    demo: &DemoModel,
    timed: &[(f64, Waypoint)],
    workspace: &Aabb,
    horizon: usize,
) -> Result<Trajectory, Rejection> {
    for (_, waypoint) in timed {
        if waypoint.0.iter().any(|v| !v.is_finite()) {
            return Err(Rejection::NonFinite);
        }
        let p = [waypoint.0[0], waypoint.0[1], waypoint.0[2]];
        if !workspace.contains(p) {
            return Err(Rejection::Workspace(p));
        }
    }
    let trajectory = Trajectory::new(resample(timed, horizon))
        .map_err(|e| Rejection::Quaternion(e.to_string()))?;
    let pattern = trajectory.gripper_pattern();
    if pattern != demo.gripper_pattern {
        return Err(Rejection::Gripper(demo.gripper_pattern.clone(), pattern));
    }
    Ok(trajectory)
}

fn uniform(rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

fn draw_object(rng: &mut ChaCha8Rng, range: &PoseRange) -> ObjectPose {
    let position = [
        uniform(rng, range.x),
        uniform(rng, range.y),
        uniform(rng, range.z),
    ];
    ObjectPose {
        position,
        yaw_rad: uniform(rng, range.yaw_rad),
    }
}

fn draw_start(rng: &mut ChaCha8Rng, demo_start: &Pose, settings: &StartSettings) -> Pose {
    let position = match &settings.region {
        Some(region) => Vector3::new(
            uniform(rng, [region.min[0], region.max[0]]),
            uniform(rng, [region.min[1], region.max[1]]),
            uniform(rng, [region.min[2], region.max[2]]),
        ),
        None => {
            let j = settings.jitter_m;
            demo_start.position
                + Vector3::new(
                    uniform(rng, [-j, j]),
                    uniform(rng, [-j, j]),
                    uniform(rng, [-j, j]),
                )
        }
    };
    let axis = loop {
        let v = Vector3::new(
            uniform(rng, [-1.0, 1.0]),
            uniform(rng, [-1.0, 1.0]),
            uniform(rng, [-1.0, 1.0]),
        );
        let norm = v.norm();
        if norm > 1e-3 && norm <= 1.0 {
            break v / norm;
        }
    };
    let angle = uniform(rng, [0.0, settings.jitter_rad]);
    let orientation = UnitQuaternion::from_scaled_axis(axis * angle) * demo_start.orientation;
    Pose {
        position,
        orientation,
    }
}
