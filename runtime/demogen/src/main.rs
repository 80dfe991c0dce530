//! Authors the bundled skills' demonstrations.
//!
//! No recorded demonstrations exist for DROM's 17 skills yet, so this program writes
//! stand-ins that look like kinesthetic teaching at 30 Hz: a human guides the arm from key
//! pose to key pose with bell-shaped speed profiles, slightly curved paths, uneven
//! durations, pauses while the gripper acts, and hand tremor. Each demo's sidecar records
//! the object poses at recording time, the via-point times and, for multi-mode skills,
//! the pose range its mode covers. Output is a pure function of the seed.
//!
//! ```text
//! drom-demogen [--skills skills] [--seed 7] [--only pick_cube]
//! ```

mod motion;
mod recipes;

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

fn main() -> Result<()> {
    let mut skills_dir = PathBuf::from("skills");
    let mut seed: u64 = 7;
    let mut only: Vec<String> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--skills" => {
                skills_dir = PathBuf::from(args.next().context("--skills needs a folder")?)
            }
            "--seed" => {
                seed = args
                    .next()
                    .context("--seed needs a number")?
                    .parse()
                    .context("--seed needs a number")?
            }
            "--only" => only.push(args.next().context("--only needs a skill id")?),
            "-h" | "--help" => {
                println!("usage: drom-demogen [--skills DIR] [--seed N] [--only ID]...");
                return Ok(());
            }
            other => bail!("unknown argument `{other}` (see --help)"),
        }
    }
    let recipes = recipes::all();
    for id in &only {
        if !recipes.iter().any(|r| r.skill == id) {
            bail!("no recipe for skill `{id}`");
        }
    }
    for (skill_idx, recipe) in recipes.iter().enumerate() {
        if !only.is_empty() && !only.iter().any(|id| id == recipe.skill) {
            continue;
        }
        let dir = skills_dir.join(recipe.skill).join("demos");
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        for (demo_idx, demo) in recipe.demos.iter().enumerate() {
            let demo_seed = seed
                .wrapping_mul(1000)
                .wrapping_add((skill_idx * 10 + demo_idx) as u64);
            let recording = motion::record(demo, demo_seed);
            let stem = dir.join(format!("demo_{demo_idx}"));
            std::fs::write(stem.with_extension("csv"), recording.csv())
                .with_context(|| format!("cannot write {}.csv", stem.display()))?;
            std::fs::write(stem.with_extension("yaml"), recording.sidecar(demo))
                .with_context(|| format!("cannot write {}.yaml", stem.display()))?;
            println!(
                "{}/demo_{demo_idx}: {} rows, {:.2} s",
                recipe.skill,
                recording.rows.len(),
                recording.duration_s()
            );
        }
    }
    Ok(())
}
