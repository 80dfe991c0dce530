//! The output constraint, derived from the live registry and scene: a GBNF grammar for
//! llama.cpp and the equivalent JSON schema for OpenAI-compatible servers. Only available
//! actions, with the objects of the scene their parameter takes, can be produced.

use serde_json::{Value, json};

use std::collections::BTreeSet;

use drom_core::plan::{EACH, PlanStep};

use crate::semantics::{Fact, apply, first_unmet, initial_state};
use crate::world::{SkillInfo, World};

/// Longest `thinking` / `refusal` text, characters.
pub const MAX_TEXT_CHARS: usize = 120;
/// Most plan entries.
pub const MAX_ITEMS: usize = 12;

/// Both forms of one constraint.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// GBNF, root rule `root`.
    pub gbnf: String,
    /// JSON schema of the same language (modulo whitespace).
    pub json_schema: Value,
}

/// The constraint for plans in `world`. With `objects`, parameters take only those ids
/// (the objects a request names); `None` allows every object of the right type.
pub fn constraint(world: &World, objects: Option<&[String]>) -> Constraint {
    Constraint {
        gbnf: gbnf(world, objects),
        json_schema: json_schema(world),
    }
}

fn literal(text: &str) -> String {
    serde_json::to_string(text).map_or_else(
        |_| "\"\"".to_string(),
        |quoted| {
            // A GBNF literal is a double-quoted string with backslash escapes: quote the JSON.
            let escaped = quoted.replace('\\', "\\\\").replace('"', "\\\"");
            format!("\"{escaped}\"")
        },
    )
}

/// The rules both grammars share: `refusal`, a short JSON string `text`, whitespace `ws`.
fn text_rules() -> Vec<String> {
    let text = format!("\"\\\"\" [^\"\\\\\\x00-\\x1f]{{0,{MAX_TEXT_CHARS}}} \"\\\"\"");
    vec![
        format!("refusal ::= {} ws \":\" ws text", literal("refusal")),
        format!("text ::= {text}"),
        "ws ::= [ \\t\\n]{0,8}".to_string(),
    ]
}

fn objects_of(world: &World, kind: &str) -> Vec<String> {
    world.scene.of_kind(kind).map(|o| o.id.0.clone()).collect()
}

fn step_rule(skill: &SkillInfo, object_rule: Option<&str>) -> String {
    let mut rule = format!(
        "\"{{\" ws {} ws \":\" ws {}",
        literal("action"),
        literal(skill.id())
    );
    if let Some(object_rule) = object_rule {
        rule.push_str(&format!(
            " ws \",\" ws {} ws \":\" ws {object_rule}",
            literal("object")
        ));
    }
    rule.push_str(" ws \"}\"");
    rule
}

/// GBNF whose plans are runs of the skills' symbolic model: from the scene's facts, a
/// step may follow only where its `requires` hold, and loops only where their body
/// returns to the state it started in. Objects are those of `objects` (all the scene's
/// when `None`); loops only when no object is named.
fn gbnf(world: &World, objects: Option<&[String]>) -> String {
    let available = world.available();
    let head = format!(
        "\"{{\" ws {} ws \":\" ws text ws \",\" ws",
        literal("thinking")
    );
    let mut rules = text_rules();
    let machine = StateMachine::build(world, &available, objects);
    if machine.transitions.first().is_none_or(|t| t.is_empty()) {
        rules.insert(0, format!("root ::= {head} refusal ws \"}}\""));
        return rules.join("\n") + "\n";
    }
    rules.insert(0, format!("root ::= {head} (plan | refusal) ws \"}}\""));
    rules.push(format!(
        "plan ::= {} ws \":\" ws \"[\" ws p0-0 ws \"]\"",
        literal("plan")
    ));
    // Rules only for (state, depth) pairs reachable from the start.
    let mut pending = vec![(0usize, 0usize)];
    let mut done = std::collections::BTreeSet::new();
    while let Some((state, depth)) = pending.pop() {
        if !done.insert((state, depth)) {
            continue;
        }
        let mut alternatives = Vec::new();
        for (text, next) in &machine.transitions[state] {
            if depth + 1 < MAX_ITEMS && !machine.transitions[*next].is_empty() {
                alternatives.push(format!("{text} (ws \",\" ws p{next}-{})?", depth + 1));
                pending.push((*next, depth + 1));
            } else {
                alternatives.push(text.clone());
            }
        }
        rules.push(format!("p{state}-{depth} ::= {}", alternatives.join(" | ")));
    }
    rules.join("\n") + "\n"
}

/// The symbolic model unrolled over reachable states: per state, the step (or loop)
/// texts allowed there and the state each leads to.
struct StateMachine {
    transitions: Vec<Vec<(String, usize)>>,
}

const MAX_STATES: usize = 256;
const MAX_LOOP_BODY: usize = 3;

impl StateMachine {
    fn build(world: &World, available: &[&SkillInfo], objects: Option<&[String]>) -> StateMachine {
        // States keep only facts some skill requires to hold: those only ever required
        // not to hold (`on`, `in_drawer`) would multiply the states past the cap, and the
        // check after decoding still judges them.
        let required: BTreeSet<&str> = available
            .iter()
            .flat_map(|s| s.requires.iter())
            .filter(|l| !l.negated)
            .map(|l| l.predicate.as_str())
            .collect();
        let project =
            |state: &mut BTreeSet<Fact>| state.retain(|(p, _)| required.contains(p.as_str()));
        let mut start = initial_state(world);
        project(&mut start);
        let mut states: Vec<BTreeSet<Fact>> = vec![start];
        let mut transitions: Vec<Vec<(String, usize)>> = Vec::new();
        let moves = |state: &BTreeSet<Fact>,
                     each: Option<&str>|
         -> Vec<(PlanStep, String, BTreeSet<Fact>)> {
            let mut out = Vec::new();
            for skill in available {
                let choices: Vec<Option<String>> = match (skill.signature.params.first(), each) {
                    (None, _) => vec![None],
                    (Some(_), Some(kind)) if skill.signature.params[0].1 == kind => {
                        vec![Some(EACH.to_string())]
                    }
                    (Some(_), Some(_)) => Vec::new(),
                    (Some((_, kind)), None) => objects_of(world, kind)
                        .into_iter()
                        .filter(|id| objects.is_none_or(|allowed| allowed.contains(id)))
                        .map(Some)
                        .collect(),
                };
                for object in choices {
                    let step = PlanStep {
                        action: skill.id().to_string(),
                        object: object.clone(),
                    };
                    if first_unmet(world, skill, &step, state).is_some() {
                        continue;
                    }
                    let mut next = state.clone();
                    apply(world, skill, &step, &mut next);
                    project(&mut next);
                    let text = step_rule(skill, object.as_deref().map(literal).as_deref());
                    out.push((step, text, next));
                }
            }
            out
        };
        let mut index = 0;
        while index < states.len() && index < MAX_STATES {
            let state = states[index].clone();
            let mut here = Vec::new();
            for (_, text, next) in moves(&state, None) {
                let target = match states.iter().position(|s| *s == next) {
                    Some(position) => position,
                    None if states.len() < MAX_STATES => {
                        states.push(next);
                        states.len() - 1
                    }
                    None => continue,
                };
                here.push((text, target));
            }
            // Loops over every object of a type whose body comes back to this state; not
            // when the request names its objects (it asks for those, not for all).
            let loops = if objects.is_some_and(|named| !named.is_empty()) {
                Vec::new()
            } else {
                world.loopable_kinds()
            };
            for kind in loops {
                let mut bodies: Vec<Vec<String>> = Vec::new();
                let mut stack: Vec<(BTreeSet<Fact>, Vec<String>, bool)> =
                    vec![(state.clone(), Vec::new(), false)];
                while let Some((at, body, uses_each)) = stack.pop() {
                    if !body.is_empty() && uses_each && at == state {
                        bodies.push(body.clone());
                    }
                    if body.len() == MAX_LOOP_BODY {
                        continue;
                    }
                    for (step, text, next) in moves(&at, Some(&kind)) {
                        let each = step.object.as_deref() == Some(EACH);
                        let mut longer = body.clone();
                        longer.push(text);
                        stack.push((next, longer, uses_each || each));
                    }
                }
                bodies.sort();
                bodies.dedup();
                for body in bodies {
                    let text = format!(
                        "\"{{\" ws {} ws \":\" ws {} ws \",\" ws {} ws \":\" ws {} ws \",\" ws {} ws \":\" ws \"[\" ws {} ws \"]\" ws \"}}\"",
                        literal("action"),
                        literal("for_each"),
                        literal("object"),
                        literal(&kind),
                        literal("do"),
                        body.join(" ws \",\" ws ")
                    );
                    here.push((text, index));
                }
            }
            transitions.push(here);
            index += 1;
        }
        transitions.resize(states.len().max(transitions.len()), Vec::new());
        StateMachine { transitions }
    }
}

fn step_schema(skill: &SkillInfo, objects: Option<Vec<String>>) -> Value {
    match objects {
        None => json!({
            "type": "object",
            "properties": {"action": {"const": skill.id()}},
            "required": ["action"],
            "additionalProperties": false
        }),
        Some(objects) => json!({
            "type": "object",
            "properties": {"action": {"const": skill.id()}, "object": {"enum": objects}},
            "required": ["action", "object"],
            "additionalProperties": false
        }),
    }
}

fn json_schema(world: &World) -> Value {
    let available = world.available();
    let text = json!({"type": "string", "maxLength": MAX_TEXT_CHARS});
    let steps: Vec<Value> = available
        .iter()
        .map(|skill| {
            let objects = skill
                .signature
                .params
                .first()
                .map(|(_, kind)| objects_of(world, kind));
            step_schema(skill, objects)
        })
        .collect();
    let mut items = steps.clone();
    for kind in world.loopable_kinds() {
        let mut body = steps.clone();
        for skill in &available {
            if skill.signature.params.first().map(|(_, k)| k) == Some(&kind) {
                body.push(step_schema(skill, Some(vec![EACH.to_string()])));
            }
        }
        items.push(json!({
            "type": "object",
            "properties": {
                "action": {"const": "for_each"},
                "object": {"const": kind},
                "do": {"type": "array", "items": {"anyOf": body}, "minItems": 1, "maxItems": MAX_LOOP_BODY}
            },
            "required": ["action", "object", "do"],
            "additionalProperties": false
        }));
    }
    let plan = json!({
        "type": "object",
        "properties": {
            "thinking": text,
            "plan": {"type": "array", "items": {"anyOf": items}, "minItems": 1, "maxItems": MAX_ITEMS}
        },
        "required": ["thinking", "plan"],
        "additionalProperties": false
    });
    let refusal = json!({
        "type": "object",
        "properties": {"thinking": text, "refusal": text},
        "required": ["thinking", "refusal"],
        "additionalProperties": false
    });
    if available.is_empty() {
        refusal
    } else {
        json!({"anyOf": [plan, refusal]})
    }
}

/// Most literals in a goal.
pub const MAX_GOAL_LITERALS: usize = 8;
/// Most named objects whose mention the goal grammar enforces (its states are the sets
/// of them mentioned so far, times the literals written).
pub const MAX_COVERED: usize = 5;

/// The goal list as a state machine over (objects mentioned, literals written): it
/// closes only once every object some literal can mention is mentioned. `texts[i]`
/// mentions the objects in bit set `mentions[i]`.
fn covering_rules(open: &str, texts: &[String], mentions: &[u32], named: usize) -> Vec<String> {
    let full = mentions.iter().fold(0u32, |all, m| all | m);
    let mut classes: Vec<u32> = mentions.to_vec();
    classes.sort_unstable();
    classes.dedup();
    let max = MAX_GOAL_LITERALS;
    // finishes[k][m]: with k literals written and m mentioned, the list can still close.
    let states = 1usize << named;
    let mut finishes = vec![vec![false; states]; max + 1];
    for k in (1..=max).rev() {
        for m in 0..states as u32 {
            finishes[k][m as usize] = (m & full) == full
                || (k < max && classes.iter().any(|c| finishes[k + 1][(m | c) as usize]));
        }
    }
    let mut rules = Vec::new();
    for class in &classes {
        let alternatives: Vec<String> = texts
            .iter()
            .zip(mentions)
            .filter(|(_, m)| *m == class)
            .map(|(t, _)| literal(t))
            .collect();
        rules.push(format!("facts-{class} ::= {}", alternatives.join(" | ")));
    }
    let next = |k: usize, m: u32| -> Vec<String> {
        classes
            .iter()
            .filter(|c| finishes[k][(m | **c) as usize])
            .map(|c| format!("facts-{c} after-{k}-{}", m | c))
            .collect()
    };
    rules.push(format!("goal ::= {open} ({})", next(1, 0).join(" | ")));
    for (k, can_close) in finishes.iter().enumerate().skip(1) {
        for m in 0..states as u32 {
            if !can_close[m as usize] {
                continue;
            }
            let mut alternatives = Vec::new();
            if (m & full) == full {
                alternatives.push("ws \"]\"".to_string());
            }
            if k < max {
                let more = next(k + 1, m);
                if !more.is_empty() {
                    alternatives.push(format!("ws \",\" ws ({})", more.join(" | ")));
                }
            }
            rules.push(format!("after-{k}-{m} ::= {}", alternatives.join(" | ")));
        }
    }
    rules
}

/// The goal route's constraint: `{"goal": [literal, ...]}` or `{"refusal": text}`, the
/// literals those the relaxation says some plan may reach
/// ([`crate::search::reachable_literals`]: no `on(red, red)`). For a type a skill takes
/// as a parameter, `objects` (the request's) restrict the ids; `all` (every object of the
/// type) only when the request names none, as loops in the sequence grammar.
pub fn goal_constraint(world: &World, objects: Option<&[String]>) -> Constraint {
    let predicates = crate::search::vocabulary(world);
    let loopable = world.loopable_kinds();
    let named = objects.unwrap_or_default();
    let kinds_of = |name: &str| -> Vec<Option<String>> {
        predicates
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.kinds.clone())
            .unwrap_or_default()
    };
    let reachable = crate::search::reachable_literals(world);
    let allowed = |literal: &crate::search::GoalLiteral| {
        let kinds = kinds_of(&literal.fact.0);
        kinds.len() == literal.fact.1.len()
            && literal
                .fact
                .1
                .iter()
                .zip(&kinds)
                .all(|(id, kind)| match kind {
                    Some(kind) if loopable.contains(kind) => named.contains(id),
                    _ => true,
                })
    };
    let kept: Vec<&crate::search::GoalLiteral> = reachable.iter().filter(|l| allowed(l)).collect();
    let mut texts: Vec<String> = kept.iter().map(|l| l.text()).collect();
    // Which of the named objects each literal mentions, as a bit set.
    let mentions: Vec<u32> = kept
        .iter()
        .map(|l| {
            named
                .iter()
                .enumerate()
                .filter(|(_, id)| l.fact.1.contains(id))
                .fold(0u32, |mask, (i, _)| mask | (1 << i))
        })
        .collect();
    if named.is_empty() {
        for predicate in &predicates {
            let [Some(kind)] = predicate.kinds.as_slice() else {
                continue;
            };
            if !loopable.contains(kind) {
                continue;
            }
            let ids: Vec<String> = objects_of(world, kind);
            for negated in [false, true] {
                let every = !ids.is_empty()
                    && ids.iter().all(|id| {
                        reachable.iter().any(|l| {
                            l.negated == negated
                                && l.fact == (predicate.name.clone(), vec![id.clone()])
                        })
                    });
                if every {
                    let prefix = if negated { "not " } else { "" };
                    texts.push(format!(
                        "{prefix}{}({})",
                        predicate.name,
                        crate::search::ALL
                    ));
                }
            }
        }
    }
    let mut rules = text_rules();
    if texts.is_empty() {
        rules.insert(0, "root ::= \"{\" ws refusal ws \"}\"".to_string());
    } else {
        rules.insert(0, "root ::= \"{\" ws (goal | refusal) ws \"}\"".to_string());
        let open = format!("{} ws \":\" ws \"[\" ws", literal("goal"));
        if (1..=MAX_COVERED).contains(&named.len()) {
            rules.extend(covering_rules(&open, &texts, &mentions, named.len()));
        } else {
            rules.push(format!(
                "goal ::= {open} fact (ws \",\" ws fact){{0,{}}} ws \"]\"",
                MAX_GOAL_LITERALS - 1
            ));
            let alternatives: Vec<String> = texts.iter().map(|t| literal(t)).collect();
            rules.push(format!("fact ::= {}", alternatives.join(" | ")));
        }
    }
    let refusal = json!({
        "type": "object",
        "properties": {"refusal": {"type": "string", "maxLength": MAX_TEXT_CHARS}},
        "required": ["refusal"],
        "additionalProperties": false
    });
    let json_schema = if texts.is_empty() {
        refusal
    } else {
        json!({"anyOf": [
            {
                "type": "object",
                "properties": {"goal": {"type": "array", "items": {"enum": texts}, "minItems": 1, "maxItems": MAX_GOAL_LITERALS}},
                "required": ["goal"],
                "additionalProperties": false
            },
            refusal
        ]})
    };
    Constraint {
        gbnf: rules.join("\n") + "\n",
        json_schema,
    }
}
