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
    /// The object ids its plan names, in order of first use.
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
