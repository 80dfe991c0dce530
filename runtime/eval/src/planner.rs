//! `drom eval planner`: the planner alone on each line in its own scene: plan accuracy
//! per task kind, refusals, invalid model outputs, latency.

use std::collections::BTreeMap;

use drom_core::plan::{PlanItem, PlanStep};
use drom_planner::{Decision, Planned, Planner, World};
use drom_session::{Language, Registry, SessionError};
use serde::Serialize;
use serde_json::{Value, json};

use crate::stats::{Tally, matches_gold, percentile};
use crate::tasks::TaskCase;

/// One line's result.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerRecord {
    /// The request.
    pub text: String,
    /// Its task kind.
    pub task: String,
    /// The plan equals one of the gold plans (a refusal, for out of scope).
    pub correct: bool,
    /// The plan (`plan`, `thinking`) or the refusal (`refusal`, `by_model`).
    pub decision: Value,
    /// Every raw model output.
    pub outputs: Vec<String>,
    /// Wall time of the request, milliseconds.
    pub latency_ms: f64,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerReport {
    /// The backend.
    pub planner: String,
    /// Lines run.
    pub lines: usize,
    /// Right answers per task kind.
    pub per_task: BTreeMap<String, Tally>,
    /// Over every line.
    pub overall: Tally,
    /// Raw model outputs, retries included.
    pub model_outputs: usize,
    /// Outputs that were not a valid plan or refusal for their world.
    pub invalid_outputs: usize,
    /// Plans asked again after a failed check.
    pub retries: usize,
    /// Median latency per request, milliseconds.
    pub median_ms: f64,
    /// 90th percentile latency per request, milliseconds.
    pub p90_ms: f64,
    /// Every line, in order.
    pub records: Vec<PlannerRecord>,
}

/// A task kind's accuracy in a [`PlannerSummary`].
#[derive(Debug, Clone, Serialize)]
pub struct TaskAccuracy {
    /// Lines.
    pub n: usize,
    /// Share right, in [0, 1].
    pub accuracy: f64,
}

/// Latency percentiles per request, milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
}

/// A [`PlannerReport`] without its records, as `drom eval planner --json` ends.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerSummary {
    /// The backend.
    pub planner: String,
    /// Lines run.
    pub lines: usize,
    /// Accuracy per task kind.
    pub per_task: BTreeMap<String, TaskAccuracy>,
    /// Over every line, in [0, 1].
    pub overall_accuracy: f64,
    /// Raw model outputs, retries included.
    pub model_outputs: usize,
    /// Share of outputs that were not a valid plan or refusal, in [0, 1].
    pub invalid_output_rate: f64,
    /// Plans asked again after a failed check.
    pub retries: usize,
    /// Latency per request.
    pub latency_ms: Latency,
}

impl PlannerReport {
    /// Share of model outputs that were not a valid plan or refusal, in [0, 1].
    pub fn invalid_output_rate(&self) -> f64 {
        self.invalid_outputs as f64 / self.model_outputs.max(1) as f64
    }

    /// The figures without the records.
    pub fn summary(&self) -> PlannerSummary {
        PlannerSummary {
            planner: self.planner.clone(),
            lines: self.lines,
            per_task: self
                .per_task
                .iter()
                .map(|(kind, t)| {
                    let accuracy = TaskAccuracy {
                        n: t.n,
                        accuracy: t.percent() / 100.0,
                    };
                    (kind.clone(), accuracy)
                })
                .collect(),
            overall_accuracy: self.overall.percent() / 100.0,
            model_outputs: self.model_outputs,
            invalid_output_rate: self.invalid_output_rate(),
            retries: self.retries,
            latency_ms: Latency {
                median: self.median_ms,
                p90: self.p90_ms,
            },
        }
    }
}

/// A plan or a refusal as the reports write it.
pub fn decision_json(planned: &Planned) -> Value {
    match &planned.decision {
        Decision::Plan(plan) => {
            let mut value = json!({
                "plan": plan.steps.iter().map(|s| json!({"action": s.step.action, "object": s.step.object, "added": s.added})).collect::<Vec<_>>(),
                "thinking": plan.thinking,
            });
            if !plan.goal.is_empty() {
                value["goal"] = json!(plan.goal);
            }
            value
        }
        Decision::Refusal { reason, by_model } => json!({"refusal": reason, "by_model": by_model}),
    }
}

/// Plans every case in its own scene with `guide` ranking examples and checking scope,
/// each request read as the router reads it ([`Language::respell`]).
pub fn planner(
    planner: &Planner,
    guide: &Language,
    registry: &Registry,
    cases: &[TaskCase],
    progress: &mut dyn FnMut(&PlannerRecord),
) -> Result<PlannerReport, SessionError> {
    let mut per_task: BTreeMap<String, Tally> = BTreeMap::new();
    let mut latencies = Vec::new();
    let (mut outputs, mut invalid_outputs, mut retries) = (0usize, 0usize, 0usize);
    let mut records = Vec::with_capacity(cases.len());
    for case in cases {
        let world = registry.world(&case.scene);
        let text = guide.respell(&registry.skills, &world.scene.objects, &case.text)?;
        let planned = planner.plan(&text, &world, Some(guide))?;
        let latency_ms = planned.latency.as_secs_f64() * 1e3;
        latencies.push(latency_ms);
        outputs += planned.outputs.len();
        retries += planned.outputs.len().saturating_sub(1);
        invalid_outputs += planned
            .outputs
            .iter()
            .filter(|o| !output_is_valid(o, &world))
            .count();
        let produced: Option<Vec<PlanStep>> = match &planned.decision {
            Decision::Plan(plan) => Some(plan.plain_steps()),
            Decision::Refusal { .. } => None,
        };
        let correct = matches_gold(&case.gold, &produced);
        per_task.entry(case.task.clone()).or_default().add(correct);
        let record = PlannerRecord {
            text: case.text.clone(),
            task: case.task.clone(),
            correct,
            decision: decision_json(&planned),
            outputs: planned.outputs.clone(),
            latency_ms,
        };
        progress(&record);
        records.push(record);
    }
    latencies.sort_by(f64::total_cmp);
    Ok(PlannerReport {
        planner: planner.describe(),
        lines: cases.len(),
        overall: Tally::total(per_task.values()),
        per_task,
        model_outputs: outputs,
        invalid_outputs,
        retries,
        median_ms: percentile(&latencies, 0.5),
        p90_ms: percentile(&latencies, 0.9),
        records,
    })
}

/// Whether a raw model output is a well-formed plan, goal or refusal for this world.
pub fn output_is_valid(output: &str, world: &World) -> bool {
    let Ok(value) = serde_json::from_str::<Value>(output) else {
        return false;
    };
    if value.get("refusal").is_some_and(|r| r.is_string())
        && value.get("plan").is_none()
        && value.get("goal").is_none()
    {
        return true;
    }
    if let Some(goal) = value.get("goal") {
        return serde_json::from_value::<Vec<String>>(goal.clone())
            .is_ok_and(|texts| drom_planner::search::parse_goal(world, &texts).is_ok());
    }
    match serde_json::from_value::<Vec<PlanItem>>(value["plan"].clone()) {
        Ok(items) => world.validate(&items).is_ok(),
        Err(_) => false,
    }
}
