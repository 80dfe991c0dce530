//! `drom classify` and `drom eval language`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::anyhow;
use drom_language::{Argument, Classified, ConformalOptions, Decision, Router};
use drom_session::Registry;
use serde_json::json;

use crate::Cli;
use crate::load::load_reporting;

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
    #[arg(long, default_values = drom_session::DEFAULT_OBJECTS, value_delimiter = ',')]
    pub(crate) objects: Vec<String>,
}

/// Deferral rules to turn off, for a study of what each is worth.
#[derive(clap::Args, Clone, Default)]
pub struct GuardArgs {
    /// Turn a deferral rule off (repeatable): no_such_object, question, several_calls,
    /// clauses, unfamiliar_opening.
    #[arg(long = "without-guard", value_name = "GUARD")]
    without_guard: Vec<drom_language::Guard>,
}

impl GuardArgs {
    /// Turns the named rules off in `language`.
    pub(crate) fn apply(&self, language: &mut Language) {
        language.stack.guards.disabled = self.without_guard.iter().copied().collect();
    }
}

#[derive(clap::Args)]
pub struct ClassifyArgs {
    /// The request, in plain words.
    request: String,
    #[command(flatten)]
    router: RouterArgs,
    #[command(flatten)]
    guards: GuardArgs,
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
    #[command(flatten)]
    guards: GuardArgs,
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

/// The registry, its language stack, and the objects a request may name.
pub(crate) struct Language {
    pub(crate) registry: Registry,
    pub(crate) stack: drom_session::Language,
    /// `--objects`, as cubes.
    pub(crate) objects: Vec<drom_core::SceneObject>,
}

pub(crate) fn prepare(cli: &Cli, args: &RouterArgs) -> anyhow::Result<Language> {
    let registry = load_reporting(cli)?;
    let stack = drom_session::Language::open(
        &drom_session::Home::from_env(),
        &registry.skills.skills,
        &args.options(),
    )?;
    if !cli.json {
        print_set_aside(&stack.router);
    }
    Ok(Language {
        registry,
        stack,
        objects: drom_session::named_cubes(&args.objects),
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

impl Language {
    /// The request pipeline over this registry and router, deferring to `planner`.
    pub(crate) fn pipeline<'a>(
        &'a self,
        planner: &'a drom_session::LazyPlanner,
    ) -> drom_session::Pipeline<'a> {
        drom_session::Pipeline {
            registry: &self.registry,
            language: &self.stack,
            planner,
        }
    }

    pub(crate) fn classify(&self, text: &str) -> anyhow::Result<Classified> {
        Ok(self
            .stack
            .classify(&self.registry.skills, &self.objects, text)?)
    }
}

pub fn classify(cli: &Cli, args: &ClassifyArgs) -> anyhow::Result<ExitCode> {
    let mut language = prepare(cli, &args.router)?;
    args.guards.apply(&mut language);
    let started = std::time::Instant::now();
    let result = language.classify(&args.request)?;
    let elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
    if cli.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"request": args.request, "decision": result.routing.decision, "set": result.routing.set, "resolved_from": result.routing.resolved_from, "args": result.args, "candidates": result.routing.candidates, "elapsed_ms": elapsed_ms})
            )?
        );
        return Ok(ExitCode::SUCCESS);
    }
    match &result.routing.decision {
        Decision::Skill { skill } => println!("route: skill `{skill}`"),
        Decision::Planner { reason } => println!("route: planner ({})", reason.explain()),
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
                args.router.objects.join(", ")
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

pub fn eval(cli: &Cli, args: &EvalLanguageArgs) -> anyhow::Result<ExitCode> {
    let lines = drom_eval::labelled::read(&args.data)?;
    let mut language = prepare(cli, &args.router)?;
    args.guards.apply(&mut language);
    drom_eval::language::check_labels(&args.data, &lines, &language.registry)?;
    let started = std::time::Instant::now();
    let report = drom_eval::language::language(
        &language.registry,
        &language.stack,
        &language.objects,
        &lines,
    )?;
    let elapsed = started.elapsed().as_secs_f64();
    let png = args.png.clone().unwrap_or_else(|| {
        drom_session::Home::from_env()
            .eval_dir()
            .join("language_confusion.png")
    });
    drom_plot::heatmap(
        &png,
        "language routing: gold (rows) vs decision (columns)",
        &report.rows,
        &report.cols,
        &|r, c| report.count(r, c),
    )
    .map_err(|e| anyhow!("cannot draw {}: {e}", png.display()))?;
    let (total_right, total) = report.totals();
    if cli.json {
        let mut value = serde_json::to_value(&report)?;
        value["png"] = json!(png);
        value["elapsed_s"] = json!(elapsed);
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<16} {:>9} {:>7} {:>6} {:>8}",
        "skill", "precision", "recall", "f1", "support"
    );
    for row in &report.per_skill {
        println!(
            "{:<16} {:>8.1}% {:>6.1}% {:>5.1}% {:>8}",
            row.skill,
            100.0 * row.precision,
            100.0 * row.recall,
            100.0 * row.f1,
            json!(row.support)
        );
    }
    println!();
    println!(
        "{:<6} {:>6} {:>14} {:>14} {:>14}",
        "kind", "total", "empty", "singleton", "several"
    );
    for (kind, sizes) in &report.set_sizes {
        let n = sizes.empty + sizes.singleton + sizes.several;
        let pct = |v: usize| format!("{v} ({:.1}%)", 100.0 * v as f64 / n.max(1) as f64);
        println!(
            "{kind:<6} {n:>6} {:>14} {:>14} {:>14}",
            pct(sizes.empty),
            pct(sizes.singleton),
            pct(sizes.several)
        );
    }
    println!();
    for (kind, accuracy) in &report.routing {
        println!(
            "routing accuracy, {kind}: {}/{} = {:.1}%",
            accuracy.right,
            accuracy.total,
            100.0 * accuracy.accuracy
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
