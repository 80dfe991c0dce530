//! `drom eval system`: every line through the whole pipeline (router, then the planner
//! where it defers), judged against the line's gold plans.

use std::collections::BTreeMap;
use std::time::Instant;

use drom_core::SceneFile;
use drom_core::plan::PlanStep;
use drom_planner::World;
use drom_session::{Pipeline, Route, SessionError};
use serde::Serialize;

use crate::labelled::{Gold, Labelled};
use crate::stats::{Tally, matches_gold};

/// One line's result.
#[derive(Debug, Clone, Serialize)]
pub struct SystemRecord {
    /// The request.
    pub text: String,
    /// `single`, `task` or `ood`.
    pub kind: &'static str,
    /// The plan equals one of the gold plans (a refusal, for out of scope).
    pub correct: bool,
    /// The calls produced; `None` for a refusal.
    pub plan: Option<Vec<PlanStep>>,
    /// Where the pipeline sent the request, and why.
    pub route: Route,
    /// The facts of the world the request was judged in.
    pub facts: Vec<String>,
    /// Wall time of routing and planning, milliseconds.
    pub ms: f64,
    /// Wall time of the planner alone on the same request, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner_only_ms: Option<f64>,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct SystemReport {
    /// The planner's backend, when it was loaded.
    pub planner: Option<String>,
    /// Right answers per kind of line.
    pub per_kind: BTreeMap<&'static str, Tally>,
    /// Over every line.
    pub overall: Tally,
    /// Mean wall time per request with routing, milliseconds.
    pub mean_ms: f64,
    /// Mean wall time per request of the planner alone, when measured.
    pub planner_only_mean_ms: Option<f64>,
    /// Every line, in order.
    pub records: Vec<SystemRecord>,
}

/// What [`system`] does besides the pipeline.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemOptions {
    /// Also send every line to the planner alone, for the latency comparison.
    pub planner_only: bool,
}

/// Runs every line through `pipeline` in its own scene (`base` with the cubes its
/// `scene.cubes` lists); `progress` hears of each line done.
///
/// A single-skill request is said when its skill can run ("set the battery down" to a
/// robot holding the battery): it is judged in the world the shortest lead-up to its
/// call leaves.
pub fn system(
    pipeline: &Pipeline<'_>,
    base: &SceneFile,
    lines: &[Labelled],
    options: SystemOptions,
    progress: &mut dyn FnMut(&SystemRecord),
) -> Result<SystemReport, SessionError> {
    let mut per_kind: BTreeMap<&'static str, Tally> = BTreeMap::new();
    let mut records = Vec::with_capacity(lines.len());
    for line in lines {
        let gold = line.gold_plans();
        let kind = match line.gold {
            Gold::Skill { .. } => "single",
            Gold::Plans { .. } => "task",
            Gold::Ood => "ood",
        };
        let scene = crate::tasks::line_scene(&line.record, base)
            .map_err(|problem| SessionError::Planner(format!("line {}: {problem}", line.line)))?;
        let world: World = pipeline.registry.world(&scene);
        let world = match (&line.gold, &gold) {
            (Gold::Skill { .. }, Some(plans)) => plans
                .first()
                .and_then(|plan| plan.first())
                .and_then(|step| drom_planner::semantics::world_where_runnable(&world, step))
                .unwrap_or_else(|| world.clone()),
            _ => world.clone(),
        };
        let started = Instant::now();
        let scripted = pipeline.script_for(&line.text, &world)?;
        let ms = started.elapsed().as_secs_f64() * 1e3;
        let planner_only_ms = if options.planner_only {
            let planned = pipeline
                .planner
                .with(|planner| planner.plan(&line.text, &world, Some(pipeline.language)))??;
            Some(planned.latency.as_secs_f64() * 1e3)
        } else {
            None
        };
        let correct = matches_gold(&gold, &scripted.plan);
        per_kind.entry(kind).or_default().add(correct);
        let record = SystemRecord {
            text: line.text.clone(),
            kind,
            correct,
            plan: scripted.plan,
            route: scripted.route,
            facts: world.facts.clone(),
            ms,
            planner_only_ms,
        };
        progress(&record);
        records.push(record);
    }
    let mean = |values: Vec<f64>| {
        (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
    };
    Ok(SystemReport {
        planner: pipeline.planner.describe(),
        overall: Tally::total(per_kind.values()),
        per_kind,
        mean_ms: mean(records.iter().map(|r| r.ms).collect()).unwrap_or(0.0),
        planner_only_mean_ms: mean(records.iter().filter_map(|r| r.planner_only_ms).collect()),
        records,
    })
}
