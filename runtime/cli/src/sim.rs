//! `drom eval sim`: each simulated skill run alone at object poses drawn from its ranges,
//! through the full executor (candidates → feasibility → safety envelope → driver), judged
//! by its `success.rhai`. The layout of the paper's Table `tab:results_sim`.

use std::process::ExitCode;

use drom_eval::sim::{SimOptions, SimRow, SimSource};
use drom_script::FailureCategory;
use drom_session::Generator;

use crate::Cli;
use crate::diffusion::{ModelArgs, ready};
use crate::load::{load_reporting, progress_bar};

/// Where trajectories come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    /// The diffusion model: 10 candidates ranked, the first feasible one executed (the system).
    Diffusion,
    /// The DMP rollout the augmentation would add to the dataset: replaying these is the
    /// paper's validation of augmented data.
    Dmp,
}

#[derive(clap::Args)]
pub struct EvalSimArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Skills to evaluate (default: every skill with a `simulation:` section).
    #[arg(long = "skill")]
    only: Vec<String>,
    /// Rollouts per skill and seed.
    #[arg(long, default_value_t = 50)]
    rollouts: usize,
    /// Seeds; the table reports mean ± std over them.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Widen every object range by this fraction of its width (0.2: 20% wider).
    #[arg(long, default_value_t = 0.0)]
    expand: f64,
    /// Trajectory source.
    #[arg(long, value_enum, default_value = "diffusion")]
    source: Source,
    /// Candidates sampled per rollout (diffusion).
    #[arg(long, default_value_t = 10)]
    candidates: usize,
    /// Draws of candidates per rollout while none is feasible (diffusion), as the
    /// executor does.
    #[arg(long, default_value_t = drom_host::executor::DEFAULT_DRAWS)]
    draws: usize,
    /// Sampling temperature for every skill (default: each skill's `sampling.temperature`).
    #[arg(long)]
    temperature: Option<f64>,
}

pub fn eval_sim(cli: &Cli, args: &EvalSimArgs) -> anyhow::Result<ExitCode> {
    let (loaded, mut source) = match args.source {
        Source::Diffusion => {
            let ready = ready(cli, &args.model)?;
            let mut generator = Generator::new(ready.model, ready.encoder);
            generator.temperature = args.temperature;
            (ready.registry, SimSource::Diffusion(Box::new(generator)))
        }
        Source::Dmp => {
            let loaded = load_reporting(cli)?;
            (loaded, SimSource::Dmp)
        }
    };
    let skills = drom_eval::sim::simulated_skills(&loaded, &args.only)?;
    let total = skills.len() * args.seeds as usize * args.rollouts;
    let bar = progress_bar(cli, total, "rollouts");
    let options = SimOptions {
        rollouts: args.rollouts,
        seeds: args.seeds,
        expand: args.expand,
        candidates: args.candidates,
        draws: args.draws,
    };
    let table = drom_eval::sim::sim(&loaded, &skills, &mut source, &options, &mut |rollout| {
        if cli.json {
            println!("{}", serde_json::to_string(rollout).unwrap_or_default());
        }
        bar.set_message(rollout.skill.clone());
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    if !cli.json {
        print_table(args, &table);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(args: &EvalSimArgs, table: &[SimRow]) {
    println!(
        "source {:?}, {} rollouts × {} seeds per skill, ranges widened {:.0}%",
        args.source,
        args.rollouts,
        args.seeds,
        100.0 * args.expand
    );
    print!("{:<16} {:>16}", "skill", "success %");
    for category in FailureCategory::ALL {
        print!(" {:>12}", short(category));
    }
    println!();
    for row in table {
        let (mean, std) = row.mean_std();
        print!("{:<16} {:>16}", row.skill, format!("{mean:.1} ± {std:.1}"));
        for category in FailureCategory::ALL {
            print!(
                " {:>12}",
                row.categories.get(&category).copied().unwrap_or(0)
            );
        }
        println!();
    }
}

fn short(category: FailureCategory) -> &'static str {
    match category {
        FailureCategory::FailedGrasp => "grasp",
        FailureCategory::PlacementFailure => "placement",
        FailureCategory::Collision => "collision",
        FailureCategory::UnfeasibleTrajectory => "unfeasible",
        FailureCategory::GoalNotReached => "goal",
    }
}
