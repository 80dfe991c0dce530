//! The planner prompt, built from the registry and the scene as in the paper's
//! Appendix B: the actions with their descriptions, the objects in the scene, each
//! action's parameter, few-shot examples, and the answer format.

use drom_core::plan::{EACH, PlanItem};
use drom_core::skill::PlannerExample;

use crate::world::World;

/// Requests no skill can serve, shown as refusal examples next to the skills' own.
const REFUSAL_EXAMPLES: &[(&str, &str, &str)] = &[
    (
        "Bake me a chocolate cake",
        "no action of mine bakes or uses an oven",
        "I cannot bake; none of my actions does that",
    ),
    (
        "What will the weather be tomorrow?",
        "this is a question, not a manipulation task",
        "I only manipulate objects on the table",
    ),
];

/// A few-shot example as shown in the prompt.
#[derive(Debug, Clone, PartialEq)]
pub struct Example {
    /// The request.
    pub query: String,
    /// The expected JSON answer, one line.
    pub answer: String,
    /// The object ids its plan names, in the order its query names them (those it does
    /// not name last, in order of first use).
    pub objects: Vec<String>,
}

impl Example {
    /// The example retold with the request's objects: when the request names as many
    /// objects as the example's plan uses, each example object is replaced by the
    /// request's in the same order ("green on yellow" shown as "red on blue"), so that a
    /// small model sees its case worked through. Otherwise unchanged.
    pub fn retold_for(&self, named: &[String]) -> Example {
        if self.objects.is_empty() || self.objects.len() != named.len() {
            return self.clone();
        }
        let swap = |text: &str| {
            let mut out = String::new();
            let mut word = String::new();
            let flush = |word: &mut String, out: &mut String| {
                let replaced = self
                    .objects
                    .iter()
                    .position(|o| o.eq_ignore_ascii_case(word))
                    .map(|i| named[i].clone());
                out.push_str(replaced.as_deref().unwrap_or(word));
                word.clear();
            };
            for c in text.chars() {
                if c.is_alphanumeric() || c == '_' {
                    word.push(c);
                } else {
                    flush(&mut word, &mut out);
                    out.push(c);
                }
            }
            flush(&mut word, &mut out);
            out
        };
        Example {
            query: swap(&self.query),
            answer: swap(&self.answer),
            objects: named.to_vec(),
        }
    }
}

/// Every example usable in `world`: the skills' planner examples whose actions are all
/// available, then the built-in refusals.
pub fn examples(world: &World) -> Vec<Example> {
    let available: Vec<&str> = world.available().iter().map(|s| s.id()).collect();
    let mut out = Vec::new();
    for skill in &world.skills {
        for example in &skill.examples {
            let usable = example.plan.iter().all(|item| match item {
                PlanItem::Step(step) => available.contains(&step.action.as_str()),
                PlanItem::ForEach { body, .. } => {
                    body.iter().all(|s| available.contains(&s.action.as_str()))
                }
            });
            if usable && !out.iter().any(|e: &Example| e.query == example.query) {
                let mut objects: Vec<String> = Vec::new();
                for item in &example.plan {
                    let steps = match item {
                        PlanItem::Step(step) => std::slice::from_ref(step),
                        PlanItem::ForEach { body, .. } => body.as_slice(),
                    };
                    for object in steps.iter().filter_map(|s| s.object.as_ref()) {
                        if object != EACH && !objects.contains(object) {
                            objects.push(object.clone());
                        }
                    }
                }
                // In the order the query names them, as a request's are read: "yellow at
                // the bottom, then red" maps onto the request's objects by position.
                let words: Vec<String> = example
                    .query
                    .to_lowercase()
                    .split(|c: char| !c.is_alphanumeric() && c != '_')
                    .map(str::to_string)
                    .collect();
                objects.sort_by_key(|id| {
                    words
                        .iter()
                        .position(|w| w == &id.to_lowercase())
                        .unwrap_or(usize::MAX)
                });
                out.push(Example {
                    query: example.query.clone(),
                    answer: answer_json(example),
                    objects,
                });
            }
        }
    }
    for (query, thinking, refusal) in REFUSAL_EXAMPLES {
        out.push(Example {
            query: query.to_string(),
            answer: serde_json::json!({"thinking": thinking, "refusal": refusal}).to_string(),
            objects: Vec::new(),
        });
    }
    out
}

fn answer_json(example: &PlannerExample) -> String {
    let thinking = example.thinking.clone().unwrap_or_default();
    let plan = serde_json::to_string(&example.plan).unwrap_or_default();
    let thinking = serde_json::to_string(&thinking).unwrap_or_default();
    // Key order as the grammar wants it: thinking first.
    format!("{{\"thinking\": {thinking}, \"plan\": {plan}}}")
        .replace("\",\"", "\", \"")
        .replace("\":\"", "\": \"")
        .replace("\":[", "\": [")
        .replace("},{", "}, {")
}

/// System and user messages for one request; `examples` in the order to show them.
pub fn messages(world: &World, examples: &[Example], request: &str) -> Vec<(String, String)> {
    let available = world.available();
    let mut system = String::new();
    system.push_str(
        "You are a Franka Emika robotic arm. Your task is to find the task plan, a sequence of actions, that answers the request of the person working with you.\n\n",
    );
    system.push_str("These are your possible actions:\n");
    for skill in &available {
        system.push_str(&format!(
            "\"{}\": {}\n",
            skill.id(),
            skill.signature.description
        ));
    }
    system.push_str("\nThese are the objects in the scene:\n");
    for object in &world.scene.objects {
        system.push_str(&format!("\"{}\" ({})\n", object.id, object.kind));
    }
    system.push_str("\nSome actions take one parameter:\n");
    for skill in &available {
        match skill.signature.params.first() {
            None => system.push_str(&format!("\"{}\": no parameter\n", skill.id())),
            Some((slot, kind)) => {
                let ids: Vec<String> = world
                    .scene
                    .of_kind(kind)
                    .map(|o| format!("\"{}\"", o.id))
                    .collect();
                system.push_str(&format!(
                    "\"{}\": one parameter, its {slot}: a {kind}, one of {}\n",
                    skill.id(),
                    ids.join(", ")
                ));
            }
        }
    }
    let kinds = world.loopable_kinds();
    if !kinds.is_empty() {
        system.push_str(&format!(
            "\"for_each\": do steps for every {} in the scene, written {{\"action\": \"for_each\", \"object\": \"{}\", \"do\": [...]}} with \"object\": \"{EACH}\" inside\n",
            kinds.join(" or every "),
            kinds[0]
        ));
    }
    system.push_str(
        "\nA request that none of your actions, alone or in sequence, can do is refused: answer {\"thinking\": \"...\", \"refusal\": \"why\"}.\nAnswer with one JSON object and nothing else: first a short \"thinking\", then the \"plan\".",
    );
    let mut user = String::from("These are a few examples:\n\n");
    for example in examples {
        user.push_str(&format!("Query: {}\n{}\n\n", example.query, example.answer));
    }
    user.push_str(&format!("Query: {request}\n"));
    vec![("system".to_string(), system), ("user".to_string(), user)]
}

/// Every example usable in `world` for the goal route: each skill example whose plan
/// runs here, answered with the smallest goal that makes the search reproduce its plan
/// ([`crate::search::goal_of_plan`]), then the built-in refusals.
pub fn goal_examples(world: &World) -> Vec<Example> {
    let mut out: Vec<Example> = Vec::new();
    for example in examples(world) {
        if example.answer.contains("\"refusal\"") {
            let refusal = serde_json::from_str::<serde_json::Value>(&example.answer)
                .ok()
                .and_then(|v| v["refusal"].as_str().map(str::to_string))
                .unwrap_or_default();
            out.push(Example {
                answer: serde_json::json!({ "refusal": refusal }).to_string(),
                ..example
            });
            continue;
        }
        let Some(plan) = world
            .skills
            .iter()
            .flat_map(|s| &s.examples)
            .find(|e| e.query == example.query)
        else {
            continue;
        };
        // The example's own objects, where this scene lacks them: its goal is read in a
        // world that has them, as the sequence route shows its plan as written.
        let own = with_objects(world, &plan.plan);
        let Ok(steps) = own.validate(&plan.plan) else {
            continue;
        };
        let Some(goal) = crate::search::goal_of_plan(&own, &steps) else {
            continue;
        };
        let literals = crate::search::compress(&own, &goal);
        out.push(Example {
            answer: goal_answer(&literals),
            ..example
        });
    }
    out
}

/// `world` with a stand-in for each object `items` name that its scene lacks: a copy of
/// an object of the type the call's parameter takes, under the named id.
fn with_objects(world: &World, items: &[PlanItem]) -> World {
    let mut out = world.clone();
    for item in items {
        let steps = match item {
            PlanItem::Step(step) => std::slice::from_ref(step),
            PlanItem::ForEach { body, .. } => body.as_slice(),
        };
        for step in steps {
            let Some(id) = step.object.as_deref().filter(|id| *id != EACH) else {
                continue;
            };
            if out.scene.find(id).is_some() {
                continue;
            }
            let kind = world
                .skill(&step.action)
                .and_then(|s| s.signature.params.first())
                .map(|(_, kind)| kind.clone());
            let Some(template) = kind.and_then(|k| out.scene.of_kind(&k).next().cloned()) else {
                continue;
            };
            let mut stand_in = template;
            stand_in.id = drom_core::ObjectId(id.to_string());
            out.scene.objects.push(stand_in);
        }
    }
    out
}

fn goal_answer(literals: &[String]) -> String {
    let quoted: Vec<String> = literals
        .iter()
        .map(|l| serde_json::to_string(l).unwrap_or_default())
        .collect();
    format!("{{\"goal\": [{}]}}", quoted.join(", "))
}

/// System and user messages for the goal route: the facts the skills change, the
/// objects, the examples, the request.
pub fn goal_messages(world: &World, examples: &[Example], request: &str) -> Vec<(String, String)> {
    let describe = |id: &str| {
        world
            .skill(id)
            .map(|s| s.signature.description.clone())
            .unwrap_or_default()
    };
    let mut system = String::from(
        "You are a robotic arm. For the request of the person working with you, write the goal: the facts that must be true when it is done. A planner finds the actions.\n\nThese are the facts, with the actions that change them:\n",
    );
    for predicate in crate::search::vocabulary(world) {
        let mut line = format!("{}:", predicate.signature());
        for id in &predicate.made_by {
            line.push_str(&format!(" made true by {id} ({})", describe(id)));
        }
        if !predicate.unmade_by.is_empty() {
            line.push_str(&format!(
                " made false by {}",
                predicate.unmade_by.join(", ")
            ));
        }
        system.push_str(&line);
        system.push('\n');
    }
    system.push_str("\nThese are the objects in the scene:\n");
    for object in &world.scene.objects {
        system.push_str(&format!("\"{}\" ({})\n", object.id, object.kind));
    }
    system.push_str(&format!(
        "\nWrite \"not fact\" for a fact that must be false at the end, and \"{}\" for every object of a type, as in in_drawer({}).\nA request that no goal over these facts says (a question, an object the scene does not have, something these actions cannot do) is refused: answer {{\"refusal\": \"why\"}}.\nAnswer with one JSON object and nothing else: {{\"goal\": [...]}} or {{\"refusal\": \"...\"}}.",
        crate::search::ALL,
        crate::search::ALL
    ));
    let mut user = String::from("These are a few examples:\n\n");
    for example in examples {
        user.push_str(&format!("Query: {}\n{}\n\n", example.query, example.answer));
    }
    user.push_str(&format!("Query: {request}\n"));
    vec![("system".to_string(), system), ("user".to_string(), user)]
}
