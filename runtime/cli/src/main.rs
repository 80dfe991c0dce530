//! `drom`: the DROM command line.
//!
//! ```text
//! drom skills                  list and validate skill folders
//! drom augment [--skill ID]    DMP-augment demos into the dataset cache
//! drom plot --skill ID         PNG of a skill's demos and augmented trajectories
//! drom classify "<request>"    route a request: one skill or the planner
//! drom eval language --data F  routing quality on a labelled JSONL file
//! drom train                   train the diffusion model on every skill's dataset
//! drom generate --skill ID     sample and rank trajectories for a skill
//! drom eval kinematic          generated vs DMP ground truth at held-out poses
//! drom run SCRIPT.rhai         check a task script, then run it (dry run)
//! drom plan "<request>"        LLM plan compiled to scripts/plans/<slug>.rhai
//! drom ask "<request>"         route, plan if needed, show the script, run it
//! drom dev                     a live session: edit skills and scripts, see the change
//! drom eval planner --data F   plan accuracy per task, refusals, latency
//! drom eval system --data F    router + planner end to end
//! drom eval sim                each simulated skill alone in MuJoCo: success and failure causes
//! drom eval tasks              stack / hide / clean-up requests end to end in MuJoCo
//! ```
//! Every command takes `--skills DIR` and `--robots DIR` and honours `DROM_HOME`.

mod augment;
mod dev;
mod diffusion;
mod interrupt;
mod language;
mod load;
mod plot;
mod sim;
mod skills;
mod tasks;
mod view;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "drom",
    version,
    about = "Learn manipulation skills from a few demonstrations and run them from plain language"
)]
struct Cli {
    /// Folder of skill folders.
    #[arg(long, global = true, default_value = "skills", env = "DROM_SKILLS")]
    skills: PathBuf,
    /// Folder of robot folders (`<id>/robot.yaml`).
    #[arg(long, global = true, default_value = "robots", env = "DROM_ROBOTS")]
    robots: PathBuf,
    /// Print machine-readable JSON instead of text.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the skills and validate their folders; exits non-zero if any folder is invalid.
    Skills,
    /// Augment every skill's demos into a cached training dataset (unchanged skills are reused).
    Augment(augment::Args),
    /// Write a PNG of a skill's demos and a sample of its augmented trajectories.
    Plot(plot::Args),
    /// Route a request: one skill (with its argument) or the planner, and why.
    Classify(language::ClassifyArgs),
    /// Train the diffusion model on every skill's cached dataset (augmenting what is missing).
    Train(diffusion::TrainArgs),
    /// Sample candidate trajectories for a skill, rank them, and plot them.
    Generate(diffusion::GenerateArgs),
    /// Check a rhai task script and run it (a dry run until robot drivers land).
    Run(tasks::RunArgs),
    /// Plan a request with the LLM and compile it to a script in scripts/plans/.
    Plan(tasks::PlanArgs),
    /// Route a request (one skill, or the planner), show the script and run it.
    Ask(tasks::AskArgs),
    /// A live session: requests answered while skills, scripts and robots reload on save.
    Dev(dev::DevArgs),
    /// Evaluate a part of the system on a labelled file.
    #[command(subcommand)]
    Eval(Eval),
}

#[derive(Subcommand)]
enum Eval {
    /// Routing quality on a JSONL file: per-skill P/R/F1, confusion matrix, set sizes, accuracy.
    Language(language::EvalLanguageArgs),
    /// Generated trajectories vs DMP ground truth at held-out object poses, per skill.
    Kinematic(diffusion::EvalKinematicArgs),
    /// Planner quality: composition accuracy per task, refusals, invalid outputs, latency.
    Planner(tasks::EvalPlannerArgs),
    /// The whole route (router, then planner where it defers): accuracy and latency.
    System(tasks::EvalSystemArgs),
    /// Each simulated skill alone in MuJoCo at poses from its ranges: success rate and failure causes.
    Sim(sim::EvalSimArgs),
    /// Long-horizon requests end to end in MuJoCo: route, plan, script, every step simulated.
    Tasks(tasks::EvalTasksArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("DROM_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Skills => skills::run(&cli),
        Command::Augment(args) => augment::run(&cli, args),
        Command::Plot(args) => plot::run(&cli, args),
        Command::Classify(args) => language::classify(&cli, args),
        Command::Eval(Eval::Language(args)) => language::eval(&cli, args),
        Command::Eval(Eval::Kinematic(args)) => diffusion::eval_kinematic(&cli, args),
        Command::Train(args) => diffusion::train_command(&cli, args),
        Command::Generate(args) => diffusion::generate(&cli, args),
        Command::Run(args) => tasks::run(&cli, args),
        Command::Plan(args) => tasks::plan(&cli, args),
        Command::Ask(args) => tasks::ask(&cli, args),
        Command::Dev(args) => dev::run(&cli, args),
        Command::Eval(Eval::Planner(args)) => tasks::eval_planner(&cli, args),
        Command::Eval(Eval::System(args)) => tasks::eval_system(&cli, args),
        Command::Eval(Eval::Sim(args)) => sim::eval_sim(&cli, args),
        Command::Eval(Eval::Tasks(args)) => tasks::eval_tasks(&cli, args),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Clap checks flag names only when a command is parsed: two flattened `--seed`s in one
    /// subcommand made `drom eval tasks` unusable without this.
    #[test]
    fn every_subcommand_has_unique_flags() {
        super::Cli::command().debug_assert();
    }
}
