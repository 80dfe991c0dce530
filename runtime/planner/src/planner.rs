//! The planner: prompt → constrained completion → one retry with the reason → plan or
//! refusal. By default the model writes the goal ([`PlanMode::Goals`]) and the symbolic
//! search finds the plan; [`PlanMode::Sequence`] keeps the model writing the steps,
//! validated, checked and completed against the skills' semantics.

use std::time::{Duration, Instant};

use drom_core::plan::{PlanItem, PlanStep};
use serde::Deserialize;

use crate::backend::{Backend, BackendError};
use crate::grammar::constraint;
use crate::grammar::goal_constraint;
use crate::prompt::{Example, examples, goal_examples, goal_messages, messages};
use crate::search::{DEFAULT_NODE_LIMIT, parse_goal, plan_for, satisfiable_part};
use crate::semantics::{CheckedStep, complete, initial_state};
use crate::world::World;

/// What the language model writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlanMode {
    /// The goal, as facts over the scene; the plan comes from the search.
    #[default]
    Goals,
    /// The sequence of calls (the paper's Appendix-B prompt).
    Sequence,
}

impl PlanMode {
    /// `goals` or `sequence`.
    pub fn name(self) -> &'static str {
        match self {
            PlanMode::Goals => "goals",
            PlanMode::Sequence => "sequence",
        }
    }
}

impl std::str::FromStr for PlanMode {
    type Err = String;

    fn from_str(text: &str) -> Result<PlanMode, String> {
        match text {
            "goals" => Ok(PlanMode::Goals),
            "sequence" => Ok(PlanMode::Sequence),
            other => Err(format!("`{other}`: plan from `goals` or `sequence`")),
        }
    }
}

/// A plan the planner stands behind.
#[derive(Debug, Clone, PartialEq)]
pub struct AcceptedPlan {
    /// The model's reasoning.
    pub thinking: String,
    /// The plan as the model wrote it (loops kept).
    pub items: Vec<PlanItem>,
    /// The concrete steps in this scene, with any the semantics inserted.
    pub steps: Vec<CheckedStep>,
    /// The goal the model wrote, ground (empty when it wrote the steps).
    pub goal: Vec<String>,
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
struct RawGoal {
    #[serde(default)]
    goal: Option<Vec<String>>,
    #[serde(default)]
    refusal: Option<String>,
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
    /// What the model writes: the goal (default) or the steps.
    pub mode: PlanMode,
    /// States the goal search expands before it gives up.
    pub node_limit: usize,
}

impl Planner {
    /// A planner on `backend`.
    pub fn new(backend: Box<dyn Backend>) -> Planner {
        Planner {
            backend,
            max_examples: 12,
            seed: 0,
            mode: PlanMode::default(),
            node_limit: DEFAULT_NODE_LIMIT,
        }
    }

    /// Who plans, and how.
    pub fn describe(&self) -> String {
        match self.mode {
            PlanMode::Goals => format!("{} (goal + search)", self.backend.describe()),
            PlanMode::Sequence => self.backend.describe(),
        }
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
        let all = match self.mode {
            PlanMode::Goals => goal_examples(world),
            PlanMode::Sequence => examples(world),
        };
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
        let named = world.mentioned_objects(request).unwrap_or_default();
        let shown = self.shown_examples(request, &all, &named, guide, |_| true);
        if self.mode == PlanMode::Goals {
            return self.plan_goal(request, world, &shown, &named, started, false);
        }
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
                                    goal: Vec::new(),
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
            ask_again(&mut conversation, completion.text, &problem, "plan");
            last_problem = problem;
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

    /// The examples to show for `request`: ranked by `guide` (the registry's order
    /// without one), retold with the request's `named` objects, those `keep` accepts, at
    /// most `max_examples`, most relevant last (nearest the request, where small models
    /// look).
    fn shown_examples(
        &self,
        request: &str,
        all: &[Example],
        named: &[String],
        guide: Option<&dyn Guide>,
        keep: impl Fn(&Example) -> bool,
    ) -> Vec<Example> {
        let order: Vec<usize> = match guide {
            Some(guide) => guide.rank(request, all),
            None => (0..all.len()).collect(),
        };
        let mut shown: Vec<Example> = order
            .into_iter()
            .filter_map(|i| all.get(i).map(|e| e.retold_for(named)))
            .filter(|e| keep(e))
            .take(self.max_examples)
            .collect();
        shown.reverse();
        shown
    }

    /// Answers a question about the world ("is the drawer open?") from the scene's facts
    /// instead of planning: the model reads the question as facts, which are looked up.
    /// Nothing is planned either way; without the goal route the question is refused.
    pub fn answer(
        &self,
        question: &str,
        world: &World,
        guide: Option<&dyn Guide>,
    ) -> Result<Planned, BackendError> {
        let started = Instant::now();
        if self.mode == PlanMode::Sequence {
            return Ok(Planned {
                decision: Decision::Refusal {
                    reason: "a question about the world, not a request for an action".to_string(),
                    by_model: false,
                },
                outputs: Vec::new(),
                latency: started.elapsed(),
                backend: self.describe(),
            });
        }
        let all = goal_examples(world);
        let named = world.mentioned_objects(question).unwrap_or_default();
        let shown = self.shown_examples(question, &all, &named, guide, |e| {
            !e.answer.contains("\"refusal\"")
        });
        self.plan_goal(question, world, &shown, &named, started, true)
    }

    /// The goal route: the model writes the goal, the search finds the plan; for a
    /// `question`, the goal's facts are looked up instead.
    fn plan_goal(
        &self,
        request: &str,
        world: &World,
        shown: &[Example],
        named: &[String],
        started: Instant,
        question: bool,
    ) -> Result<Planned, BackendError> {
        let constraint = goal_constraint(world, Some(named));
        let mut conversation = goal_messages(world, shown, request);
        for (role, text) in &conversation {
            tracing::trace!(%role, %text, "goal prompt");
        }
        let mut outputs = Vec::new();
        let mut last_problem = String::new();
        let finish = |decision: Decision, outputs: Vec<String>| Planned {
            decision,
            outputs,
            latency: started.elapsed(),
            backend: self.describe(),
        };
        for attempt in 0..2 {
            let sampling = (attempt > 0).then_some((0.7, self.seed));
            let completion = self
                .backend
                .complete(&conversation, &constraint, sampling)?;
            outputs.push(completion.text.clone());
            let problem = match serde_json::from_str::<RawGoal>(&completion.text) {
                Err(error) => format!("the answer is not the JSON asked for ({error})"),
                Ok(RawGoal {
                    refusal: Some(reason),
                    goal: None,
                }) => {
                    let decision = Decision::Refusal {
                        reason,
                        by_model: true,
                    };
                    return Ok(finish(decision, outputs));
                }
                Ok(RawGoal {
                    goal: Some(texts),
                    refusal: None,
                }) => match parse_goal(world, &texts) {
                    Err(error) => format!("the goal does not fit this scene: {error}"),
                    Ok(goal) if question => {
                        let state = initial_state(world);
                        let answers: Vec<String> = goal
                            .literals
                            .iter()
                            .map(|l| {
                                let verdict = if l.holds(&state) { "yes" } else { "no" };
                                format!("{} ({verdict})", l.text())
                            })
                            .collect();
                        let decision = Decision::Refusal {
                            reason: format!(
                                "a question about the world, not a task; by the scene's facts: {}",
                                answers.join(", ")
                            ),
                            by_model: false,
                        };
                        return Ok(finish(decision, outputs));
                    }
                    Ok(goal) if !uncovered(&goal, named).is_empty() => format!(
                        "the goal says nothing of {}, which the request names; write a goal over every object the request names",
                        uncovered(&goal, named).join(", ")
                    ),
                    Ok(goal) if goal.holds(&initial_state(world)) => {
                        let decision = Decision::Refusal {
                            reason: format!(
                                "nothing to do: {} already hold(s)",
                                goal.texts().join(", ")
                            ),
                            by_model: false,
                        };
                        return Ok(finish(decision, outputs));
                    }
                    Ok(goal) => match plan_for(world, &goal, self.node_limit)
                        .map(|found| (goal.clone(), found, String::new()))
                        .or_else(|failure| {
                            // Asked for more than can hold together: keep what can.
                            satisfiable_part(world, &goal, named)
                                .map(|(part, found)| {
                                    let dropped: Vec<String> = goal
                                        .literals
                                        .iter()
                                        .filter(|l| !part.literals.contains(l))
                                        .map(|l| l.text())
                                        .collect();
                                    let note = format!(
                                        " (the model also wrote {}: {failure} with it)",
                                        dropped.join(", ")
                                    );
                                    (part, found, note)
                                })
                                .ok_or(failure)
                        }) {
                        Ok((goal, found, note)) => {
                            let texts = goal.texts();
                            let decision = Decision::Plan(AcceptedPlan {
                                thinking: format!("goal: {}{note}", texts.join(", ")),
                                items: found.steps.iter().cloned().map(PlanItem::Step).collect(),
                                steps: found
                                    .steps
                                    .into_iter()
                                    .map(|step| CheckedStep { step, added: None })
                                    .collect(),
                                goal: texts,
                            });
                            return Ok(finish(decision, outputs));
                        }
                        Err(failure) => failure.to_string(),
                    },
                },
                Ok(_) => "give either a goal or a refusal, not both".to_string(),
            };
            tracing::debug!(attempt, %problem, "goal rejected");
            ask_again(&mut conversation, completion.text, &problem, "goal");
            last_problem = problem;
        }
        let decision = Decision::Refusal {
            reason: last_problem,
            by_model: false,
        };
        Ok(finish(decision, outputs))
    }
}

/// The rejected `answer` and why, appended for the retry: "That plan was rejected: ...".
fn ask_again(conversation: &mut Vec<(String, String)>, answer: String, problem: &str, what: &str) {
    conversation.push(("assistant".to_string(), answer));
    conversation.push((
        "user".to_string(),
        format!("That {what} was rejected: {problem}. Answer the query again with a corrected {what}, or refuse."),
    ));
}

/// The objects the request names that no literal of `goal` mentions: "put red and blue
/// in the drawer" answered with `in_drawer(red)` alone leaves `blue`.
fn uncovered(goal: &crate::search::Goal, named: &[String]) -> Vec<String> {
    named
        .iter()
        .filter(|id| !goal.literals.iter().any(|l| l.fact.1.contains(id)))
        .cloned()
        .collect()
}
