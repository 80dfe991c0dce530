//! The rules that send a request the router gave one skill to the planner instead, and
//! [`classify`]: ground, route, apply them, extract the arguments.
//!
//! Conformal prediction sees only how near a request is to each skill's examples. These
//! rules see what nearness cannot: an object the scene lacks, a question rather than a
//! request, a request for several calls, an action the skill's examples never name.
//! Each is derived from the skills' own files (utterances, descriptions, object slots,
//! `requires`) and the scene's object ids; each can be turned off ([`Guard`]) and is
//! kept because it measurably helps on requests written blind to the skills' files
//! (README, "Routing on requests the project never saw").

use std::collections::{BTreeMap, BTreeSet};

use drom_core::SceneObject;
use drom_core::skill::{Skill, SkillSet, SlotRole};

use crate::ground::ground;
use crate::{Argument, Decision, Encoder, LanguageError, PlannerReason, Router, Routing};

/// A routed request with the arguments of the skill it routes to.
#[derive(Debug, Clone)]
pub struct Classified {
    /// The router's result; its decision already says when a rule deferred it.
    pub routing: Routing,
    /// Why a rule sent a request the router gave one skill to the planner, if one did.
    pub deferred_because: Option<String>,
    /// The routed skill's parameters, by slot name (empty for the planner).
    pub args: BTreeMap<String, Argument>,
    /// The request as routed: another spelling of an object's id written as the id.
    pub text: String,
    /// A set of several was narrowed to its one member that can run in the world (set by
    /// the caller that knows the world; [`classify`] does not).
    pub resolved_by_world: bool,
}

/// One of the rules [`Guards::defer`] applies, by name, so that a study can turn it off
/// (`drom eval language --without-guard NAME`) and measure what it is worth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Guard {
    /// The request opens as a question.
    Question,
    /// Sequencing words, more objects than the skill takes, a kind it does not act on.
    SeveralCalls,
    /// Clauses that route to different skills.
    Clauses,
    /// An opening word the skill's examples never use.
    UnfamiliarOpening,
    /// An object of an argument's kind the scene does not have ([`ground`]); also reads
    /// another spelling of an id as the id.
    NoSuchObject,
}

impl Guard {
    /// Every rule, in the order [`Guards::defer`] applies them.
    pub const ALL: [Guard; 5] = [
        Guard::NoSuchObject,
        Guard::Question,
        Guard::SeveralCalls,
        Guard::Clauses,
        Guard::UnfamiliarOpening,
    ];

    /// The rule's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Guard::Question => "question",
            Guard::SeveralCalls => "several_calls",
            Guard::Clauses => "clauses",
            Guard::UnfamiliarOpening => "unfamiliar_opening",
            Guard::NoSuchObject => "no_such_object",
        }
    }
}

impl std::str::FromStr for Guard {
    type Err = String;

    fn from_str(text: &str) -> Result<Guard, String> {
        Guard::ALL
            .into_iter()
            .find(|g| g.name() == text.trim())
            .ok_or_else(|| {
                let names: Vec<&str> = Guard::ALL.iter().map(|g| g.name()).collect();
                format!("`{text}` is not a guard (one of: {})", names.join(", "))
            })
    }
}

/// What the rules need of each skill, computed once per set of skills.
#[derive(Debug, Clone, Default)]
pub struct Guards {
    /// Every form of every word of each skill's description and utterances, by skill id.
    forms: BTreeMap<String, BTreeSet<String>>,
    /// Rules turned off (none by default).
    pub disabled: BTreeSet<Guard>,
}

impl Guards {
    /// The rules' per-skill word forms for `skills`.
    pub fn new(skills: &[Skill]) -> Guards {
        Guards {
            forms: skills
                .iter()
                .map(|skill| (skill.spec.id.0.clone(), skill_forms(skill)))
                .collect(),
            disabled: BTreeSet::new(),
        }
    }

    fn on(&self, guard: Guard) -> bool {
        !self.disabled.contains(&guard)
    }

    /// Why a request the router sent to `skill` goes to the planner instead, if it does:
    /// the first of these that holds. A request asking for several calls is said to be
    /// compound before its opening is judged (a multi-step request often opens with
    /// another skill's verb).
    pub fn defer(
        &self,
        skill: &str,
        skills: &SkillSet,
        encoder: &Encoder,
        router: &Router,
        objects: &[SceneObject],
        text: &str,
    ) -> Result<Option<(PlannerReason, String)>, LanguageError> {
        if self.on(Guard::Question)
            && let Some(why) = asks_rather_than_requests(text)
        {
            return Ok(Some((PlannerReason::NotARequest, why)));
        }
        let Some(skill) = skills.get(skill) else {
            return Ok(None);
        };
        if self.on(Guard::SeveralCalls)
            && let Some(why) = beyond_one_call(text, skill, skills, objects)
        {
            return Ok(Some((PlannerReason::Compound, why)));
        }
        if self.on(Guard::Clauses)
            && let Some(why) = clauses_ask_for_several(encoder, router, text)?
        {
            return Ok(Some((PlannerReason::Compound, why)));
        }
        if !self.on(Guard::UnfamiliarOpening) {
            return Ok(None);
        }
        let id = &skill.spec.id.0;
        let empty = BTreeSet::new();
        let forms = self.forms.get(id).unwrap_or(&empty);
        // An argument's name ("red one, lift it") is passed over; an object found by type
        // ("the drawer's still open") is the skill's own wording.
        let kinds = argument_kinds(skills);
        let arguments: Vec<String> = objects
            .iter()
            .filter(|o| kinds.contains(&o.kind.as_str()))
            .map(|o| o.id.0.clone())
            .collect();
        Ok(unfamiliar_opening(text, id, forms, &arguments)
            .map(|why| (PlannerReason::UnfamiliarAction, why)))
    }
}

/// Grounds the words of `text` that qualify an argument's noun in the scene's `objects`
/// ([`ground`]: another spelling of an id is read as the id, an object the scene lacks
/// defers with [`PlannerReason::NoSuchObject`]), routes it, applies the [`Guards`], and
/// extracts the routed skill's arguments from the `objects` of each parameter's kind (a
/// parameter called `target` is where the held object goes: "on the blue one").
pub fn classify(
    skills: &SkillSet,
    guards: &Guards,
    encoder: &Encoder,
    router: &Router,
    objects: &[SceneObject],
    text: &str,
) -> Result<Classified, LanguageError> {
    let grounded = match guards.on(Guard::NoSuchObject) {
        true => ground(skills, encoder, objects, text)?,
        false => Default::default(),
    };
    let text = &grounded.respelled(text);
    let embedding = crate::embed_requests(encoder, &[text])?
        .into_iter()
        .next()
        .ok_or_else(|| LanguageError::Tokenizer("no embedding for the request".to_string()))?;
    let mut routing = router.route(&embedding);
    let mut deferred_because = None;
    if let Some(missing) = grounded.missing {
        tracing::debug!(%missing, request = text, "the request names no object of the scene");
        routing.decision = Decision::Planner {
            reason: PlannerReason::NoSuchObject,
        };
        deferred_because = Some(missing.to_string());
    } else if let Decision::Skill { skill } = &routing.decision
        && let Some((reason, why)) = guards.defer(skill, skills, encoder, router, objects, text)?
    {
        tracing::debug!(
            skill,
            why,
            request = text,
            "one skill fits, but the request goes to the planner"
        );
        routing.decision = Decision::Planner { reason };
        deferred_because = Some(why);
    }
    let args = match &routing.decision {
        Decision::Skill { skill } => skills
            .get(skill)
            .map(|skill| arguments(skill, objects, text))
            .unwrap_or_default(),
        Decision::Planner { .. } => BTreeMap::new(),
    };
    Ok(Classified {
        routing,
        deferred_because,
        args,
        text: text.clone(),
        resolved_by_world: false,
    })
}

/// `skill`'s parameters as `text` names them among the `objects` of each parameter's
/// kind (a parameter called `target` is where the held object goes: "on the blue one").
pub fn arguments(skill: &Skill, objects: &[SceneObject], text: &str) -> BTreeMap<String, Argument> {
    skill
        .spec
        .objects
        .iter()
        .filter(|o| o.role == SlotRole::Parameter)
        .map(|slot| {
            let of_kind: Vec<String> = objects
                .iter()
                .filter(|o| o.kind == slot.kind)
                .map(|o| o.id.0.clone())
                .collect();
            (
                slot.name.clone(),
                crate::extract_argument(text, &of_kind, slot.name == "target"),
            )
        })
        .collect()
}

/// Words that open a question about the world; "could you …?" and "would you …?" ask
/// for an action and are not among them.
const QUESTION_OPENERS: [&str; 22] = [
    "is", "are", "was", "were", "am", "did", "does", "has", "have", "had", "where", "what", "why",
    "when", "who", "whose", "which", "how", "isn't", "aren't", "didn't", "doesn't",
];

/// Openings of a question that asks for an action all the same.
const REQUESTING_QUESTIONS: [&str; 6] = [
    "how about",
    "what about",
    "why don't you",
    "why not",
    "is it possible",
    "is there a way",
];

/// Why `text` asks about the world instead of for an action, if it does: it opens as a
/// question ("is the drawer open?", "where is the battery?"). A robot must not move on
/// a question even when its words are near a skill's.
pub fn asks_rather_than_requests(text: &str) -> Option<String> {
    let lower = text.trim().to_lowercase();
    let first = lower
        .split(|c: char| c.is_whitespace() || c == ',')
        .find(|w| !w.is_empty())?;
    let requesting = REQUESTING_QUESTIONS
        .iter()
        .any(|opening| lower.starts_with(opening));
    (QUESTION_OPENERS.contains(&first) && !requesting)
        .then(|| format!("it opens as a question (`{first}`)"))
}

/// Words that can open a request without naming its action: pronouns, articles,
/// adverbs of manner, particles that say where ("on the blue one"), and verbs that ask
/// or that only carry another word's action ("I'd like the cup lifted", "give the
/// drawer a pull", "make sure the drawer ends up closed").
#[rustfmt::skip]
const NOT_THE_ACTION: [&str; 48] = [
    "i", "d", "m", "ll", "ve", "re", "s", "you", "we", "it", "they", "us", "let", "the",
    "a", "an", "this", "that", "my", "your", "its", "so", "also", "again", "first",
    "quickly", "carefully", "gently", "like", "want", "need", "give", "make", "sure", "be",
    "get", "go", "do", "on", "up", "in", "into", "over", "down", "out", "off", "back",
    "there",
];

/// A word and its likely stems (-s, -es, -ed, -d, -ing off, a final e off or on, a
/// doubled consonant single), so that "pressing", "presses" and "press" meet.
fn word_forms(word: &str) -> Vec<String> {
    let mut forms = vec![word.to_owned()];
    if let Some(stem) = word.strip_suffix('e') {
        forms.push(stem.to_owned());
    }
    for suffix in ["ing", "ed", "es", "s", "d"] {
        if let Some(stem) = word.strip_suffix(suffix)
            && stem.chars().count() >= 3
        {
            forms.push(stem.to_owned());
            forms.push(format!("{stem}e"));
            let chars: Vec<char> = stem.chars().collect();
            if chars.len() >= 2 && chars[chars.len() - 1] == chars[chars.len() - 2] {
                forms.push(chars[..chars.len() - 1].iter().collect());
            }
        }
    }
    forms
}

/// Why `text` may not ask for `skill`'s action, if it may not: the first word of its
/// routing text that is not in [`NOT_THE_ACTION`] nor one of the `arguments` it names
/// appears in none of the skill's utterances or its description, in any of its forms
/// ([`word_forms`]; the skill's own `forms` are computed once, by [`Guards::new`]).
/// Similarity weighs the object phrase over the verb, so "crush the red cube" lands near
/// `pick_cube`; that the skill's examples never open so is the sign its action is
/// another's.
fn unfamiliar_opening(
    text: &str,
    skill: &str,
    forms: &BTreeSet<String>,
    arguments: &[String],
) -> Option<String> {
    let core = crate::routing_text(text);
    let opening = crate::words(&core).find(|w| {
        !NOT_THE_ACTION.contains(&w.as_str())
            && !arguments.iter().any(|o| o.eq_ignore_ascii_case(w))
    })?;
    let known = word_forms(&opening).iter().any(|f| forms.contains(f));
    (!known).then(|| format!("it opens with `{opening}`, which none of `{skill}`'s examples use"))
}

/// The kinds of object some skill takes as a parameter (`cube`): what a call is given,
/// where every other object is found by type.
fn argument_kinds(skills: &SkillSet) -> Vec<&str> {
    skills
        .skills
        .iter()
        .flat_map(|skill| skill.spec.parameters())
        .map(|slot| slot.kind.as_str())
        .collect()
}

/// Every form ([`word_forms`]) of every word of `skill`'s description and utterances.
fn skill_forms(skill: &Skill) -> BTreeSet<String> {
    std::iter::once(&skill.spec.description)
        .chain(&skill.utterances)
        .flat_map(|line| crate::words(line))
        .flat_map(|w| word_forms(&w))
        .collect()
}

/// Words and marks that join the clauses of a request.
const CLAUSE_JOINERS: [&str; 4] = ["and", "then", "after", "afterwards"];

/// The clauses of `text`, split at semicolons and joining words; one clause when
/// nothing joins. Commas are left alone: they more often set off a remark ("the
/// drawer's still open, shut it") than a second action.
fn clauses(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for part in text.split(';') {
        let mut clause: Vec<&str> = Vec::new();
        for word in part.split_whitespace() {
            let bare = word
                .trim_matches(|c: char| !c.is_alphanumeric())
                .to_lowercase();
            if CLAUSE_JOINERS.contains(&bare.as_str()) {
                if !clause.is_empty() {
                    out.push(clause.join(" "));
                }
                clause.clear();
            } else {
                clause.push(word);
            }
        }
        if !clause.is_empty() {
            out.push(clause.join(" "));
        }
    }
    out
}

/// Why the clauses of `text` ask for different skills, if they do: two clauses that
/// each route to one skill, and not the same one ("pick up the cup and pour it into
/// the bowl"). A clause that routes nowhere ("… and release it") says nothing.
fn clauses_ask_for_several(
    encoder: &Encoder,
    router: &Router,
    text: &str,
) -> Result<Option<String>, LanguageError> {
    let clauses = clauses(text);
    if clauses.len() < 2 {
        return Ok(None);
    }
    let texts: Vec<&str> = clauses.iter().map(String::as_str).collect();
    let mut routed: Vec<(&str, String)> = Vec::new();
    for (clause, embedding) in texts.iter().zip(crate::embed_requests(encoder, &texts)?) {
        if let Decision::Skill { skill } = router.route(&embedding).decision
            && !routed.iter().any(|(_, s)| *s == skill)
        {
            routed.push((clause, skill));
        }
    }
    Ok((routed.len() >= 2).then(|| {
        routed
            .iter()
            .map(|(clause, skill)| format!("\"{clause}\" asks for `{skill}`"))
            .collect::<Vec<_>>()
            .join(", ")
    }))
}

/// Words that order actions: a request that uses one asks for several calls.
const SEQUENCING_WORDS: [&str; 6] = ["then", "after", "afterwards", "before", "finally", "next"];

/// Why `text` asks for more than one call of `skill`, if it does: it sequences actions
/// ("… then close it"), names more of the scene's objects than the skill takes as
/// parameters (only objects of a kind some skill takes as a parameter count: the
/// drawer, the battery or the dock are found by type, never passed; a skill
/// that starts holding something is not told which: naming the held object too, as in
/// "stack the red cube on the blue one", asks for it to be picked first), or names a kind
/// of object the skill neither acts on nor speaks of in its examples ("… in the
/// drawer" for pick_cube). Conformal
/// prediction sees only how near the request is to each skill's examples, and a
/// two-step request is near the examples of its main step.
fn beyond_one_call(
    text: &str,
    skill: &Skill,
    skills: &SkillSet,
    objects: &[SceneObject],
) -> Option<String> {
    let words: Vec<String> = text
        .split(|c: char| !c.is_alphanumeric() && c != '_')
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect();
    let mentions = |name: &str| {
        let name = name.to_lowercase();
        words
            .iter()
            .any(|w| *w == name || w.strip_suffix('s') == Some(name.as_str()))
    };
    if let Some(word) = words
        .iter()
        .find(|w| SEQUENCING_WORDS.contains(&w.as_str()))
    {
        // "next to the red cube" places; it does not sequence.
        let placing = word == "next"
            && words
                .windows(2)
                .any(|pair| pair[0] == "next" && pair[1] == "to");
        if !placing {
            return Some(format!("`{word}` orders several actions"));
        }
    }
    // `holding(_)`, `holding_battery`: the skill acts on what is in the hand.
    let holds = skill
        .spec
        .requires
        .iter()
        .any(|literal| literal.predicate.starts_with("holding") && !literal.negated);
    let parameters = skill
        .spec
        .objects
        .iter()
        .filter(|slot| slot.role == SlotRole::Parameter)
        .count();
    // Only objects a call can be given count: those of a kind some skill takes as a
    // parameter. The others (the drawer, the battery, the dock) are found by type.
    let arguments = argument_kinds(skills);
    // "the yellow button": an id before the name of a kind that is never an argument
    // qualifies that object and names none of its own.
    let fixtures: BTreeSet<&str> = skills
        .skills
        .iter()
        .flat_map(|other| other.spec.objects.iter().map(|slot| slot.kind.as_str()))
        .filter(|kind| !arguments.contains(kind))
        .flat_map(|kind| [kind, kind.rsplit('_').next().unwrap_or(kind)])
        .collect();
    let names = |id: &str| {
        let id = id.to_lowercase();
        words.iter().enumerate().any(|(i, w)| {
            (*w == id || w.strip_suffix('s') == Some(id.as_str()))
                && !words
                    .get(i + 1)
                    .is_some_and(|next| fixtures.contains(next.as_str()))
        })
    };
    let named: Vec<&SceneObject> = objects
        .iter()
        .filter(|o| names(&o.id.0) && arguments.contains(&o.kind.as_str()))
        .collect();
    if named.len() > parameters {
        return Some(format!(
            "it names {} objects and `{}` takes {parameters}",
            named.len(),
            skill.spec.id
        ));
    }
    if !holds {
        // A kind the skill's own examples speak of is its own ("stir the container").
        let spoken = |kind: &str| {
            std::iter::once(&skill.spec.description)
                .chain(&skill.utterances)
                .any(|example| example.to_lowercase().contains(kind))
        };
        let own: Vec<&str> = skill
            .spec
            .objects
            .iter()
            .map(|slot| slot.kind.as_str())
            .collect();
        let foreign = skills
            .skills
            .iter()
            .flat_map(|other| other.spec.objects.iter().map(|slot| slot.kind.as_str()))
            .filter(|kind| !own.contains(kind) && !spoken(kind))
            .find(|kind| mentions(kind));
        if let Some(kind) = foreign {
            return Some(format!("`{}` does not act on a {kind}", skill.spec.id));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn skills() -> SkillSet {
        let root = std::path::Path::new(
            &*std::env::var("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
        )
        .join("../..");
        let robots = drom_core::robot::load_robots(&root.join("robots"));
        drom_core::skill::load_skills(&root.join("skills"), &robots)
    }

    fn cubes() -> Vec<String> {
        ["red", "blue", "green", "black", "purple", "gray", "yellow"]
            .map(String::from)
            .to_vec()
    }

    fn scene_objects(kinds: &[(&str, &str)]) -> Vec<SceneObject> {
        kinds
            .iter()
            .map(|(id, kind)| SceneObject {
                id: drom_core::ObjectId(id.to_string()),
                kind: kind.to_string(),
                pose: drom_core::ObjectPose {
                    position: [0.0; 3],
                    yaw_rad: 0.0,
                },
            })
            .collect()
    }

    fn beyond(text: &str, skill: &str) -> Option<String> {
        let skills = skills();
        let mut objects: Vec<(&str, &str)> = vec![
            ("drawer", "drawer"),
            ("battery", "battery"),
            ("dock", "battery_dock"),
        ];
        let cubes = cubes();
        objects.extend(cubes.iter().map(|c| (c.as_str(), "cube")));
        beyond_one_call(
            text,
            skills.get(skill).unwrap(),
            &skills,
            &scene_objects(&objects),
        )
    }

    #[test]
    fn requests_for_several_calls_are_told_from_single_ones() {
        let several = [
            (
                "put the green cube inside the drawer, then close it",
                "place_in_drawer",
                "`then`",
            ),
            (
                "stash the blue block away in the drawer and shut it",
                "pick_cube",
                "drawer",
            ),
            ("put a cube away in the drawer", "pick_cube", "a drawer"),
            (
                "clear the table of the green, yellow and purple cubes",
                "pick_cube",
                "3 objects",
            ),
            (
                "press the button and then slide the nut",
                "button",
                "`then`",
            ),
            // Naming the cube to be held asks for it to be picked first.
            (
                "put the red cube on the blue cube",
                "stack_cube",
                "2 objects",
            ),
        ];
        for (text, skill, why) in several {
            let found = beyond(text, skill);
            assert!(
                found.as_deref().is_some_and(|w| w.contains(why)),
                "{text}: {found:?}"
            );
        }
        let single = [
            ("pick up the green block", "pick_cube"),
            ("stack it on the blue block", "stack_cube"),
            (
                "place the cube next to the drawer handle",
                "place_in_drawer",
            ),
            ("could you put the bottle at the target?", "place_bottle"),
            ("stir the container contents", "stir"),
            // Objects found by type are not arguments: naming them asks for nothing more.
            ("pick up the battery", "pick_battery"),
            ("now put the battery back onto the dock", "place_battery"),
            // An id before another kind's name qualifies that object.
            ("press the yellow button", "button"),
        ];
        for (text, skill) in single {
            assert_eq!(beyond(text, skill), None, "{text}");
        }
    }

    #[test]
    fn a_request_opening_with_a_word_foreign_to_its_skill_is_not_the_skills() {
        let skills = skills();
        let objects = cubes();
        let opening = |text: &str, skill: &str| {
            unfamiliar_opening(
                text,
                skill,
                &skill_forms(skills.get(skill).unwrap()),
                &objects,
            )
        };
        let foreign = opening("Could you crush the red cube?", "pick_cube");
        assert!(
            foreign.as_deref().is_some_and(|w| w.contains("`crush`")),
            "{foreign:?}"
        );
        for familiar in [
            "pick up the red cube",
            "please, picking up the blue cube is next",
            "I'd like the green cube lifted",
            "red one, lift it",
            "",
        ] {
            assert_eq!(opening(familiar, "pick_cube"), None, "{familiar}");
        }
        assert_eq!(opening("Pressing the button", "button"), None);
        // The drawer is close_drawer's own object, not an argument to pass over.
        assert_eq!(
            opening("the drawer's still open, shut it", "close_drawer"),
            None
        );
    }

    #[test]
    fn word_forms_meet_across_inflections() {
        let meet = |a: &str, b: &str| word_forms(a).iter().any(|f| word_forms(b).contains(f));
        for (a, b) in [
            ("pressing", "press"),
            ("presses", "press"),
            ("placing", "place"),
            ("dropped", "drop"),
            ("lifted", "lift"),
        ] {
            assert!(meet(a, b), "{a} / {b}");
        }
        assert!(!meet("crush", "pick"));
    }

    #[test]
    fn questions_about_the_world_are_told_from_requests_for_actions() {
        for question in [
            "is the drawer open?",
            "Where is the battery?",
            "did you already press the button?",
            "how heavy is that box, roughly?",
        ] {
            assert!(asks_rather_than_requests(question).is_some(), "{question}");
        }
        for request in [
            "could you open the drawer?",
            "would you press the button",
            "how about closing the drawer?",
            "is it possible to lift the red cube?",
            "why don't you stir the bowl",
            "open the drawer",
            "",
        ] {
            assert_eq!(asks_rather_than_requests(request), None, "{request}");
        }
    }

    #[test]
    fn requests_split_into_clauses_at_joining_words() {
        assert_eq!(
            clauses("open the drawer; put the cube in and then close it"),
            ["open the drawer", "put the cube in", "close it"]
        );
        assert_eq!(
            clauses("the drawer's open, shut it"),
            ["the drawer's open, shut it"]
        );
        assert_eq!(clauses("press the button"), ["press the button"]);
        assert_eq!(clauses("lift it, and, then stop"), ["lift it,", "stop"]);
    }
}
