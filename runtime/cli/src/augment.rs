use std::process::ExitCode;
use std::sync::Mutex;

use drom_core::DEFAULT_HORIZON;
use drom_dataset::{BuildOptions, Cache, Combined, SkillOutcome, build_with, drom_home};
use serde_json::json;

use crate::Cli;
use crate::load::{load, n_errors, print_errors, progress_bar};

#[derive(clap::Args)]
pub struct Args {
    /// Only (re)generate these skills (repeatable); others are reused from the cache.
    #[arg(long = "skill", value_name = "ID")]
    only: Vec<String>,
    /// Augmentation seed: the same seed gives byte-identical datasets.
    #[arg(long, default_value_t = drom_session::DATA_SEED)]
    seed: u64,
    /// Waypoints per trajectory.
    #[arg(long, default_value_t = DEFAULT_HORIZON)]
    horizon: usize,
    /// Keep trajectories of simulated skills without replaying them in the simulator
    /// (faster; the dataset then holds what the paper's validation would drop).
    #[arg(long)]
    no_replay: bool,
}

pub fn run(cli: &Cli, args: &Args) -> anyhow::Result<ExitCode> {
    let loaded = load(cli)?;
    for id in &args.only {
        if loaded.skills.get(id).is_none() {
            let known: Vec<&str> = loaded
                .skills
                .skills
                .iter()
                .map(|s| s.spec.id.0.as_str())
                .collect();
            anyhow::bail!(
                "no valid skill `{id}` in {} (valid: {})",
                cli.skills.display(),
                known.join(", ")
            );
        }
    }
    if !cli.json {
        print_errors(&loaded);
    }
    let cache = Cache::new(drom_home());
    let bar = progress_bar(cli, loaded.skills.skills.len(), "augmenting");
    let last = Mutex::new(String::new());
    let options = BuildOptions {
        seed: args.seed,
        horizon: args.horizon,
        only: args.only.clone(),
    };
    let replay = drom_session::SimReplay {
        robots: &loaded.robots,
    };
    let replay: Option<&dyn drom_dataset::Replay> = (!args.no_replay).then_some(&replay as _);
    let report = build_with(
        &loaded.skills,
        &loaded.robots,
        &cache,
        &options,
        replay,
        &|r| {
            if let Ok(mut last) = last.lock() {
                *last = r.skill.clone();
                bar.set_message(last.clone());
            }
            bar.inc(1);
        },
    );
    bar.finish_and_clear();

    let failed = report.n_failed() > 0 || n_errors(&loaded) > 0;
    if cli.json {
        let skills: Vec<_> = report
            .skills
            .iter()
            .map(|s| {
                let (status, error) = match &s.outcome {
                    SkillOutcome::Generated => ("generated", None),
                    SkillOutcome::Cached => ("cached", None),
                    SkillOutcome::Missing => ("missing", None),
                    SkillOutcome::Failed(e) => ("failed", Some(error_chain(e))),
                };
                json!({"skill": s.skill, "status": status, "error": error, "entry": s.manifest})
            })
            .collect();
        let errors: Vec<String> = loaded
            .robots
            .errors
            .iter()
            .map(|e| e.to_string())
            .chain(loaded.skills.errors.iter().map(|e| e.error.to_string()))
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"skills": skills, "invalid": errors, "combined": combined_text(&report.combined), "cache": cache.root(), "elapsed_s": report.elapsed.as_secs_f64()})
            )?
        );
    } else {
        println!(
            "{:<16} {:>5} {:>9} {:>8} {:>11} {:>8}  status",
            "skill", "demos", "generated", "rejected", "replay fail", "time"
        );
        let mut replay_notes = Vec::new();
        let mut total = 0;
        for s in &report.skills {
            let (demos, n, rejected, replay, time) = match &s.manifest {
                Some(m) => (
                    m.demos.len().to_string(),
                    m.n_trajectories.to_string(),
                    m.rejected.total().to_string(),
                    m.replay_failures.as_ref().map_or("-".to_string(), |f| {
                        if !f.is_empty() {
                            let parts: Vec<String> =
                                f.iter().map(|(c, n)| format!("{n} {c}")).collect();
                            replay_notes.push(format!("{}: {}", s.skill, parts.join(", ")));
                        }
                        f.values().sum::<usize>().to_string()
                    }),
                    format!("{:.2}s", m.elapsed_s),
                ),
                None => ("-".into(), "-".into(), "-".into(), "-".into(), "-".into()),
            };
            let status = match &s.outcome {
                SkillOutcome::Generated => "generated".to_string(),
                SkillOutcome::Cached => "cached".to_string(),
                SkillOutcome::Missing => "not cached (not asked for)".to_string(),
                SkillOutcome::Failed(e) => format!("FAILED: {}", error_chain(e)),
            };
            if matches!(s.outcome, SkillOutcome::Generated) {
                total += s.manifest.as_ref().map(|m| m.n_trajectories).unwrap_or(0);
            }
            println!(
                "{:<16} {:>5} {:>9} {:>8} {:>11} {:>8}  {status}",
                s.skill, demos, n, rejected, replay, time
            );
        }
        for note in &replay_notes {
            println!("dropped by the simulator replay: {note}");
        }
        println!(
            "{} skills generated ({total} trajectories), {} cached, {} failed in {:.2}s",
            report.n_generated(),
            report.n_cached(),
            report.n_failed(),
            report.elapsed.as_secs_f64()
        );
        println!(
            "dataset: {} ({})",
            cache.dataset_path().display(),
            combined_text(&report.combined)
        );
    }
    Ok(crate::load::exit_code(!failed))
}

fn combined_text(combined: &Combined) -> String {
    match combined {
        Combined::Written => "written".into(),
        Combined::Unchanged => "unchanged".into(),
        Combined::Skipped(why) => format!("not written: {why}"),
        Combined::Failed(e) => format!("FAILED: {}", error_chain(e)),
    }
}

fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        text.push_str(": ");
        text.push_str(&cause.to_string());
        source = cause.source();
    }
    text
}
