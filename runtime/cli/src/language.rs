//! `drom classify` and `drom eval language`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, anyhow};
use drom_core::skill::{Skill, SkillSet, SlotRole};
use drom_dataset::drom_home;
use drom_language::{
    Argument, ConformalOptions, Decision, Encoder, PlannerReason, Router, Routing,
    default_model_dir, extract_argument, router_for,
};
use serde_json::json;

use crate::Cli;
use crate::load::{load, print_errors};

/// The cubes of the paper's Franka prompt: the objects a request may name until
/// perception reports a real scene.
const DEFAULT_OBJECTS: &str = "red,blue,green,black,purple,gray,yellow";

#[derive(clap::Args, Clone)]
pub struct RouterArgs {
    /// Miscoverage level α of the conformal thresholds.
    #[arg(long, default_value_t = 0.1)]
    alpha: f64,
    /// Seed of the calibration split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Calibrate leave-one-out over all utterances instead of a held-back split.
    #[arg(long)]
    leave_one_out: bool,
    /// Number of k-means clusters of skills (default: round(sqrt(skills))).
    #[arg(long)]
    clusters: Option<usize>,
    /// Share of each skill's utterances held back for calibration.
    #[arg(long, default_value_t = 0.4)]
    calibration_fraction: f64,
    /// Softmax temperature of the relative score that resolves a set of several skills.
    #[arg(long, default_value_t = 0.4, value_parser = parse_temperature)]
    temperature: f64,
    /// Send every set of several skills to the planner instead of resolving it by the
    /// relative score (the paper's rule).
    #[arg(long)]
    no_resolve: bool,
    /// Object ids in the scene that a request may name (comma-separated cubes).
    #[arg(long, default_value = DEFAULT_OBJECTS, value_delimiter = ',')]
    pub(crate) objects: Vec<String>,
}

#[derive(clap::Args)]
pub struct ClassifyArgs {
    /// The request, in plain words.
    request: String,
    #[command(flatten)]
    router: RouterArgs,
    /// How many scores to show.
    #[arg(long, default_value_t = 5)]
    top: usize,
}

#[derive(clap::Args)]
pub struct EvalLanguageArgs {
    /// JSONL: {"text", "skill", "args"} | {"text", "plans"} | {"text", "ood": true}.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    router: RouterArgs,
    /// Confusion-matrix heat map (default: `$DROM_HOME/eval/language_confusion.png`).
    #[arg(long)]
    png: Option<PathBuf>,
}

/// A softmax temperature: a finite number above zero.
fn parse_temperature(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 => Ok(t),
        _ => Err(format!(
            "`{text}` is not a temperature (a number above 0, e.g. 0.4)"
        )),
    }
}

impl RouterArgs {
    pub(crate) fn options(&self) -> ConformalOptions {
        ConformalOptions {
            alpha: self.alpha,
            seed: self.seed,
            leave_one_out: self.leave_one_out,
            calibration_fraction: self.calibration_fraction,
            n_clusters: self.clusters,
            temperature: self.temperature,
            resolve: !self.no_resolve,
            ..ConformalOptions::default()
        }
    }
}

pub(crate) struct Language {
    pub(crate) skills: SkillSet,
    pub(crate) encoder: Encoder,
    pub(crate) router: Router,
    pub(crate) objects: Vec<String>,
}

pub(crate) fn prepare(cli: &Cli, args: &RouterArgs) -> anyhow::Result<Language> {
    let loaded = load(cli)?;
    if !cli.json {
        print_errors(&loaded);
    }
    let home = drom_home();
    let device = burn::prelude::Device::flex();
    let encoder = Encoder::load(&default_model_dir(&home), &device)?;
    let router = router_for(&loaded.skills.skills, &encoder, &home, &args.options())?;
    if !cli.json {
        print_set_aside(&router);
    }
    Ok(Language {
        skills: loaded.skills,
        encoder,
        router,
        objects: args.objects.clone(),
    })
}

/// Warns of each line of a `counter_examples.txt` the router does not use, and why. A
/// multi-step planner example set aside stays the planner's example: no warning.
pub(crate) fn print_set_aside(router: &Router) {
    for aside in router.set_aside.iter().filter(|a| !a.multi_step) {
        eprintln!(
            "warning: skills/{}/{}: \"{}\" is not used: it is nearer {}'s own \"{}\" than the other utterances of {} are",
            aside.skill,
            drom_core::skill::COUNTER_EXAMPLES_FILE,
            aside.text,
            aside.against_skill,
            aside.against,
            aside.against_skill
        );
    }
}

/// A routed request with its argument.
pub(crate) struct Classified {
    pub(crate) routing: Routing,
    pub(crate) args: BTreeMap<String, Argument>,
}

impl Language {
    pub(crate) fn classify(&self, text: &str) -> anyhow::Result<Classified> {
        classify_with(
            &self.skills,
            &self.encoder,
            &self.router,
            &self.objects,
            text,
        )
    }
}

/// Routes `text` and extracts the routed skill's arguments from the scene's `objects`.
pub(crate) fn classify_with(
    skills: &SkillSet,
    encoder: &Encoder,
    router: &Router,
    objects: &[String],
    text: &str,
) -> anyhow::Result<Classified> {
    let embedding = drom_language::embed_requests(encoder, &[text])?
        .into_iter()
        .next()
        .ok_or_else(|| anyhow!("no embedding"))?;
    let mut routing = router.route(&embedding);
    if let Decision::Skill { skill } = &routing.decision
        && let Some((reason, why)) = deferral(skill, skills, encoder, router, objects, text)?
    {
        tracing::debug!(
            skill,
            why,
            request = text,
            "one skill fits, but the request goes to the planner"
        );
        routing.decision = Decision::Planner { reason };
    }
    let mut args = BTreeMap::new();
    if let Decision::Skill { skill } = &routing.decision
        && let Some(skill) = skills.get(skill)
    {
        for slot in skill
            .spec
            .objects
            .iter()
            .filter(|o| o.role == SlotRole::Parameter)
        {
            // A parameter called `target` is where the held object goes ("on the blue one").
            args.insert(
                slot.name.clone(),
                extract_argument(text, objects, slot.name == "target"),
            );
        }
    }
    Ok(Classified { routing, args })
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
fn asks_rather_than_requests(text: &str) -> Option<String> {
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

/// Words of a request that no skill's examples use, at most, before it goes to the
/// planner. Similarity to a skill's examples can stay high while the request speaks of
/// other things ("cut the red cube in half with the band saw"); sending an unusual
/// wording to the planner costs a plan, sending a foreign request to a skill moves the
/// robot.
const MAX_UNFAMILIAR_WORDS: usize = 2;

/// Why `text` is not any skill's wording, if it is not: more than
/// [`MAX_UNFAMILIAR_WORDS`] of its words (three letters or more; a plural counts as its
/// singular) are neither in the skills' `vocabulary` nor among the `objects`.
fn unfamiliar_words(
    text: &str,
    vocabulary: &std::collections::BTreeSet<String>,
    objects: &[String],
) -> Option<String> {
    let known =
        |w: &str| vocabulary.contains(w) || objects.iter().any(|o| o.eq_ignore_ascii_case(w));
    let unfamiliar: Vec<String> = drom_language::words(text)
        .filter(|w| w.chars().count() >= 3 && !known(w) && !w.strip_suffix('s').is_some_and(known))
        .collect();
    (unfamiliar.len() > MAX_UNFAMILIAR_WORDS).then(|| {
        format!(
            "{} of its words are in no skill's examples ({})",
            unfamiliar.len(),
            unfamiliar.join(", ")
        )
    })
}

/// Candidates shown per record of `drom eval language --json`.
const NEAREST_IN_RECORD: usize = 3;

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
/// routing text that is not in [`NOT_THE_ACTION`] nor one of the scene's `objects`
/// appears in none of the skill's utterances or its description, in any of its forms
/// ([`word_forms`]). Similarity weighs the object phrase over the verb, so "crush the
/// red cube" lands near `pick_cube`; that the skill's examples never open so is the
/// sign its action is another's.
fn unfamiliar_opening(text: &str, skill: &Skill, objects: &[String]) -> Option<String> {
    let core = drom_language::routing_text(text);
    let opening = drom_language::words(&core).find(|w| {
        !NOT_THE_ACTION.contains(&w.as_str()) && !objects.iter().any(|o| o.eq_ignore_ascii_case(w))
    })?;
    let forms = word_forms(&opening);
    let known = std::iter::once(&skill.spec.description)
        .chain(&skill.utterances)
        .flat_map(|line| drom_language::words(line))
        .any(|w| word_forms(&w).iter().any(|f| forms.contains(f)));
    (!known).then(|| {
        format!(
            "it opens with `{opening}`, which none of `{}`'s examples use",
            skill.spec.id.0
        )
    })
}

/// Why a request the router sent to `skill` goes to the planner instead, if it does:
/// the first of these that holds, cheapest first, except that a request asking for
/// several calls is said to be compound before its opening is judged (a multi-step
/// request often opens with another skill's verb).
fn deferral(
    skill: &str,
    skills: &SkillSet,
    encoder: &Encoder,
    router: &Router,
    objects: &[String],
    text: &str,
) -> anyhow::Result<Option<(PlannerReason, String)>> {
    if let Some(why) = asks_rather_than_requests(text) {
        return Ok(Some((PlannerReason::NotARequest, why)));
    }
    if let Some(why) = unfamiliar_words(text, &router.vocabulary, objects) {
        return Ok(Some((PlannerReason::UnfamiliarWords, why)));
    }
    let Some(skill) = skills.get(skill) else {
        return Ok(None);
    };
    if let Some(why) = beyond_one_call(text, skill, skills, objects) {
        return Ok(Some((PlannerReason::Compound, why)));
    }
    if let Some(why) = clauses_ask_for_several(encoder, router, text)? {
        return Ok(Some((PlannerReason::Compound, why)));
    }
    Ok(unfamiliar_opening(text, skill, objects).map(|why| (PlannerReason::UnfamiliarAction, why)))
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
) -> anyhow::Result<Option<String>> {
    let clauses = clauses(text);
    if clauses.len() < 2 {
        return Ok(None);
    }
    let texts: Vec<&str> = clauses.iter().map(String::as_str).collect();
    let mut routed: Vec<(&str, String)> = Vec::new();
    for (clause, embedding) in texts
        .iter()
        .zip(drom_language::embed_requests(encoder, &texts)?)
    {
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
/// ("… then close it"), names more of the scene's objects than the skill takes (a skill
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
    objects: &[String],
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
    let named: Vec<&String> = objects.iter().filter(|id| mentions(id)).collect();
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

pub(crate) fn args_json(args: &BTreeMap<String, Argument>) -> serde_json::Value {
    json!(
        args.iter()
            .map(|(k, v)| (k.clone(), json!(v)))
            .collect::<serde_json::Map<_, _>>()
    )
}

pub fn classify(cli: &Cli, args: &ClassifyArgs) -> anyhow::Result<ExitCode> {
    let language = prepare(cli, &args.router)?;
    let started = std::time::Instant::now();
    let result = language.classify(&args.request)?;
    let elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
    if cli.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"request": args.request, "decision": result.routing.decision, "set": result.routing.set, "resolved_from": result.routing.resolved_from, "args": args_json(&result.args), "candidates": result.routing.candidates, "elapsed_ms": elapsed_ms})
            )?
        );
        return Ok(ExitCode::SUCCESS);
    }
    match &result.routing.decision {
        Decision::Skill { skill } => println!("route: skill `{skill}`"),
        Decision::Planner { reason } => println!(
            "route: planner ({})",
            match reason {
                drom_language::PlannerReason::NoSkillFits =>
                    "no skill fits: out of scope or a multi-step task",
                drom_language::PlannerReason::Ambiguous => "ambiguous: several skills fit",
                drom_language::PlannerReason::Compound =>
                    "one skill fits, but the request asks for more than one call",
                drom_language::PlannerReason::NotARequest =>
                    "a question about the world, not a request for an action",
                drom_language::PlannerReason::UnfamiliarWords =>
                    "one skill is near, but the request speaks of things no skill does",
                drom_language::PlannerReason::UnfamiliarAction =>
                    "one skill is near, but the request opens with a word its examples never use",
            }
        ),
    }
    println!("prediction set: {{{}}}", result.routing.set.join(", "));
    if let Some(set) = &result.routing.resolved_from {
        println!(
            "resolved from {{{}}}: the only member within its relative threshold",
            set.join(", ")
        );
    }
    for (name, argument) in &result.args {
        match argument {
            Argument::Found(id) => println!("argument {name}: {id}"),
            Argument::Missing => println!(
                "argument {name}: MISSING (name one of: {})",
                language.objects.join(", ")
            ),
            Argument::Ambiguous(ids) => {
                println!("argument {name}: AMBIGUOUS ({} are named)", ids.join(", "))
            }
        }
    }
    println!(
        "{:<16} {:>7} {:>9} {:>8} {:>9}",
        "skill", "score", "threshold", "relative", "threshold"
    );
    for c in result.routing.candidates.iter().take(args.top) {
        let mark = match (&c.countered_by, c.in_set) {
            (Some(counter), _) => format!("  out: nearer the counter-example \"{counter}\""),
            (None, true) => "  in set".to_owned(),
            (None, false) => String::new(),
        };
        // A query worded as one of the examples scores a rounding error below zero.
        let score = c.score.max(0.0);
        println!(
            "{:<16} {:>7.4} {:>9.4} {:>8.4} {:>9.4}{mark}",
            c.skill, score, c.threshold, c.relative_score, c.relative_threshold,
        );
    }
    println!("({elapsed_ms:.1} ms)");
    Ok(ExitCode::SUCCESS)
}

/// One line of an evaluation file.
enum Gold {
    Skill {
        skill: String,
        args: BTreeMap<String, String>,
    },
    Task,
    Ood,
}

fn parse_line(line: &str, number: usize, path: &std::path::Path) -> anyhow::Result<(String, Gold)> {
    let value: serde_json::Value = serde_json::from_str(line)
        .with_context(|| format!("{}:{number}: not JSON", path.display()))?;
    let text = value["text"]
        .as_str()
        .ok_or_else(|| anyhow!("{}:{number}: `text`: expected a string", path.display()))?
        .to_string();
    let gold = if let Some(skill) = value["skill"].as_str() {
        let args = value["args"]
            .as_object()
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| v.as_str().map(|s| (k.clone(), s.to_string())))
                    .collect()
            })
            .unwrap_or_default();
        Gold::Skill {
            skill: skill.to_string(),
            args,
        }
    } else if value.get("plans").is_some() {
        Gold::Task
    } else if value["ood"].as_bool() == Some(true) {
        Gold::Ood
    } else {
        anyhow::bail!(
            "{}:{number}: expected `skill`, `plans` or `\"ood\": true`",
            path.display()
        );
    };
    Ok((text, gold))
}

pub fn eval(cli: &Cli, args: &EvalLanguageArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.data)
        .with_context(|| format!("cannot read {}", args.data.display()))?;
    let mut lines = Vec::new();
    let mut line_numbers = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if !line.trim().is_empty() {
            lines.push(parse_line(line, i + 1, &args.data)?);
            line_numbers.push(i + 1);
        }
    }
    let language = prepare(cli, &args.router)?;
    for ((_, gold), number) in lines.iter().zip(&line_numbers) {
        if let Gold::Skill { skill, .. } = gold
            && language.skills.get(skill).is_none()
        {
            anyhow::bail!(
                "{}:{number}: `skill`: names skill `{skill}`, which is not loaded",
                args.data.display()
            );
        }
    }
    let skill_ids: Vec<String> = language
        .skills
        .skills
        .iter()
        .map(|s| s.spec.id.0.clone())
        .collect();
    let started = std::time::Instant::now();
    let mut records = Vec::with_capacity(lines.len());
    // kind -> [empty, singleton, several]; per-kind [right, total].
    let mut set_sizes: BTreeMap<&str, [usize; 3]> = BTreeMap::new();
    let mut routing_right: BTreeMap<&str, [usize; 2]> = BTreeMap::new();
    let mut confusion: BTreeMap<(String, String), usize> = BTreeMap::new();
    let (mut tp, mut fp, mut fn_) = (
        BTreeMap::<String, usize>::new(),
        BTreeMap::<String, usize>::new(),
        BTreeMap::<String, usize>::new(),
    );
    for (text, gold) in &lines {
        let result = language.classify(text)?;
        let kind = match gold {
            Gold::Skill { .. } => "skill",
            Gold::Task => "task",
            Gold::Ood => "ood",
        };
        let size_idx = match result.routing.set.len() {
            0 => 0,
            1 => 1,
            _ => 2,
        };
        set_sizes.entry(kind).or_default()[size_idx] += 1;
        let predicted = match &result.routing.decision {
            Decision::Skill { skill } => skill.clone(),
            Decision::Planner { .. } => "planner".to_string(),
        };
        let gold_label = match gold {
            Gold::Skill { skill, .. } => skill.clone(),
            Gold::Task => "task".into(),
            Gold::Ood => "ood".into(),
        };
        *confusion
            .entry((gold_label.clone(), predicted.clone()))
            .or_default() += 1;
        let right = match gold {
            Gold::Skill {
                skill,
                args: gold_args,
            } => predicted == *skill && args_match(&result.args, gold_args),
            Gold::Task | Gold::Ood => predicted == "planner",
        };
        let tally = routing_right.entry(kind).or_default();
        tally[0] += usize::from(right);
        tally[1] += 1;
        if predicted != "planner" {
            if predicted == gold_label {
                *tp.entry(predicted.clone()).or_default() += 1;
            } else {
                *fp.entry(predicted.clone()).or_default() += 1;
            }
        }
        if matches!(gold, Gold::Skill { .. }) && predicted != gold_label {
            *fn_.entry(gold_label.clone()).or_default() += 1;
        }
        let route = match &result.routing.decision {
            Decision::Skill { skill } => {
                json!({"route": "skill", "skill": skill, "args": args_json(&result.args)})
            }
            Decision::Planner { reason } => json!({"route": "planner", "reason": reason}),
        };
        // The nearest skills, so a miss can be read without running `drom classify` on it.
        let nearest: Vec<_> = result
            .routing
            .candidates
            .iter()
            .take(NEAREST_IN_RECORD)
            .collect();
        records.push(json!({"text": text, "kind": kind, "decision": route, "set": result.routing.set, "resolved_from": result.routing.resolved_from, "nearest": nearest, "right": right}));
    }
    let elapsed = started.elapsed().as_secs_f64();

    let per_skill: Vec<serde_json::Value> = skill_ids
        .iter()
        .filter(|id| lines.iter().any(|(_, g)| matches!(g, Gold::Skill { skill, .. } if skill == *id)))
        .map(|id| {
            let (t, f, n) = (tp.get(id).copied().unwrap_or(0) as f64, fp.get(id).copied().unwrap_or(0) as f64, fn_.get(id).copied().unwrap_or(0) as f64);
            let precision = if t + f > 0.0 { t / (t + f) } else { 0.0 };
            let recall = if t + n > 0.0 { t / (t + n) } else { 0.0 };
            let f1 = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
            json!({"skill": id, "precision": precision, "recall": recall, "f1": f1, "support": t + n})
        })
        .collect();
    let total_right: usize = routing_right.values().map(|v| v[0]).sum();
    let total: usize = routing_right.values().map(|v| v[1]).sum();
    let mut rows: Vec<String> = skill_ids
        .iter()
        .filter(|id| confusion.keys().any(|(g, _)| g == *id))
        .cloned()
        .collect();
    rows.extend(
        ["task", "ood"]
            .iter()
            .filter(|k| confusion.keys().any(|(g, _)| g == *k))
            .map(|k| k.to_string()),
    );
    let mut cols: Vec<String> = skill_ids.clone();
    cols.push("planner".into());
    let png = args
        .png
        .clone()
        .unwrap_or_else(|| drom_home().join("eval").join("language_confusion.png"));
    crate::heatmap::draw(
        &png,
        "language routing: gold (rows) vs decision (columns)",
        &rows,
        &cols,
        &|r, c| {
            confusion
                .get(&(r.to_string(), c.to_string()))
                .copied()
                .unwrap_or(0)
        },
    )
    .map_err(|e| anyhow!("cannot draw {}: {e}", png.display()))?;

    if cli.json {
        let sizes: serde_json::Map<String, serde_json::Value> = set_sizes
            .iter()
            .map(|(k, v)| {
                (
                    k.to_string(),
                    json!({"empty": v[0], "singleton": v[1], "several": v[2]}),
                )
            })
            .collect();
        let accuracy: serde_json::Map<String, serde_json::Value> = routing_right.iter().map(|(k, v)| (k.to_string(), json!({"right": v[0], "total": v[1], "accuracy": v[0] as f64 / v[1].max(1) as f64}))).collect();
        let matrix: Vec<serde_json::Value> = confusion
            .iter()
            .map(|((g, p), n)| json!({"gold": g, "decision": p, "count": n}))
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"per_skill": per_skill, "set_sizes": sizes, "routing": accuracy, "overall_accuracy": total_right as f64 / total.max(1) as f64, "confusion": matrix, "png": png, "records": records, "elapsed_s": elapsed})
            )?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<16} {:>9} {:>7} {:>6} {:>8}",
        "skill", "precision", "recall", "f1", "support"
    );
    for row in &per_skill {
        println!(
            "{:<16} {:>8.1}% {:>6.1}% {:>5.1}% {:>8}",
            row["skill"].as_str().unwrap_or(""),
            100.0 * row["precision"].as_f64().unwrap_or(0.0),
            100.0 * row["recall"].as_f64().unwrap_or(0.0),
            100.0 * row["f1"].as_f64().unwrap_or(0.0),
            row["support"]
        );
    }
    println!();
    println!(
        "{:<6} {:>6} {:>14} {:>14} {:>14}",
        "kind", "total", "empty", "singleton", "several"
    );
    for (kind, sizes) in &set_sizes {
        let n: usize = sizes.iter().sum();
        let pct = |v: usize| format!("{v} ({:.1}%)", 100.0 * v as f64 / n.max(1) as f64);
        println!(
            "{kind:<6} {n:>6} {:>14} {:>14} {:>14}",
            pct(sizes[0]),
            pct(sizes[1]),
            pct(sizes[2])
        );
    }
    println!();
    for (kind, [right, n]) in &routing_right {
        println!(
            "routing accuracy, {kind}: {right}/{n} = {:.1}%",
            100.0 * *right as f64 / (*n).max(1) as f64
        );
    }
    println!(
        "routing accuracy, overall: {total_right}/{total} = {:.1}%",
        100.0 * total_right as f64 / total.max(1) as f64
    );
    println!(
        "confusion matrix: {} ({} requests in {elapsed:.1} s)",
        png.display(),
        lines.len()
    );
    Ok(ExitCode::SUCCESS)
}

/// A single-skill request is right only with the right argument. Gold files may name the
/// argument `object` whatever the parameter is called (the plan schema's name).
fn args_match(found: &BTreeMap<String, Argument>, gold: &BTreeMap<String, String>) -> bool {
    found.iter().all(|(name, argument)| {
        let wanted = gold.get(name).or_else(|| {
            if found.len() == 1 {
                gold.get("object")
            } else {
                None
            }
        });
        match (argument, wanted) {
            (Argument::Found(id), Some(w)) => id == w,
            (Argument::Found(_), None) => gold.is_empty(),
            // The request names no object and the label gives none: saying so is right.
            (Argument::Missing, None) => true,
            (_, _) => false,
        }
    })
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

    fn beyond(text: &str, skill: &str) -> Option<String> {
        let skills = skills();
        beyond_one_call(text, skills.get(skill).unwrap(), &skills, &cubes())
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
        ];
        for (text, skill) in single {
            assert_eq!(beyond(text, skill), None, "{text}");
        }
    }

    #[test]
    fn requests_speaking_of_things_no_skill_does_are_unfamiliar() {
        let vocabulary = drom_language::vocabulary(&skills().skills);
        let objects: Vec<String> = DEFAULT_OBJECTS.split(',').map(str::to_owned).collect();
        let foreign = unfamiliar_words(
            "cut the red cube in half with the band saw",
            &vocabulary,
            &objects,
        );
        assert!(
            foreign.as_deref().is_some_and(|w| w.contains("saw")),
            "{foreign:?}"
        );
        for familiar in [
            "pick up the red cube",
            "put the blue blocks in the drawer",
            "",
        ] {
            assert_eq!(
                unfamiliar_words(familiar, &vocabulary, &objects),
                None,
                "{familiar}"
            );
        }
    }

    #[test]
    fn a_request_opening_with_a_word_foreign_to_its_skill_is_not_the_skills() {
        let skills = skills();
        let objects: Vec<String> = DEFAULT_OBJECTS.split(',').map(str::to_owned).collect();
        let pick_cube = skills.get("pick_cube").unwrap();
        let foreign = unfamiliar_opening("Could you crush the red cube?", pick_cube, &objects);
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
            assert_eq!(
                unfamiliar_opening(familiar, pick_cube, &objects),
                None,
                "{familiar}"
            );
        }
        let button = skills.get("button").unwrap();
        assert_eq!(
            unfamiliar_opening("Pressing the button", button, &objects),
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
