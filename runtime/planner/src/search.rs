//! Goals over the skills' facts, and the search that finds a plan reaching them.
//!
//! A goal is a few ground literals (`on(red, blue)`, `in_drawer(all)`, `not drawer_open`)
//! over the predicates the available skills' `effects` change, checked against the scene
//! (arity, object ids, their types). The search is A* over the symbolic states the
//! skills' `requires` / `effects` define, guided by the additive relaxed-plan heuristic
//! (h_add); a goal the relaxation cannot reach is refused at once, and every plan found
//! is replayed by [`crate::semantics::check`] and stripped of steps it does not need.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap, HashMap};

use drom_core::plan::PlanStep;
use drom_core::semantics::{Literal, LiteralArg};

use crate::semantics::{
    Fact, Pattern, apply_with, fact_text, ground_calls, initial_state, pattern, runnable_binding,
    state_after,
};
use crate::world::{SkillInfo, World};

/// The argument that stands for every object of its type in a goal: `in_drawer(all)`.
pub const ALL: &str = "all";

/// States the search expands before it gives up.
pub const DEFAULT_NODE_LIMIT: usize = 5_000;

/// A predicate a goal may name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Predicate {
    /// Its name.
    pub name: String,
    /// The object type of each argument, where the skills' slots say it.
    pub kinds: Vec<Option<String>>,
    /// Available skills whose effects make it true.
    pub made_by: Vec<String>,
    /// Available skills whose effects make it false.
    pub unmade_by: Vec<String>,
}

impl Predicate {
    /// `on(cube, cube)`, `drawer_open`.
    pub fn signature(&self) -> String {
        if self.kinds.is_empty() {
            return self.name.clone();
        }
        let kinds: Vec<&str> = self
            .kinds
            .iter()
            .map(|k| k.as_deref().unwrap_or("object"))
            .collect();
        format!("{}({})", self.name, kinds.join(", "))
    }
}

/// One ground literal of a goal.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct GoalLiteral {
    /// Must not hold at the end.
    pub negated: bool,
    /// The fact.
    pub fact: Fact,
}

impl GoalLiteral {
    /// `not on(red, blue)`.
    pub fn text(&self) -> String {
        let fact = fact_text(&self.fact);
        if self.negated {
            format!("not {fact}")
        } else {
            fact
        }
    }

    /// Whether it holds in `state`.
    pub fn holds(&self, state: &BTreeSet<Fact>) -> bool {
        state.contains(&self.fact) != self.negated
    }
}

/// What must be true at the end, ground and with `all` expanded.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Goal {
    /// Every literal, in the order written (duplicates dropped).
    pub literals: Vec<GoalLiteral>,
}

impl Goal {
    /// Whether every literal holds in `state`.
    pub fn holds(&self, state: &BTreeSet<Fact>) -> bool {
        self.literals.iter().all(|l| l.holds(state))
    }

    /// The literals as text.
    pub fn texts(&self) -> Vec<String> {
        self.literals.iter().map(GoalLiteral::text).collect()
    }
}

/// Why a goal does not fit the world.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GoalError {
    /// Not `name(arg, ...)` with ids.
    #[error("`{0}` is not a fact such as `drawer_open` or `on(red, blue)`")]
    Syntax(String),
    /// A predicate no available skill changes.
    #[error("no skill here changes `{predicate}`; a goal may name {known}")]
    UnknownPredicate {
        /// The predicate.
        predicate: String,
        /// The vocabulary, as signatures.
        known: String,
    },
    /// Wrong number of arguments.
    #[error("`{literal}`: `{signature}` takes {expected} argument(s)")]
    Arity {
        /// The literal.
        literal: String,
        /// The predicate's signature.
        signature: String,
        /// Its arity.
        expected: usize,
    },
    /// An id the scene does not have, or of the wrong type.
    #[error("`{id}` in `{literal}` is not {what} in this scene")]
    NoSuchObject {
        /// The literal.
        literal: String,
        /// The id.
        id: String,
        /// What was wanted (`a cube`).
        what: String,
    },
    /// `p` and `not p` both.
    #[error("the goal asks for both `{0}` and `not {0}`")]
    Contradiction(String),
    /// Nothing asked.
    #[error("the goal is empty")]
    Empty,
}

/// Why no plan was found.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SearchFailure {
    /// Even ignoring what the skills undo, no sequence makes this literal hold.
    #[error("no sequence of the available skills makes `{0}` true here")]
    Unreachable(String),
    /// Every reachable state was seen and none satisfies the goal.
    #[error("no sequence of the available skills reaches the goal ({0} states tried)")]
    Exhausted(usize),
    /// The node limit was reached.
    #[error("no plan found within {0} states")]
    GaveUp(usize),
}

fn slot_kind(skill: &SkillInfo, slot: usize) -> Option<String> {
    let name = skill.slots.get(slot)?;
    skill
        .signature
        .params
        .iter()
        .chain(&skill.signature.fixtures)
        .find(|(n, _)| n == name)
        .map(|(_, kind)| kind.clone())
}

/// The predicates a goal may name in `world`: every predicate the available skills'
/// effects change, with argument types taken from the slots they are written with
/// (a variable's from the `requires` literal that binds it).
pub fn vocabulary(world: &World) -> Vec<Predicate> {
    let available = world.available();
    let mut kinds: BTreeMap<(String, usize), String> = BTreeMap::new();
    let literals = |skill: &'_ SkillInfo| -> Vec<Literal> {
        skill
            .requires
            .iter()
            .chain(&skill.effects)
            .cloned()
            .collect()
    };
    // Slots first, then variables through the literal that binds them, to a fixpoint.
    for _ in 0..3 {
        for skill in &available {
            let mut variable_kinds: BTreeMap<String, String> = BTreeMap::new();
            for literal in skill.requires.iter().filter(|l| !l.negated) {
                for (position, arg) in literal.args.iter().enumerate() {
                    if let LiteralArg::Var(name) = arg
                        && let Some(kind) = kinds.get(&(literal.predicate.clone(), position))
                    {
                        variable_kinds.insert(name.clone(), kind.clone());
                    }
                }
            }
            for literal in literals(skill) {
                for (position, arg) in literal.args.iter().enumerate() {
                    let kind = match arg {
                        LiteralArg::Slot(slot) => slot_kind(skill, *slot),
                        LiteralArg::Var(name) => variable_kinds.get(name).cloned(),
                        LiteralArg::Id(id) => world.scene.find(id).map(|o| o.kind.clone()),
                        LiteralArg::Any => None,
                    };
                    if let Some(kind) = kind {
                        kinds
                            .entry((literal.predicate.clone(), position))
                            .or_insert(kind);
                    }
                }
            }
        }
    }
    let mut out: Vec<Predicate> = Vec::new();
    for skill in &available {
        for literal in &skill.effects {
            let index = match out.iter().position(|p| p.name == literal.predicate) {
                Some(index) => index,
                None => {
                    out.push(Predicate {
                        name: literal.predicate.clone(),
                        kinds: (0..literal.args.len())
                            .map(|i| kinds.get(&(literal.predicate.clone(), i)).cloned())
                            .collect(),
                        made_by: Vec::new(),
                        unmade_by: Vec::new(),
                    });
                    out.len() - 1
                }
            };
            let list = if literal.negated {
                &mut out[index].unmade_by
            } else {
                &mut out[index].made_by
            };
            if !list.iter().any(|s| s == skill.id()) {
                list.push(skill.id().to_string());
            }
        }
    }
    out
}

/// Parses and grounds a goal: predicates from [`vocabulary`], ids of the scene of the
/// right type, `all` expanded to every object of the argument's type.
pub fn parse_goal(world: &World, texts: &[String]) -> Result<Goal, GoalError> {
    let predicates = vocabulary(world);
    let known = || {
        predicates
            .iter()
            .map(Predicate::signature)
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut literals: Vec<GoalLiteral> = Vec::new();
    for text in texts {
        let literal = Literal::parse(text, &[]).map_err(|_| GoalError::Syntax(text.clone()))?;
        let Some(predicate) = predicates.iter().find(|p| p.name == literal.predicate) else {
            return Err(GoalError::UnknownPredicate {
                predicate: literal.predicate,
                known: known(),
            });
        };
        if literal.args.len() != predicate.kinds.len() {
            return Err(GoalError::Arity {
                literal: text.clone(),
                signature: predicate.signature(),
                expected: predicate.kinds.len(),
            });
        }
        // Each argument's choices: one id, or every object of its type for `all`.
        let mut choices: Vec<Vec<String>> = Vec::new();
        for (arg, kind) in literal.args.iter().zip(&predicate.kinds) {
            let what = kind
                .as_deref()
                .map_or("an object".to_string(), |k| format!("a {k}"));
            let id = match arg {
                LiteralArg::Id(id) => id.clone(),
                _ => return Err(GoalError::Syntax(text.clone())),
            };
            if id == ALL {
                let Some(kind) = kind else {
                    return Err(GoalError::Syntax(text.clone()));
                };
                choices.push(world.scene.of_kind(kind).map(|o| o.id.0.clone()).collect());
                continue;
            }
            let fits = world
                .scene
                .find(&id)
                .is_some_and(|o| kind.as_ref().is_none_or(|k| *k == o.kind));
            if !fits {
                return Err(GoalError::NoSuchObject {
                    literal: text.clone(),
                    id,
                    what,
                });
            }
            choices.push(vec![id]);
        }
        let mut grounds: Vec<Vec<String>> = vec![Vec::new()];
        for options in &choices {
            grounds = grounds
                .into_iter()
                .flat_map(|prefix| {
                    options.iter().map(move |o| {
                        let mut longer = prefix.clone();
                        longer.push(o.clone());
                        longer
                    })
                })
                .collect();
        }
        for args in grounds {
            let ground = GoalLiteral {
                negated: literal.negated,
                fact: (literal.predicate.clone(), args),
            };
            if !literals.contains(&ground) {
                literals.push(ground);
            }
        }
    }
    if literals.is_empty() {
        return Err(GoalError::Empty);
    }
    for literal in &literals {
        if literals
            .iter()
            .any(|other| other.fact == literal.fact && other.negated != literal.negated)
        {
            return Err(GoalError::Contradiction(fact_text(&literal.fact)));
        }
    }
    Ok(Goal { literals })
}

/// A call with its variables bound: what the relaxation reasons over.
struct GroundOp {
    /// Positive requirements (`None` arguments match any object).
    requires: Vec<Pattern>,
    /// Facts it makes true.
    adds: Vec<Fact>,
    /// Facts it makes false (patterns).
    deletes: Vec<Pattern>,
}

struct Domain<'a> {
    world: &'a World,
    calls: Vec<(PlanStep, &'a SkillInfo)>,
    ops: Vec<GroundOp>,
}

impl<'a> Domain<'a> {
    fn new(world: &'a World) -> Domain<'a> {
        let calls: Vec<(PlanStep, &SkillInfo)> = ground_calls(world)
            .into_iter()
            .filter_map(|step| {
                let skill = world.skill(&step.action)?;
                Some((step, skill))
            })
            .collect();
        let ids: Vec<String> = world.scene.objects.iter().map(|o| o.id.0.clone()).collect();
        let mut ops = Vec::new();
        for (step, skill) in &calls {
            let mut variables: Vec<&str> = Vec::new();
            for literal in skill.requires.iter().filter(|l| !l.negated) {
                for name in literal.variables() {
                    if !variables.contains(&name) {
                        variables.push(name);
                    }
                }
            }
            let mut binds: Vec<crate::semantics::Binding> = vec![Default::default()];
            for name in variables {
                binds = binds
                    .into_iter()
                    .flat_map(|b| {
                        ids.iter().map(move |id| {
                            let mut more = b.clone();
                            more.insert(name.to_string(), id.clone());
                            more
                        })
                    })
                    .collect();
            }
            for binding in binds {
                let of = |literal: &Literal| pattern(world, skill, step, &binding, literal);
                let requires: Vec<Pattern> = skill
                    .requires
                    .iter()
                    .filter(|l| !l.negated)
                    .map(of)
                    .collect();
                let contradictory = skill.requires.iter().filter(|l| l.negated).any(|l| {
                    let unwanted = of(l).ground_fact();
                    unwanted.is_some() && requires.iter().any(|p| p.ground_fact() == unwanted)
                });
                if contradictory {
                    continue;
                }
                let adds = skill
                    .effects
                    .iter()
                    .filter(|l| !l.negated)
                    .map(|l| {
                        let target = of(l);
                        let args = target
                            .args
                            .iter()
                            .map(|a| a.clone().unwrap_or_else(|| "_".to_string()))
                            .collect();
                        (target.predicate, args)
                    })
                    .collect();
                let deletes = skill.effects.iter().filter(|l| l.negated).map(of).collect();
                ops.push(GroundOp {
                    requires,
                    adds,
                    deletes,
                });
            }
        }
        Domain { world, calls, ops }
    }

    fn successors(&self, state: &BTreeSet<Fact>) -> Vec<(usize, BTreeSet<Fact>)> {
        let mut out = Vec::new();
        for (index, (step, skill)) in self.calls.iter().enumerate() {
            let Some(binding) = runnable_binding(self.world, skill, step, state) else {
                continue;
            };
            let mut next = state.clone();
            apply_with(self.world, skill, step, &binding, &mut next);
            if next != *state {
                out.push((index, next));
            }
        }
        out
    }

    /// h_add: the sum over the goal's literals of the cheapest relaxed way to each (what
    /// effects undo and negative requirements ignored). `Err(literal)` when one is
    /// unreachable.
    /// The relaxed cost of every fact reachable from `state`, and of every ground op.
    #[allow(clippy::type_complexity)]
    fn relaxed(&self, state: &BTreeSet<Fact>) -> (HashMap<Fact, usize>, Vec<Option<usize>>) {
        let mut cost: HashMap<Fact, usize> = state.iter().map(|f| (f.clone(), 0)).collect();
        let lookup = |cost: &HashMap<Fact, usize>, wanted: &Pattern| -> Option<usize> {
            match wanted.ground_fact() {
                Some(fact) => cost.get(&fact).copied(),
                None => cost
                    .iter()
                    .filter(|(fact, _)| wanted.matches_fact(fact))
                    .map(|(_, c)| *c)
                    .min(),
            }
        };
        let mut op_cost: Vec<Option<usize>> = vec![None; self.ops.len()];
        for _ in 0..64 {
            let mut changed = false;
            for (index, op) in self.ops.iter().enumerate() {
                let mut total = 1;
                let mut reachable = true;
                for wanted in &op.requires {
                    match lookup(&cost, wanted) {
                        Some(c) => total += c,
                        None => {
                            reachable = false;
                            break;
                        }
                    }
                }
                if !reachable || op_cost[index].is_some_and(|c| c <= total) {
                    continue;
                }
                op_cost[index] = Some(total);
                for fact in &op.adds {
                    if cost.get(fact).is_none_or(|c| total < *c) {
                        cost.insert(fact.clone(), total);
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        (cost, op_cost)
    }

    fn heuristic(&self, state: &BTreeSet<Fact>, goal: &Goal) -> Result<usize, String> {
        let (cost, op_cost) = self.relaxed(state);
        let mut sum = 0;
        for literal in &goal.literals {
            let part = match (literal.negated, state.contains(&literal.fact)) {
                (false, _) => cost.get(&literal.fact).copied(),
                (true, false) => Some(0),
                (true, true) => self
                    .ops
                    .iter()
                    .zip(&op_cost)
                    .filter(|(op, _)| op.deletes.iter().any(|d| d.matches_fact(&literal.fact)))
                    .filter_map(|(_, c)| *c)
                    .min(),
            };
            sum += part.ok_or_else(|| literal.text())?;
        }
        Ok(sum)
    }
}

/// The goal literals that may hold at the end of some plan from `world`'s facts, by the
/// relaxation (an over-approximation: what it leaves out no plan reaches): every fact
/// reachable ignoring what effects undo, and `not` of each fact that is false now or that
/// some reachable call undoes.
pub fn reachable_literals(world: &World) -> Vec<GoalLiteral> {
    let domain = Domain::new(world);
    let start = initial_state(world);
    let (cost, op_cost) = domain.relaxed(&start);
    let mut facts: Vec<Fact> = cost
        .into_keys()
        .filter(|(_, args)| !args.iter().any(|a| a == "_"))
        .collect();
    facts.sort();
    let mut out: Vec<GoalLiteral> = facts
        .iter()
        .map(|fact| GoalLiteral {
            negated: false,
            fact: fact.clone(),
        })
        .collect();
    for fact in &facts {
        let undoable = !start.contains(fact)
            || domain
                .ops
                .iter()
                .zip(&op_cost)
                .any(|(op, c)| c.is_some() && op.deletes.iter().any(|d| d.matches_fact(fact)));
        if undoable {
            out.push(GoalLiteral {
                negated: true,
                fact: fact.clone(),
            });
        }
    }
    out
}

/// A search node: state, parent node, call that led here, steps so far.
type Node = (BTreeSet<Fact>, Option<usize>, Option<usize>, usize);

/// A plan the search found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Found {
    /// The calls, in order.
    pub steps: Vec<PlanStep>,
    /// States expanded.
    pub expanded: usize,
}

/// The shortest plan A* with h_add finds from `world`'s facts to `goal`, within `limit`
/// expanded states, stripped of any step the goal does not need. An empty plan when the
/// goal holds already.
pub fn search(world: &World, goal: &Goal, limit: usize) -> Result<Found, SearchFailure> {
    search_after(world, &[], goal, limit)
}

/// [`search`] from the state `done` leaves; the plan returned is what comes after.
fn search_after(
    world: &World,
    done: &[PlanStep],
    goal: &Goal,
    limit: usize,
) -> Result<Found, SearchFailure> {
    let domain = Domain::new(world);
    let start = state_after(world, done).map_err(|_| SearchFailure::Exhausted(0))?;
    let h = domain
        .heuristic(&start, goal)
        .map_err(SearchFailure::Unreachable)?;
    // Nodes: state, parent, call, cost so far. The heap orders by f, then h, then insertion.
    let mut nodes: Vec<Node> = vec![(start.clone(), None, None, 0)];
    let mut best: HashMap<BTreeSet<Fact>, usize> = HashMap::from([(start, 0)]);
    let mut open = BinaryHeap::from([Reverse((h, h, 0usize))]);
    let mut expanded = 0;
    while let Some(Reverse((_, _, node))) = open.pop() {
        let (state, _, _, g) = nodes[node].clone();
        if best.get(&state).is_some_and(|b| *b < g) {
            continue;
        }
        if goal.holds(&state) {
            let mut calls = Vec::new();
            let mut at = node;
            while let (_, Some(parent), Some(call), _) = &nodes[at] {
                calls.push(domain.calls[*call].0.clone());
                at = *parent;
            }
            calls.reverse();
            return Ok(Found {
                steps: shorten(world, done, goal, calls),
                expanded,
            });
        }
        expanded += 1;
        if expanded > limit {
            return Err(SearchFailure::GaveUp(limit));
        }
        for (call, next) in domain.successors(&state) {
            let g_next = g + 1;
            if best.get(&next).is_some_and(|b| *b <= g_next) {
                continue;
            }
            let Ok(h_next) = domain.heuristic(&next, goal) else {
                continue;
            };
            best.insert(next.clone(), g_next);
            nodes.push((next, Some(node), Some(call), g_next));
            open.push(Reverse((g_next + h_next, h_next, nodes.len() - 1)));
        }
    }
    Err(SearchFailure::Exhausted(expanded))
}

/// Drops every step (latest first) whose removal leaves a plan that still runs after
/// `done` and still reaches `goal`.
fn shorten(
    world: &World,
    done: &[PlanStep],
    goal: &Goal,
    mut steps: Vec<PlanStep>,
) -> Vec<PlanStep> {
    let mut index = steps.len();
    while index > 0 {
        index -= 1;
        let mut without = steps.clone();
        without.remove(index);
        let whole: Vec<PlanStep> = done.iter().chain(&without).cloned().collect();
        if state_after(world, &whole).is_ok_and(|state| goal.holds(&state)) {
            steps = without;
            index = index.min(steps.len());
        }
    }
    steps
}

/// States the tidy-up after a plan may expand, per attempt.
pub const TIDY_LIMIT: usize = 500;

/// The plan for `goal` that leaves the rest of the world as it found it, where it can:
/// the shortest plan [`search`] finds, then, for the facts that plan changed which the
/// goal does not name (the drawer opened to reach into it), the steps that set them back
/// while the goal still holds. All of them when one tidy-up reaches that, otherwise each
/// in turn that can be (a held cube cannot also leave the hand empty). "Put the red cube
/// in the drawer" closes the drawer again; "…and leave it open" names `drawer_open`.
pub fn plan_for(world: &World, goal: &Goal, limit: usize) -> Result<Found, SearchFailure> {
    let found = search(world, goal, limit)?;
    let start = initial_state(world);
    let Ok(end) = state_after(world, &found.steps) else {
        return Ok(found);
    };
    let changed: Vec<GoalLiteral> = start
        .symmetric_difference(&end)
        .filter(|fact| !goal.literals.iter().any(|l| &l.fact == *fact))
        .map(|fact| GoalLiteral {
            negated: !start.contains(fact),
            fact: fact.clone(),
        })
        .collect();
    if changed.is_empty() {
        return Ok(found);
    }
    let mut expanded = found.expanded;
    let mut tidy_up = |kept: &Goal| {
        let attempt = search_after(world, &found.steps, kept, TIDY_LIMIT);
        expanded += match &attempt {
            Ok(tidy) => tidy.expanded,
            Err(_) => TIDY_LIMIT,
        };
        attempt.ok()
    };
    let every = Goal {
        literals: goal.literals.iter().chain(&changed).cloned().collect(),
    };
    let mut suffix = tidy_up(&every);
    if suffix.is_none() && changed.len() > 1 {
        let mut kept = goal.clone();
        for literal in &changed {
            let mut trial = kept.clone();
            trial.literals.push(literal.clone());
            if let Some(tidy) = tidy_up(&trial) {
                kept = trial;
                suffix = Some(tidy);
            }
        }
    }
    let mut steps = found.steps.clone();
    if let Some(tidy) = suffix {
        steps.extend(tidy.steps);
    }
    Ok(Found { steps, expanded })
}

/// States each attempt of [`satisfiable_part`] may expand.
pub const REPAIR_LIMIT: usize = 500;
/// Most parts [`satisfiable_part`] tries.
pub const REPAIR_ATTEMPTS: usize = 16;

/// The largest part of a `goal` no plan reaches that some plan does, among those that
/// still mention every object in `named`: larger parts first, and among parts of one
/// size those that keep the goal's earlier literals. A model that writes
/// `in_drawer(black), on(black, yellow)` for "put the black cube on the yellow one" asks
/// for two places at once; `on(black, yellow)` is what can be done. `None` when no part
/// within [`REPAIR_ATTEMPTS`] is reachable.
pub fn satisfiable_part(world: &World, goal: &Goal, named: &[String]) -> Option<(Goal, Found)> {
    let n = goal.literals.len();
    if !(2..=MAX_REPAIRED).contains(&n) {
        return None;
    }
    let mut attempts = 0;
    for size in (1..n).rev() {
        let mut parts: Vec<Vec<usize>> = (0u32..1 << n)
            .filter(|mask| mask.count_ones() as usize == size)
            .map(|mask| (0..n).filter(|i| mask & (1 << i) != 0).collect())
            .collect();
        parts.sort();
        for part in parts {
            let literals: Vec<GoalLiteral> =
                part.iter().map(|&i| goal.literals[i].clone()).collect();
            let covers = named
                .iter()
                .all(|id| literals.iter().any(|l| l.fact.1.contains(id)));
            if !covers {
                continue;
            }
            if attempts == REPAIR_ATTEMPTS {
                return None;
            }
            attempts += 1;
            let part = Goal { literals };
            if let Ok(found) = plan_for(world, &part, REPAIR_LIMIT) {
                return Some((part, found));
            }
        }
    }
    None
}

/// Most literals a goal may have for [`satisfiable_part`] to look into its parts.
const MAX_REPAIRED: usize = 8;

/// The smallest goal that makes the search reproduce what `steps` leave: the facts the
/// plan changes, then, one at a time, each fact it touches whose final value the search's
/// plan would leave different. `None` when `steps` do not run in `world`.
pub fn goal_of_plan(world: &World, steps: &[PlanStep]) -> Option<Goal> {
    let start = initial_state(world);
    let end = state_after(world, steps).ok()?;
    let mut touched: BTreeSet<Fact> = BTreeSet::new();
    for prefix in 1..=steps.len() {
        let state = state_after(world, &steps[..prefix]).ok()?;
        touched.extend(state.symmetric_difference(&start).cloned());
    }
    let mut literals: Vec<GoalLiteral> = end
        .difference(&start)
        .map(|fact| GoalLiteral {
            negated: false,
            fact: fact.clone(),
        })
        .collect();
    if literals.is_empty() {
        literals = start
            .difference(&end)
            .map(|fact| GoalLiteral {
                negated: true,
                fact: fact.clone(),
            })
            .collect();
    }
    for _ in 0..touched.len() + 1 {
        let goal = Goal {
            literals: literals.clone(),
        };
        if goal.literals.is_empty() {
            return None;
        }
        let found = plan_for(world, &goal, DEFAULT_NODE_LIMIT).ok()?;
        let reached = state_after(world, &found.steps).ok()?;
        let differs = touched
            .iter()
            .find(|fact| reached.contains(*fact) != end.contains(*fact));
        match differs {
            None => return Some(goal),
            Some(fact) => literals.push(GoalLiteral {
                negated: !end.contains(fact),
                fact: fact.clone(),
            }),
        }
    }
    None
}

/// A goal's literals with `all` written back where a positive one-argument literal holds
/// for every object (two or more) of its argument's type: `in_drawer(all)`.
pub fn compress(world: &World, goal: &Goal) -> Vec<String> {
    let predicates = vocabulary(world);
    let mut out: Vec<String> = Vec::new();
    let mut folded: BTreeSet<String> = BTreeSet::new();
    for literal in &goal.literals {
        let (name, args) = &literal.fact;
        let kind = predicates
            .iter()
            .find(|p| p.name == *name && p.kinds.len() == 1)
            .and_then(|p| p.kinds[0].clone());
        if let (false, 1, Some(kind)) = (literal.negated, args.len(), kind) {
            let all: Vec<String> = world.scene.of_kind(&kind).map(|o| o.id.0.clone()).collect();
            let every = all.len() >= 2
                && all.iter().all(|id| {
                    goal.literals
                        .iter()
                        .any(|l| !l.negated && l.fact == (name.clone(), vec![id.clone()]))
                });
            if every {
                if folded.insert(name.clone()) {
                    out.push(format!("{name}({ALL})"));
                }
                continue;
            }
        }
        out.push(literal.text());
    }
    out
}
