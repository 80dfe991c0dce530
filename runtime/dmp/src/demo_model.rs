//! A demonstration cut at its keyframes, one DMP per segment.

use drom_core::skill::{Demo, Frame, PoseRange, Skill, SkillId, SkillSpec};
use drom_core::{ObjectPose, Pose, Waypoint, gripper_pattern};
use nalgebra::Vector3;

use crate::DmpError;
use crate::cartesian::{CartesianDmp, DmpParams, MIN_FIT_SAMPLES, RolloutOptions, Sample};

/// Every demo of a skill, fitted.
#[derive(Debug, Clone)]
pub struct SkillModel {
    /// The skill.
    pub skill: SkillId,
    /// One model per demo, in the skill's demo order.
    pub demos: Vec<DemoModel>,
}

/// Fits every demo of `skill`.
pub fn fit_skill(skill: &Skill) -> Result<SkillModel, DmpError> {
    let demos = skill
        .demos
        .iter()
        .map(|demo| DemoModel::fit(demo, &skill.spec))
        .collect::<Result<_, _>>()?;
    Ok(SkillModel {
        skill: skill.spec.id.clone(),
        demos,
    })
}

#[derive(Debug, Clone)]
struct Segment {
    dmp: CartesianDmp,
    /// `(fraction of τ, gripper command)` as demonstrated: the gripper replayed on phase.
    gripper: Vec<(f64, f64)>,
}

impl Segment {
    fn gripper_at(&self, fraction: f64) -> f64 {
        let idx = self.gripper.partition_point(|&(u, _)| u <= fraction);
        self.gripper[idx.saturating_sub(1)].1
    }
}

/// One demonstration as DMPs: segments between keyframes (gripper switches, declared
/// via-points, the goal), each keyframe stored in the anchor's frame.
#[derive(Debug, Clone)]
pub struct DemoModel {
    /// The demo's name.
    pub name: String,
    /// Where the demo started, base frame.
    pub start: Pose,
    /// The anchor frame at recording time (identity for a base-anchored skill).
    pub anchor_at_recording: Pose,
    /// The object poses at recording time, in slot order.
    pub recorded_objects: Vec<ObjectPose>,
    /// The pose ranges for this demo's share of samples, in slot order.
    pub ranges: Vec<PoseRange>,
    /// The demo's gripper pattern (distinct states in order).
    pub gripper_pattern: Vec<i8>,
    keyframes_in_anchor: Vec<Pose>,
    segments: Vec<Segment>,
    record_every: usize,
}

/// Rollouts keep a state every this many seconds: fine enough for the workspace check
/// and for resampling to 64 waypoints, and ten times less copying than every 1 ms step.
const RECORD_PERIOD_S: f64 = 0.01;

impl DemoModel {
    /// Cuts the demo at its keyframes and fits one DMP per segment.
    pub fn fit(demo: &Demo, spec: &SkillSpec) -> Result<DemoModel, DmpError> {
        let samples = &demo.samples;
        let n = samples.len();
        let mut cuts: Vec<usize> = Vec::new();
        for k in 0..n - 1 {
            if (samples[k].gripper > 0.0) != (samples[k + 1].gripper > 0.0) {
                cuts.push(k);
            }
        }
        for &via in &demo.via_s {
            cuts.push(samples.partition_point(|s| s.t_s < via).min(n - 1));
        }
        cuts.retain(|&k| k > 0 && k < n - 1);
        cuts.push(n - 1);
        cuts.sort_unstable();
        cuts.dedup();

        let anchor_at_recording = match spec.anchor {
            Frame::Base => Pose::identity(),
            Frame::Object(idx) => demo.objects[idx].to_pose(),
        };
        let to_anchor = anchor_at_recording.inverse();
        let params = DmpParams::from(&spec.dmp);
        let mut segments = Vec::with_capacity(cuts.len());
        let mut keyframes_in_anchor = Vec::with_capacity(cuts.len());
        let mut begin = 0usize;
        for &end in &cuts {
            let part = &samples[begin..=end];
            if part.len() < MIN_FIT_SAMPLES {
                return Err(DmpError::SegmentTooShort {
                    demo: demo.path.clone(),
                    t_end_s: samples[end].t_s,
                    n_samples: part.len(),
                    min: MIN_FIT_SAMPLES,
                });
            }
            let fit_samples: Vec<Sample> = part
                .iter()
                .map(|s| Sample {
                    t_s: s.t_s,
                    pose: s.pose,
                })
                .collect();
            let turn = part[0].pose.angle_rad(&part[part.len() - 1].pose);
            if turn.to_degrees() > 170.0 {
                tracing::warn!(demo = %demo.path.display(), t_end_s = samples[end].t_s, turn_deg = turn.to_degrees(), "a segment turns almost half a turn: the orientation DMP's rotation axis is ill-defined there; turn the wrist the short way when demonstrating");
            }
            let dmp = CartesianDmp::fit(&fit_samples, &params)?;
            let tau = dmp.tau_s();
            let gripper = part
                .iter()
                .map(|s| ((s.t_s - part[0].t_s) / tau, s.gripper))
                .collect();
            segments.push(Segment { dmp, gripper });
            keyframes_in_anchor.push(to_anchor.compose(&samples[end].pose));
            begin = end;
        }
        Ok(DemoModel {
            name: demo.name.clone(),
            start: samples[0].pose,
            anchor_at_recording,
            recorded_objects: demo.objects.clone(),
            ranges: demo.ranges.clone(),
            gripper_pattern: gripper_pattern(samples.iter().map(|s| s.gripper)),
            keyframes_in_anchor,
            segments,
            record_every: ((RECORD_PERIOD_S / params.dt_s).round() as usize).max(1),
        })
    }

    /// The keyframes for an anchor at `anchor`, base frame.
    pub fn keyframes(&self, anchor: &Pose) -> Vec<Pose> {
        self.keyframes_in_anchor
            .iter()
            .map(|k| anchor.compose(k))
            .collect()
    }

    /// Rolls the segments out from `start` with the keyframes moved to `anchor`; returns
    /// `(t_s, waypoint)` at every integration step, the gripper snapped to `±1`.
    pub fn generate(&self, start: &Pose, anchor: &Pose) -> Vec<(f64, Waypoint)> {
        self.generate_with(start, anchor, Vector3::zeros(), Vector3::zeros())
    }

    /// The demo reproduced: its own start, anchor and start velocities.
    pub fn reproduce(&self) -> Vec<(f64, Waypoint)> {
        let options = self.segments.first().map(|s| s.dmp.rollout_options());
        let (v, w) = options
            .map(|o| (o.initial_velocity, o.initial_angular_velocity))
            .unwrap_or_default();
        self.generate_with(&self.start, &self.anchor_at_recording, v, w)
    }

    fn generate_with(
        &self,
        start: &Pose,
        anchor: &Pose,
        mut velocity: Vector3<f64>,
        mut angular_velocity: Vector3<f64>,
    ) -> Vec<(f64, Waypoint)> {
        let mut out: Vec<(f64, Waypoint)> = Vec::new();
        let mut current = *start;
        let mut t_offset = 0.0;
        for (segment, keyframe) in self.segments.iter().zip(&self.keyframes_in_anchor) {
            let goal = anchor.compose(keyframe);
            let tau = segment.dmp.tau_s();
            let options = RolloutOptions {
                tau_s: tau,
                initial_velocity: velocity,
                initial_angular_velocity: angular_velocity,
                record_every: self.record_every,
            };
            let states = segment.dmp.rollout(&current, &goal, &options);
            let skip = usize::from(!out.is_empty());
            for state in &states[skip..] {
                let command = if segment.gripper_at(state.t_s / tau) > 0.0 {
                    1.0
                } else {
                    -1.0
                };
                out.push((
                    t_offset + state.t_s,
                    Waypoint::from_pose(&state.pose, command),
                ));
            }
            if let Some(last) = states.last() {
                current = last.pose;
                velocity = last.velocity;
                angular_velocity = last.angular_velocity;
                t_offset += last.t_s;
            }
        }
        make_sign_continuous(&mut out);
        out
    }
}

fn make_sign_continuous(points: &mut [(f64, Waypoint)]) {
    for k in 1..points.len() {
        let (prev, cur) = (points[k - 1].1.quat_xyzw(), points[k].1.quat_xyzw());
        if prev.iter().zip(&cur).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
            for v in &mut points[k].1.0[3..7] {
                *v = -*v;
            }
        }
    }
}
