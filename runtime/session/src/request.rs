//! The one request pipeline: route, then either the router's single call or the planner,
//! compiled to a script. `drom ask`, `drom dev`, `drom eval system` and `drom eval tasks`
//! all answer through [`Pipeline::script_for`].

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Duration;

use drom_core::plan::{PlanItem, PlanStep};
use drom_language::{Argument, Classified, Decision as RouterDecision, PlannerReason};
use drom_planner::compile::{Body, Header, to_script};
use drom_planner::{Decision, Embedded, OpenAiHttp, Planned, Planner, World};
use serde::Serialize;

use crate::{Language, Registry, SessionError};

/// What the `planner` line of a script the router wrote says.
pub const ROUTER_NAME: &str = "router (all-MiniLM-L6-v2 + clustered conformal prediction)";

/// Where a request goes, after the router and the checks that need the world.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "route", rename_all = "snake_case")]
pub enum Route {
    /// One call of the routed skill, with its argument, runnable in this world.
    Skill {
        /// The call.
        step: PlanStep,
    },
    /// The planner decides, and why.
    Planner {
        /// Why the router's answer was not run as it is.
        why: Deferral,
    },
}

/// Why a request goes to the planner. One policy for every caller: whatever keeps the
/// router's one call from running here sends the request to the planner, which sees the
/// whole world and may plan around it or refuse.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "cause", rename_all = "snake_case")]
pub enum Deferral {
    /// The router's own decision: no skill fits, several do, or a deferral rule held.
    Router {
        /// The router's reason.
        reason: PlannerReason,
        /// What the deferral rule found, when one held.
        #[serde(skip_serializing_if = "Option::is_none")]
        detail: Option<String>,
    },
    /// The routed skill needs an argument the request does not name.
    MissingArgument {
        /// The routed skill.
        skill: String,
        /// Its parameter.
        slot: String,
    },
    /// The request names several objects for one parameter.
    AmbiguousArgument {
        /// The routed skill.
        skill: String,
        /// Its parameter.
        slot: String,
        /// The objects named.
        named: Vec<String>,
    },
    /// The call is not valid here (an object of another kind than its slot takes).
    Invalid {
        /// The routed skill.
        skill: String,
        /// What the world's validation said.
        detail: String,
    },
    /// The skill's requirements do not hold in this world (placing with nothing in hand).
    Unmet {
        /// The routed skill.
        skill: String,
        /// The requirement that fails.
        detail: String,
    },
}

impl std::fmt::Display for Deferral {
    /// Why the router's answer was not run, for people.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Deferral::Router { reason, detail } => match detail {
                Some(detail) => write!(f, "{detail}"),
                None => write!(f, "{}", reason.explain()),
            },
            Deferral::MissingArgument { skill, slot } => {
                write!(f, "skill `{skill}`, but the request names no {slot}")
            }
            Deferral::AmbiguousArgument { skill, slot, named } => write!(
                f,
                "skill `{skill}`, but its {slot} is ambiguous ({})",
                named.join(" or ")
            ),
            Deferral::Invalid { skill, detail } | Deferral::Unmet { skill, detail } => {
                write!(f, "skill `{skill}`, but {detail}")
            }
        }
    }
}

/// A request after routing.
#[derive(Debug, Clone)]
pub struct Routed {
    /// The router's classification (set, candidates, arguments).
    pub classified: Classified,
    /// Where the request goes.
    pub route: Route,
}

/// Why the planner planned nothing.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Refusal {
    /// For people.
    pub reason: String,
    /// The model refused (true), or the planner's checks rejected its plans or the request
    /// names an object the scene lacks (false).
    pub by_model: bool,
}

/// A request's answer before anything runs: its route, its plan and its script.
#[derive(Debug, Clone, Serialize)]
pub struct Scripted {
    /// The request as given.
    pub request: String,
    /// The router's prediction set.
    pub set: Vec<String>,
    /// The routed skill's arguments (empty when the router deferred).
    pub args: BTreeMap<String, Argument>,
    /// Where the request went.
    #[serde(flatten)]
    pub route: Route,
    /// The prediction set held several skills and only the routed one can run here.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub resolved_by_world: bool,
    /// The calls of the script, in order; `None` when the planner refused.
    pub plan: Option<Vec<PlanStep>>,
    /// Why nothing was planned, when the planner refused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refusal: Option<Refusal>,
    /// The compiled rhai script; `None` when the planner refused.
    pub script: Option<String>,
    /// The planner's backend, when it was asked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<String>,
    /// The planner's result with its trace, when it was asked.
    #[serde(skip)]
    pub planned: Option<Planned>,
}

impl Scripted {
    /// The router's call when it answered alone.
    pub fn routed_step(&self) -> Option<&PlanStep> {
        match &self.route {
            Route::Skill { step } => Some(step),
            Route::Planner { .. } => None,
        }
    }
}

/// Which LLM plans.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlannerChoice {
    /// llama.cpp in this process, on a GGUF file.
    Embedded {
        /// The model file.
        path: std::path::PathBuf,
    },
    /// An OpenAI-compatible server.
    Http {
        /// Base URL (`http://127.0.0.1:8080/v1`).
        base_url: String,
        /// The model name the server knows.
        model: String,
        /// Bearer token, if the server wants one.
        api_key: Option<drom_planner::ApiKey>,
        /// Per request; retried twice.
        timeout: Duration,
        /// Send the token over plain http to another machine.
        insecure: bool,
    },
}

/// The planner's settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlannerOptions {
    /// The backend.
    pub choice: PlannerChoice,
    /// Few-shot examples in the prompt, the most similar to the request first.
    pub examples: usize,
    /// What the model writes: the goal (the search plans) or the steps.
    pub mode: drom_planner::PlanMode,
}

impl PlannerChoice {
    /// An OpenAI-compatible server at `base_url`; its bearer token, if any, from
    /// `DROM_LLM_API_KEY`, or `OPENAI_API_KEY` for OpenAI's own host only
    /// ([`drom_planner::api_key_for`]). With a token, plain http to another machine is
    /// refused unless `insecure`.
    pub fn http_from_env(
        base_url: String,
        model: String,
        timeout: Duration,
        insecure: bool,
    ) -> PlannerChoice {
        PlannerChoice::Http {
            api_key: drom_planner::api_key_for(&base_url, |name| std::env::var(name).ok()),
            base_url,
            model,
            timeout,
            insecure,
        }
    }
}

impl PlannerOptions {
    /// Loads the backend.
    pub fn load(&self) -> Result<Planner, SessionError> {
        let backend: Box<dyn drom_planner::Backend> = match &self.choice {
            PlannerChoice::Http {
                base_url,
                model,
                api_key,
                timeout,
                insecure,
            } => {
                if api_key.is_some() {
                    drom_planner::check_transport(base_url, *insecure)?;
                }
                Box::new(OpenAiHttp {
                    base_url: base_url.clone(),
                    model: model.clone(),
                    api_key: api_key.clone(),
                    timeout: *timeout,
                    retries: 2,
                    insecure: *insecure,
                })
            }
            PlannerChoice::Embedded { path } => Box::new(Embedded::load(path)?),
        };
        let mut planner = Planner::new(backend);
        planner.max_examples = self.examples;
        planner.mode = self.mode;
        Ok(planner)
    }
}

/// A planner loaded on first use, then kept: a session whose requests all route to one
/// skill never loads the LLM.
pub struct LazyPlanner {
    options: PlannerOptions,
    loaded: Mutex<Option<Planner>>,
}

impl LazyPlanner {
    /// Nothing is loaded until [`LazyPlanner::with`] needs it.
    pub fn new(options: PlannerOptions) -> LazyPlanner {
        LazyPlanner {
            options,
            loaded: Mutex::new(None),
        }
    }

    /// Runs `f` on the planner, loading it first if need be. Calls are serialised: one
    /// model answers one request at a time.
    pub fn with<R>(&self, f: impl FnOnce(&Planner) -> R) -> Result<R, SessionError> {
        let mut loaded = self
            .loaded
            .lock()
            .unwrap_or_else(|poison| poison.into_inner());
        if loaded.is_none() {
            *loaded = Some(self.options.load()?);
        }
        loaded
            .as_ref()
            .map(f)
            .ok_or_else(|| SessionError::Planner("the planner did not load".to_string()))
    }

    /// Drops the loaded planner: the next request loads it again (after its model's
    /// worker thread died, every later call would fail the same way).
    pub fn forget(&self) {
        *self
            .loaded
            .lock()
            .unwrap_or_else(|poison| poison.into_inner()) = None;
    }

    /// The backend's description, when it is loaded.
    pub fn describe(&self) -> Option<String> {
        self.loaded
            .lock()
            .ok()
            .and_then(|p| p.as_ref().map(Planner::describe))
    }
}

/// The request pipeline over one registry and its language stack.
#[derive(Clone, Copy)]
pub struct Pipeline<'a> {
    /// Skills and robots.
    pub registry: &'a Registry,
    /// Encoder, router and the planner's guide, calibrated on `registry`'s skills.
    pub language: &'a Language,
    /// The planner the router defers to.
    pub planner: &'a LazyPlanner,
}

impl Pipeline<'_> {
    /// Routes `text` in `world`: the router's one call when it names its arguments, is
    /// valid in `world` and can run there; the planner otherwise. A request may name any
    /// of `world`'s objects.
    pub fn route(&self, text: &str, world: &World) -> Result<Routed, SessionError> {
        let mut classified =
            self.language
                .classify(&self.registry.skills, &world.scene.objects, text)?;
        if classified.routing.decision
            == (RouterDecision::Planner {
                reason: PlannerReason::Ambiguous,
            })
        {
            self.resolve_by_world(&mut classified, world)?;
        }
        let route = runnable(&classified, world);
        Ok(Routed { classified, route })
    }

    /// Narrows a set of several skills to its one member that can run in `world` (its
    /// arguments named, its requirements met) when every other member's effects hold
    /// already, unless a deferral rule holds for the member kept. Words cannot tell
    /// "handle in hand, open the drawer" from a request to grab the handle; the world
    /// can: with the handle held, only open_drawer runs, and grab_handle would change
    /// nothing. A member that is ahead of the world instead (place_in_drawer beside a
    /// runnable pick_cube) asks for more than the runnable one: the request stays
    /// ambiguous and goes to the planner.
    fn resolve_by_world(
        &self,
        classified: &mut Classified,
        world: &World,
    ) -> Result<(), SessionError> {
        let objects = &world.scene.objects;
        let mut runnable_members = Vec::new();
        let mut done_members = 0;
        for skill in classified
            .routing
            .set
            .iter()
            .filter_map(|id| self.registry.skills.get(id))
        {
            let id = skill.spec.id.0.clone();
            let args = drom_language::arguments(skill, objects, &classified.text);
            let mut member = classified.clone();
            member.routing.decision = RouterDecision::Skill { skill: id.clone() };
            member.args = args.clone();
            match runnable(&member, world) {
                Route::Skill { .. } => runnable_members.push((id, args)),
                Route::Planner { .. } => {
                    let found: Option<Vec<String>> = args
                        .values()
                        .map(|a| match a {
                            Argument::Found(id) => Some(id.clone()),
                            _ => None,
                        })
                        .collect();
                    let step = found.map(|found| PlanStep {
                        action: id,
                        object: found.into_iter().next(),
                    });
                    if step.is_some_and(|step| drom_planner::semantics::effects_hold(world, &step))
                    {
                        done_members += 1;
                    }
                }
            }
        }
        let [(skill, args)] = runnable_members.as_slice() else {
            return Ok(());
        };
        if done_members + 1 != classified.routing.set.len() {
            return Ok(());
        }
        if let Some((reason, why)) = self.language.guards.defer(
            skill,
            &self.registry.skills,
            &self.language.encoder,
            &self.language.router,
            objects,
            &classified.text,
        )? {
            classified.routing.decision = RouterDecision::Planner { reason };
            classified.deferred_because = Some(why);
            return Ok(());
        }
        classified.routing.decision = RouterDecision::Skill {
            skill: skill.clone(),
        };
        classified.args = args.clone();
        classified.resolved_by_world = true;
        Ok(())
    }

    /// Routes `text` in `world` and writes its script: one call from the router, or the
    /// planner's plan, or the planner's refusal.
    pub fn script_for(&self, text: &str, world: &World) -> Result<Scripted, SessionError> {
        let Routed { classified, route } = self.route(text, world)?;
        let mut scripted = Scripted {
            request: text.to_string(),
            set: classified.routing.set.clone(),
            args: classified.args.clone(),
            route,
            resolved_by_world: classified.resolved_by_world,
            plan: None,
            refusal: None,
            script: None,
            planner: None,
            planned: None,
        };
        if let Some(step) = scripted.routed_step().cloned() {
            let header = Header {
                request: text.to_string(),
                planner: ROUTER_NAME.to_string(),
                thinking: None,
                planned_at: now_utc(),
            };
            let items = [PlanItem::Step(step.clone())];
            scripted.script = Some(to_script(&header, &Body::Items(&items)));
            scripted.plan = Some(vec![step]);
            return Ok(scripted);
        }
        // An object the scene lacks is refused here: a planner would plan with another.
        if let Route::Planner {
            why:
                Deferral::Router {
                    reason: reason @ PlannerReason::NoSuchObject,
                    detail,
                },
        } = &scripted.route
        {
            scripted.refusal = Some(Refusal {
                reason: detail
                    .clone()
                    .unwrap_or_else(|| reason.explain().to_owned()),
                by_model: false,
            });
            return Ok(scripted);
        }
        // A question about the world is answered from its facts, never planned.
        let asks = !self
            .language
            .guards
            .disabled
            .contains(&drom_language::Guard::Question)
            && drom_language::asks_rather_than_requests(text).is_some();
        // The planner reads the request as routed: `grey` written as the scene's `gray`.
        let routed_text = classified.text.as_str();
        let planned = self.planner.with(|planner| {
            if asks {
                planner.answer(routed_text, world, Some(self.language))
            } else {
                planner.plan(routed_text, world, Some(self.language))
            }
        })?;
        if planned
            .as_ref()
            .is_err_and(drom_planner::BackendError::is_gone)
        {
            tracing::warn!("the planner's model stopped; it is loaded again on the next request");
            self.planner.forget();
        }
        let planned = planned?;
        scripted.planner = Some(planned.backend.clone());
        match &planned.decision {
            Decision::Plan(plan) => {
                scripted.plan = Some(plan.plain_steps());
                scripted.script = script_of(&planned, text);
            }
            Decision::Refusal { reason, by_model } => {
                scripted.refusal = Some(Refusal {
                    reason: reason.clone(),
                    by_model: *by_model,
                });
            }
        }
        scripted.planned = Some(planned);
        Ok(scripted)
    }
}

/// The router's single call, when it can run alone in `world`: every argument found, of
/// the kind its slot takes, and its requirements met. Otherwise why not: the router knows
/// words, not state, and "put the red cube in the drawer" routes to place_in_drawer,
/// which needs the cube in the hand and the drawer open.
fn runnable(classified: &Classified, world: &World) -> Route {
    let skill = match &classified.routing.decision {
        RouterDecision::Skill { skill } => skill,
        RouterDecision::Planner { reason } => {
            return Route::Planner {
                why: Deferral::Router {
                    reason: *reason,
                    detail: classified.deferred_because.clone(),
                },
            };
        }
    };
    let mut found = Vec::new();
    for (slot, argument) in &classified.args {
        let why = match argument {
            Argument::Found(id) => {
                found.push(id.clone());
                continue;
            }
            Argument::Missing => Deferral::MissingArgument {
                skill: skill.clone(),
                slot: slot.clone(),
            },
            Argument::Ambiguous(named) => Deferral::AmbiguousArgument {
                skill: skill.clone(),
                slot: slot.clone(),
                named: named.clone(),
            },
        };
        return Route::Planner { why };
    }
    let step = PlanStep {
        action: skill.clone(),
        object: found.into_iter().next(),
    };
    let item = PlanItem::Step(step.clone());
    if let Err(invalid) = world.validate(std::slice::from_ref(&item)) {
        return Route::Planner {
            why: Deferral::Invalid {
                skill: skill.clone(),
                detail: invalid.to_string(),
            },
        };
    }
    if let Err(unmet) = drom_planner::semantics::check(world, std::slice::from_ref(&step)) {
        return Route::Planner {
            why: Deferral::Unmet {
                skill: skill.clone(),
                detail: unmet.to_string(),
            },
        };
    }
    Route::Skill { step }
}

/// Now, as script headers write it.
pub fn now_utc() -> String {
    chrono::Utc::now()
        .format("%Y-%m-%d %H:%M:%S UTC")
        .to_string()
}

/// The script for a planner result, or `None` for a refusal.
pub fn script_of(planned: &Planned, request: &str) -> Option<String> {
    let Decision::Plan(plan) = &planned.decision else {
        return None;
    };
    let header = Header {
        request: request.to_string(),
        planner: planned.backend.clone(),
        thinking: Some(plan.thinking.clone()),
        planned_at: now_utc(),
    };
    let added = plan.steps.iter().any(|s| s.added.is_some());
    let body = if added {
        Body::Steps(&plan.steps)
    } else {
        Body::Items(&plan.items)
    };
    Some(to_script(&header, &body))
}
