//! Plans checked against the skills' `requires` / `effects`, and completed where a chain
//! of parameterless skills supplies what is missing.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use drom_core::plan::PlanStep;
use drom_core::semantics::{Literal, LiteralArg};

use crate::world::{SkillInfo, World};

/// A ground fact: predicate and object ids (none for a proposition).
pub type Fact = (String, Vec<String>);

/// Variables of one call, bound by its positive `requires` (`?held` → `red`).
pub(crate) type Binding = BTreeMap<String, String>;

/// A requirement of a step that does not hold when the step would run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("step {step} ({action}) requires `{requirement}`, which does not hold then")]
pub struct Unmet {
    /// 1-based index in the plan.
    pub step: usize,
    /// The action.
    pub action: String,
    /// The requirement, ground (`holding(_)`, `drawer_open`).
    pub requirement: String,
}

/// A step of a checked plan; `added` says why the planner inserted it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckedStep {
    /// The skill call.
    pub step: PlanStep,
    /// `Some(reason)` for a step the registry's semantics inserted.
    pub added: Option<String>,
}

/// Parses a ground fact as scene files and goals write it: `hand_empty`, `on(red, blue)`.
pub fn parse_fact(text: &str) -> Option<(bool, Fact)> {
    let literal = Literal::parse(text, &[]).ok()?;
    let args = literal
        .args
        .iter()
        .map(|arg| match arg {
            LiteralArg::Id(id) => Some(id.clone()),
            _ => None,
        })
        .collect::<Option<Vec<_>>>()?;
    Some((literal.negated, (literal.predicate, args)))
}

/// The facts at the start, from the scene's `facts` (`hand_empty`, `drawer_open`).
pub fn initial_state(world: &World) -> BTreeSet<Fact> {
    world
        .facts
        .iter()
        .filter_map(|text| parse_fact(text))
        .filter(|(negated, _)| !negated)
        .map(|(_, fact)| fact)
        .collect()
}

/// The object a slot is bound to in this call: a parameter's argument, a fixture's one
/// object of its type.
fn bind(world: &World, skill: &SkillInfo, step: &PlanStep, slot: usize) -> Option<String> {
    let name = skill.slots.get(slot)?;
    let params = &skill.signature.params;
    if let Some(position) = params.iter().position(|(n, _)| n == name) {
        return if position == 0 {
            step.object.clone()
        } else {
            None
        };
    }
    let (_, kind) = skill.signature.fixtures.iter().find(|(n, _)| n == name)?;
    world.scene.of_kind(kind).next().map(|o| o.id.0.clone())
}

/// A literal with what the call binds filled in; `None` matches any object.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Pattern {
    pub(crate) predicate: String,
    pub(crate) args: Vec<Option<String>>,
}

impl Pattern {
    pub(crate) fn matches_fact(&self, (predicate, args): &Fact) -> bool {
        *predicate == self.predicate
            && args.len() == self.args.len()
            && self
                .args
                .iter()
                .zip(args)
                .all(|(want, have)| want.as_ref().is_none_or(|w| w == have))
    }

    pub(crate) fn ground_fact(&self) -> Option<Fact> {
        let args = self.args.iter().cloned().collect::<Option<Vec<_>>>()?;
        Some((self.predicate.clone(), args))
    }
}

pub(crate) fn pattern(
    world: &World,
    skill: &SkillInfo,
    step: &PlanStep,
    binding: &Binding,
    literal: &Literal,
) -> Pattern {
    let args = literal
        .args
        .iter()
        .map(|arg| match arg {
            LiteralArg::Any => None,
            LiteralArg::Id(id) => Some(id.clone()),
            LiteralArg::Var(name) => binding.get(name).cloned(),
            LiteralArg::Slot(slot) => bind(world, skill, step, *slot),
        })
        .collect();
    Pattern {
        predicate: literal.predicate.clone(),
        args,
    }
}

fn holds(state: &BTreeSet<Fact>, pattern: &Pattern) -> bool {
    state.iter().any(|fact| pattern.matches_fact(fact))
}

fn describe(pattern: &Pattern, negated: bool) -> String {
    let mut text = pattern.predicate.clone();
    if !pattern.args.is_empty() {
        let args: Vec<&str> = pattern
            .args
            .iter()
            .map(|a| a.as_deref().unwrap_or("_"))
            .collect();
        text = format!("{text}({})", args.join(", "));
    }
    if negated { format!("not {text}") } else { text }
}

/// Every way the call's variables can be bound in `state`: each positive `requires`
/// literal with a variable, in order, matched against the facts. One empty binding for
/// a skill without variables; none when a variable cannot be bound.
pub(crate) fn bindings(
    world: &World,
    skill: &SkillInfo,
    step: &PlanStep,
    state: &BTreeSet<Fact>,
) -> Vec<Binding> {
    let mut partial = vec![Binding::new()];
    for literal in skill.requires.iter().filter(|l| !l.negated) {
        if literal.variables().next().is_none() {
            continue;
        }
        let mut extended = Vec::new();
        for binding in &partial {
            let wanted = pattern(world, skill, step, binding, literal);
            for fact in state.iter().filter(|fact| wanted.matches_fact(fact)) {
                let mut more = binding.clone();
                for (arg, value) in literal.args.iter().zip(&fact.1) {
                    if let LiteralArg::Var(name) = arg {
                        more.entry(name.clone()).or_insert_with(|| value.clone());
                    }
                }
                if !extended.contains(&more) {
                    extended.push(more);
                }
            }
        }
        partial = extended;
    }
    partial
}

fn first_unmet_with(
    world: &World,
    skill: &SkillInfo,
    step: &PlanStep,
    binding: &Binding,
    state: &BTreeSet<Fact>,
) -> Option<(Literal, String)> {
    skill.requires.iter().find_map(|literal| {
        let wanted = pattern(world, skill, step, binding, literal);
        (holds(state, &wanted) == literal.negated)
            .then(|| (literal.clone(), describe(&wanted, literal.negated)))
    })
}

/// The first binding under which every requirement of `step` holds in `state`.
pub(crate) fn runnable_binding(
    world: &World,
    skill: &SkillInfo,
    step: &PlanStep,
    state: &BTreeSet<Fact>,
) -> Option<Binding> {
    bindings(world, skill, step, state)
        .into_iter()
        .find(|b| first_unmet_with(world, skill, step, b, state).is_none())
}

/// The first unmet requirement of `step` in `state`, `None` when it can run.
pub(crate) fn first_unmet(
    world: &World,
    skill: &SkillInfo,
    step: &PlanStep,
    state: &BTreeSet<Fact>,
) -> Option<(Literal, String)> {
    if runnable_binding(world, skill, step, state).is_some() {
        return None;
    }
    let binding = bindings(world, skill, step, state)
        .into_iter()
        .next()
        .unwrap_or_default();
    first_unmet_with(world, skill, step, &binding, state)
}

pub(crate) fn apply_with(
    world: &World,
    skill: &SkillInfo,
    step: &PlanStep,
    binding: &Binding,
    state: &mut BTreeSet<Fact>,
) {
    for literal in &skill.effects {
        let target = pattern(world, skill, step, binding, literal);
        if literal.negated {
            state.retain(|fact| !target.matches_fact(fact));
        } else {
            let args = target
                .args
                .iter()
                .map(|a| a.clone().unwrap_or_else(|| "_".to_string()))
                .collect();
            state.insert((target.predicate, args));
        }
    }
}

/// Applies `step`'s effects under its first runnable binding (or none, when it cannot
/// run: the unbound variables then match anything).
pub(crate) fn apply(world: &World, skill: &SkillInfo, step: &PlanStep, state: &mut BTreeSet<Fact>) {
    let binding = runnable_binding(world, skill, step, state).unwrap_or_default();
    apply_with(world, skill, step, &binding, state);
}

/// Runs the plan symbolically: the state before each step, then the state after the
/// last one or the first unmet requirement. Steps of unknown skills change nothing
/// (validation catches them).
fn simulate(
    world: &World,
    steps: &[PlanStep],
) -> (Vec<BTreeSet<Fact>>, Result<BTreeSet<Fact>, Unmet>) {
    let mut state = initial_state(world);
    let mut before = Vec::with_capacity(steps.len());
    for (index, step) in steps.iter().enumerate() {
        before.push(state.clone());
        let Some(skill) = world.skill(&step.action) else {
            continue;
        };
        if let Some((_, requirement)) = first_unmet(world, skill, step, &state) {
            return (
                before,
                Err(Unmet {
                    step: index + 1,
                    action: step.action.clone(),
                    requirement,
                }),
            );
        }
        apply(world, skill, step, &mut state);
    }
    (before, Ok(state))
}

/// Whether `step`'s effects hold already in `world`: running it would change no fact
/// (`grab_handle` with the handle held). An unknown action's do not.
pub fn effects_hold(world: &World, step: &PlanStep) -> bool {
    let Some(skill) = world.skill(&step.action) else {
        return false;
    };
    let before = initial_state(world);
    let mut after = before.clone();
    apply(world, skill, step, &mut after);
    after == before
}

/// The facts after the plan runs, when every requirement holds on the way.
pub fn state_after(world: &World, steps: &[PlanStep]) -> Result<BTreeSet<Fact>, Unmet> {
    simulate(world, steps).1
}

/// A fact as a scene file writes it: `hand_empty`, `on(red, blue)`.
pub fn fact_text((predicate, args): &Fact) -> String {
    if args.is_empty() {
        predicate.clone()
    } else {
        format!("{predicate}({})", args.join(", "))
    }
}

/// Checks a plan against `requires` / `effects`.
pub fn check(world: &World, steps: &[PlanStep]) -> Result<(), Unmet> {
    simulate(world, steps).1.map(|_| ())
}

/// Checks a plan and, where a requirement is unmet, inserts the shortest chain (up to
/// three) of parameterless available skills that achieves it from an earlier state
/// without making anything true there false; tries the latest insertion point first.
pub fn complete(world: &World, steps: &[PlanStep]) -> Result<Vec<CheckedStep>, Unmet> {
    let mut current: Vec<CheckedStep> = steps
        .iter()
        .map(|step| CheckedStep {
            step: step.clone(),
            added: None,
        })
        .collect();
    let helpers: Vec<&SkillInfo> = world
        .available()
        .into_iter()
        .filter(|s| s.signature.params.is_empty())
        .collect();
    for _ in 0..6 {
        let plain: Vec<PlanStep> = current.iter().map(|c| c.step.clone()).collect();
        let (before, outcome) = simulate(world, &plain);
        let Err(unmet) = outcome else {
            return Ok(current);
        };
        let index = unmet.step - 1;
        let skill = world.skill(&unmet.action).ok_or_else(|| unmet.clone())?;
        let (literal, _) = first_unmet(world, skill, &plain[index], &before[index])
            .ok_or_else(|| unmet.clone())?;
        if literal.negated {
            return Err(unmet);
        }
        let binding = bindings(world, skill, &plain[index], &before[index])
            .into_iter()
            .next()
            .unwrap_or_default();
        let target = pattern(world, skill, &plain[index], &binding, &literal);
        let mut fixed = None;
        for at in (0..=index).rev() {
            let Some(chain) = achieve(world, &helpers, &before[at], &target) else {
                continue;
            };
            let mut candidate = current.clone();
            let reason = format!("{} needs `{}`", unmet.action, unmet.requirement);
            for (offset, id) in chain.iter().enumerate() {
                candidate.insert(
                    at + offset,
                    CheckedStep {
                        step: PlanStep {
                            action: id.clone(),
                            object: None,
                        },
                        added: Some(reason.clone()),
                    },
                );
            }
            let plain: Vec<PlanStep> = candidate.iter().map(|c| c.step.clone()).collect();
            match simulate(world, &plain).1 {
                Ok(_) => {
                    fixed = Some(candidate);
                    break;
                }
                Err(next) if next.step > unmet.step + chain.len() => {
                    fixed = Some(candidate);
                    break;
                }
                Err(_) => {}
            }
        }
        match fixed {
            Some(candidate) => current = candidate,
            None => return Err(unmet),
        }
    }
    let plain: Vec<PlanStep> = current.iter().map(|c| c.step.clone()).collect();
    check(world, &plain).map(|()| current)
}

/// Breadth-first search for a chain of helper skills that makes `target` hold and
/// keeps every fact of `start`.
fn achieve(
    world: &World,
    helpers: &[&SkillInfo],
    start: &BTreeSet<Fact>,
    target: &Pattern,
) -> Option<Vec<String>> {
    let mut queue = VecDeque::from([(start.clone(), Vec::<String>::new())]);
    while let Some((state, chain)) = queue.pop_front() {
        if !chain.is_empty() && holds(&state, target) && start.is_subset(&state) {
            return Some(chain);
        }
        if chain.len() == 3 {
            continue;
        }
        for skill in helpers {
            let step = PlanStep {
                action: skill.id().to_string(),
                object: None,
            };
            if first_unmet(world, skill, &step, &state).is_some() {
                continue;
            }
            let mut next = state.clone();
            apply(world, skill, &step, &mut next);
            if next == state {
                continue;
            }
            let mut longer = chain.clone();
            longer.push(skill.id().to_string());
            queue.push_back((next, longer));
        }
    }
    None
}
/// Every call the available skills allow in `world`: one per parameterless skill, one
/// per object of its type for a skill with a parameter.
pub fn ground_calls(world: &World) -> Vec<PlanStep> {
    world
        .available()
        .into_iter()
        .flat_map(|skill| {
            let action = skill.signature.id.clone();
            match skill.signature.params.first() {
                None => vec![PlanStep {
                    action,
                    object: None,
                }],
                Some((_, kind)) => world
                    .scene
                    .of_kind(kind)
                    .map(|object| PlanStep {
                        action: action.clone(),
                        object: Some(object.id.0.clone()),
                    })
                    .collect(),
            }
        })
        .collect()
}

/// Longest lead-up [`world_where_runnable`] looks for.
pub const LEAD_UP_CALLS: usize = 3;

/// `world` with the facts that the shortest lead-up (at most [`LEAD_UP_CALLS`] calls,
/// found breadth first) to `step` leaves, so that `step` can run; `None` when none is
/// found.
pub fn world_where_runnable(world: &World, step: &PlanStep) -> Option<World> {
    let calls = ground_calls(world);
    let mut frontier: Vec<Vec<PlanStep>> = vec![Vec::new()];
    for length in 0..=LEAD_UP_CALLS {
        let mut next = Vec::new();
        for lead_up in frontier {
            let mut plan = lead_up.clone();
            plan.push(step.clone());
            if check(world, &plan).is_ok() {
                let facts = state_after(world, &lead_up).ok()?;
                let mut prepared = world.clone();
                prepared.facts = facts.iter().map(fact_text).collect();
                return Some(prepared);
            }
            if length == LEAD_UP_CALLS {
                continue;
            }
            for call in &calls {
                let mut longer = lead_up.clone();
                longer.push(call.clone());
                if check(world, &longer).is_ok() {
                    next.push(longer);
                }
            }
        }
        frontier = next;
    }
    None
}
