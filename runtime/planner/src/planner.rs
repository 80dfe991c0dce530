//! The planner: prompt → constrained completion → validation → symbolic check and
//! completion → one retry with the reason → plan or refusal.

use std::time::{Duration, Instant};

use drom_core::plan::{PlanItem, PlanStep};
use serde::Deserialize;

use crate::backend::{Backend, BackendError};
use crate::grammar::constraint;
use crate::prompt::{Example, examples, messages};
use crate::semantics::{CheckedStep, complete};
use crate::world::World;

/// A plan the planner stands behind.
#[derive(Debug, Clone, PartialEq)]
pub struct AcceptedPlan {
    /// The model's reasoning.
    pub thinking: String,
    /// The plan as the model wrote it (loops kept).
    pub items: Vec<PlanItem>,
    /// The concrete steps in this scene, with any the semantics inserted.
    pub steps: Vec<CheckedStep>,
}

impl AcceptedPlan {
    /// The steps without marks.
    pub fn plain_steps(&self) -> Vec<PlanStep> {
        self.steps.iter().map(|s| s.step.clone()).collect()
    }
}

/// The planner's answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Run this.
    Plan(AcceptedPlan),
    /// Do nothing, because of this.
    Refusal {
        /// Why, for people.
        reason: String,
        /// Whether the model refused (true) or the planner rejected its plans (false).
        by_model: bool,
    },
}

/// A planning result with its trace.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// Plan or refusal.
    pub decision: Decision,
    /// Every raw model output, in order (one, or two after a retry).
    pub outputs: Vec<String>,
    /// Total time including every model call.
    pub latency: Duration,
    /// Who planned.
    pub backend: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAnswer {
    #[serde(default)]
    thinking: String,
    #[serde(default)]
    plan: Option<Vec<PlanItem>>,
    #[serde(default)]
    refusal: Option<String>,
}

/// What the planner may ask of the language side (MiniLM in the CLI).
pub trait Guide {
    /// Indices of `examples`, most relevant to `request` first.
    fn rank(&self, request: &str, examples: &[Example]) -> Vec<usize>;
    /// `Some(reason)` when `request` is unlike anything the skills or the examples can
    /// do, so that it is refused without asking the model.
    fn out_of_scope(&self, request: &str, examples: &[Example]) -> Option<String>;
}

/// Plans with one backend.
pub struct Planner {
    backend: Box<dyn Backend>,
    /// Few-shot examples shown per request.
    pub max_examples: usize,
    /// Seed of the sampled retry.
    pub seed: u32,
}

impl Planner {
    /// A planner on `backend`.
    pub fn new(backend: Box<dyn Backend>) -> Planner {
        Planner {
            backend,
            max_examples: 12,
            seed: 0,
        }
    }

    /// Who plans.
    pub fn describe(&self) -> String {
        self.backend.describe()
    }

    /// Plans `request` in `world`. A `guide` orders the few-shot examples by relevance
    /// and may rule a request out of scope before the model is asked; without one the
    /// registry's order is used and every request reaches the model.
    pub fn plan(
        &self,
        request: &str,
        world: &World,
        guide: Option<&dyn Guide>,
    ) -> Result<Planned, BackendError> {
        let started = Instant::now();
        let all = examples(world);
        if let Some(reason) = guide.and_then(|g| g.out_of_scope(request, &all)) {
            return Ok(Planned {
                decision: Decision::Refusal {
                    reason,
                    by_model: false,
                },
                outputs: Vec::new(),
                latency: started.elapsed(),
                backend: self.describe(),
            });
        }
        let order: Vec<usize> = match guide {
            Some(guide) => guide.rank(request, &all),
            None => (0..all.len()).collect(),
        };
        let mentioned = world.mentioned_objects(request);
        let named = mentioned.clone().unwrap_or_default();
        let mut shown: Vec<Example> = order
            .into_iter()
            .filter_map(|i| all.get(i).map(|e| e.retold_for(&named)))
            .take(self.max_examples)
            .collect();
        // Most relevant last: nearest the request, where small models look.
        shown.reverse();
        // A request that names no object gets none by guess: only loops over every object
        // of a type can take parameters then.
        let constraint = constraint(world, Some(&named));
        let mut conversation = messages(world, &shown, request);
        let mut outputs = Vec::new();
        let mut last_problem = String::new();
        for attempt in 0..2 {
            // The retry samples: greedy decoding would repeat the rejected answer.
            let sampling = (attempt > 0).then_some((0.7, self.seed));
            let completion = self
                .backend
                .complete(&conversation, &constraint, sampling)?;
            outputs.push(completion.text.clone());
            let problem = match serde_json::from_str::<RawAnswer>(&completion.text) {
                Err(error) => format!(
                    "the answer is not the JSON asked for ({error}){}",
                    if completion.truncated {
                        "; it was cut at the token limit"
                    } else {
                        ""
                    }
                ),
                Ok(RawAnswer {
                    refusal: Some(reason),
                    plan: None,
                    ..
                }) => {
                    return Ok(Planned {
                        decision: Decision::Refusal {
                            reason,
                            by_model: true,
                        },
                        outputs,
                        latency: started.elapsed(),
                        backend: self.describe(),
                    });
                }
                Ok(RawAnswer {
                    plan: Some(items),
                    refusal: None,
                    thinking,
                }) => match world.validate(&items) {
                    Err(invalid) => format!("the plan is not valid here: {invalid}"),
                    Ok(steps) => match complete(world, &steps) {
                        Ok(steps) => {
                            return Ok(Planned {
                                decision: Decision::Plan(AcceptedPlan {
                                    thinking,
                                    items,
                                    steps,
                                }),
                                outputs,
                                latency: started.elapsed(),
                                backend: self.describe(),
                            });
                        }
                        Err(unmet) => format!("the plan cannot run: {unmet}"),
                    },
                },
                Ok(_) => "give either a plan or a refusal, not both".to_string(),
            };
            tracing::debug!(attempt, %problem, "plan rejected");
            last_problem = problem.clone();
            conversation.push(("assistant".to_string(), completion.text));
            conversation.push((
                "user".to_string(),
                format!("That plan was rejected: {problem}. Answer the query again with a corrected plan, or refuse."),
            ));
        }
        Ok(Planned {
            decision: Decision::Refusal {
                reason: format!("no runnable plan after a retry: {last_problem}"),
                by_model: false,
            },
            outputs,
            latency: started.elapsed(),
            backend: self.describe(),
        })
    }
}
