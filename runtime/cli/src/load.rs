//! Loading robots and skills the same way for every command.

use drom_core::robot::{RobotSet, load_robots};
use drom_core::skill::{SkillSet, load_skills};

use crate::Cli;

pub struct Loaded {
    pub robots: RobotSet,
    pub skills: SkillSet,
}

pub fn load(cli: &Cli) -> anyhow::Result<Loaded> {
    if !cli.skills.is_dir() {
        anyhow::bail!(
            "skills folder {} does not exist (pass --skills DIR or run from the project root)",
            cli.skills.display()
        );
    }
    let robots = load_robots(&cli.robots);
    let skills = load_skills(&cli.skills, &robots);
    Ok(Loaded { robots, skills })
}

/// Prints every load error to stderr, one per line, `path:line: field: what`.
pub fn print_errors(loaded: &Loaded) {
    for error in &loaded.robots.errors {
        eprintln!("error: {error}");
    }
    for failed in &loaded.skills.errors {
        eprintln!("error: {}", failed.error);
    }
}

pub fn n_errors(loaded: &Loaded) -> usize {
    loaded.robots.errors.len() + loaded.skills.errors.len()
}
