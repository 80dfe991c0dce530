//! `drom eval kinematic`: generated trajectories against DMP ground truth at held-out
//! object poses, per skill: goal and orientation error, keyframe switch error, the share
//! of candidates ranking accepts.

use drom_core::skill::Skill;
use drom_diffusion::eval::{CaseResult, SkillReport, evaluate_case, summarize};
use drom_diffusion::{RankLimits, SampleOptions, SampleRequest, rank};
use drom_session::{Served, SessionError};

use crate::EvalError;

/// What [`kinematic`] measures.
#[derive(Debug, Clone)]
pub struct KinematicOptions {
    /// Ground-truth trajectories per skill and workspace.
    pub cases: usize,
    /// Candidates per call.
    pub n: usize,
    /// Seed of the ground-truth object poses (never the dataset's).
    pub seed: u64,
    /// DDIM steps (default: the checkpoint's).
    pub steps: Option<usize>,
    /// Sampling temperature (default: each skill's own).
    pub temperature: Option<f64>,
}

/// The workspaces `--workspace` names: `in-range`, `expanded` (ranges 20% wider along x
/// and y) or `both`, as (name, widening factor).
pub fn workspaces(name: &str) -> Option<Vec<(&'static str, f64)>> {
    match name {
        "in-range" => Some(vec![("in-range", 1.0)]),
        "expanded" => Some(vec![("expanded", 1.2)]),
        "both" => Some(vec![("in-range", 1.0), ("expanded", 1.2)]),
        _ => None,
    }
}

/// The skill with every object range widened by `factor` along x and y about its centre.
pub fn widened(skill: &Skill, factor: f64) -> Skill {
    let mut skill = skill.clone();
    let widen = |r: &mut [f64; 2]| {
        let (c, h) = (0.5 * (r[0] + r[1]), 0.5 * (r[1] - r[0]) * factor);
        *r = [c - h, c + h];
    };
    for demo in &mut skill.demos {
        for range in &mut demo.ranges {
            widen(&mut range.x);
            widen(&mut range.y);
        }
    }
    for range in skill.spec.augmentation.ranges.iter_mut().flatten() {
        widen(&mut range.x);
        widen(&mut range.y);
    }
    skill
}

/// Every skill of `skills` in every workspace: one report per skill and workspace, in
/// order; `progress` hears of each case done with what is being evaluated.
pub fn kinematic(
    served: &Served,
    skills: &[&Skill],
    workspaces: &[(&'static str, f64)],
    options: &KinematicOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<(String, Vec<SkillReport>)>, EvalError> {
    let Served {
        registry,
        model,
        encoder,
        ..
    } = served;
    let descriptions: Vec<&str> = skills.iter().map(|s| s.spec.description.as_str()).collect();
    let embeddings = encoder
        .encode_all(&descriptions, 32)
        .map_err(SessionError::from)?;
    let mut reports = Vec::new();
    for (name, factor) in workspaces {
        let mut per_skill = Vec::new();
        for (skill, embedding) in skills.iter().zip(&embeddings) {
            let label = format!("{name} {}", skill.spec.id);
            let robot = registry.robots.get(&skill.spec.robot).ok_or_else(|| {
                SessionError::Robot(format!("robot `{}` is not loaded", skill.spec.robot))
            })?;
            let mut truth_skill = widened(skill, *factor);
            truth_skill.spec.augmentation.count = options.cases;
            let truth = drom_dmp::augment_skill(
                &truth_skill,
                &robot.workspace,
                &drom_dmp::AugmentOptions {
                    seed: options.seed,
                    horizon: model.manifest.config.model.horizon,
                },
            )
            .map_err(|e| {
                SessionError::Model(format!("ground truth for `{}`: {e}", skill.spec.id))
            })?;
            let meta = model.skill(&skill.spec.id.0).map_err(SessionError::from)?;
            let limits = RankLimits::for_skill(meta, robot.workspace);
            let sample = SampleOptions {
                ddim_steps: options.steps,
                temperature: options
                    .temperature
                    .unwrap_or(skill.spec.sampling.temperature),
            };
            let mut results: Vec<CaseResult> = Vec::new();
            for (i, (trajectory, objects)) in
                truth.trajectories.iter().zip(&truth.contexts).enumerate()
            {
                let candidates = model
                    .sample_with(
                        &SampleRequest {
                            skill: &skill.spec.id.0,
                            embedding,
                            objects,
                            start: trajectory.first(),
                            n: options.n,
                            seed: options.seed.wrapping_add(i as u64),
                        },
                        &sample,
                    )
                    .map_err(SessionError::from)?;
                let ranked = rank(candidates, &limits);
                results.extend(evaluate_case(&ranked, trajectory.waypoints()));
                progress(&label);
            }
            per_skill.push(summarize(&skill.spec.id.0, &results));
        }
        reports.push((name.to_string(), per_skill));
    }
    Ok(reports)
}
