use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, anyhow};
use drom_core::DEFAULT_HORIZON;
use drom_dataset::drom_home;
use drom_dmp::{AugmentOptions, augment_skill};
use drom_plot::{BLACK, Curve, PALETTE};

use crate::Cli;
use crate::load::load;

#[derive(clap::Args)]
pub struct Args {
    /// The skill to plot.
    #[arg(long)]
    skill: String,
    /// Output PNG (default: `$DROM_HOME/plots/<skill>.png`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Augmented trajectories to draw.
    #[arg(long, default_value_t = 30)]
    n: usize,
    /// Augmentation seed (the same as `drom augment` uses gives the cached data).
    #[arg(long, default_value_t = drom_session::DATA_SEED)]
    seed: u64,
}

pub fn run(cli: &Cli, args: &Args) -> anyhow::Result<ExitCode> {
    let loaded = load(cli)?;
    let skill = loaded.skills.get(&args.skill).ok_or_else(|| {
        let problem = loaded
            .skills
            .errors
            .iter()
            .find(|e| e.folder.ends_with(&args.skill))
            .map(|e| format!(": {}", e.error))
            .unwrap_or_default();
        anyhow!(
            "no valid skill `{}` in {}{problem}",
            args.skill,
            cli.skills.display()
        )
    })?;
    let robot = loaded
        .robots
        .get(&skill.spec.robot)
        .ok_or_else(|| anyhow!("robot `{}` is not loaded", skill.spec.robot))?;
    let samples = augment_skill(
        skill,
        &robot.workspace,
        &AugmentOptions {
            seed: args.seed,
            horizon: DEFAULT_HORIZON,
        },
    )
    .with_context(|| format!("augmenting `{}`", args.skill))?;

    let mut curves = Vec::new();
    let n = samples.trajectories.len();
    let step = (n / args.n.max(1)).max(1);
    for idx in (0..n).step_by(step).take(args.n) {
        let trajectory = &samples.trajectories[idx];
        curves.push(Curve::evenly(
            trajectory.waypoints().iter().map(|w| w.0).collect(),
            PALETTE[samples.demo_index[idx] % PALETTE.len()],
            false,
        ));
    }
    for demo in &skill.demos {
        let duration = demo.samples.last().map(|s| s.t_s).unwrap_or(1.0).max(1e-9);
        curves.push(Curve {
            t: demo.samples.iter().map(|s| s.t_s / duration).collect(),
            values: demo
                .samples
                .iter()
                .map(|s| drom_core::Waypoint::from_pose(&s.pose, s.gripper).0)
                .collect(),
            color: BLACK,
            demo: true,
        });
    }
    let objects: Vec<(f64, f64)> = samples
        .contexts
        .iter()
        .step_by(step)
        .take(args.n)
        .filter_map(|c| c.first())
        .map(|o| (o.position[0], o.position[1]))
        .collect();

    let out = args.out.clone().unwrap_or_else(|| {
        drom_home()
            .join("plots")
            .join(format!("{}.png", args.skill))
    });
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let title = format!(
        "{} ({}): {} demos (black), {} of {} augmented (coloured by demo)",
        skill.spec.id,
        skill.spec.robot,
        skill.demos.len(),
        curves.len() - skill.demos.len(),
        n
    );
    drom_plot::trajectories(&out, &title, &curves, &objects)
        .map_err(|e| anyhow!("cannot draw {}: {e}", out.display()))?;
    if cli.json {
        println!("{}", serde_json::json!({"skill": args.skill, "png": out}));
    } else {
        println!("wrote {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}
