//! Loading robots and skills the same way for every command.

use crate::Cli;

/// The skills and robots a command works on.
pub type Loaded = drom_session::Registry;

pub fn load(cli: &Cli) -> anyhow::Result<Loaded> {
    Ok(drom_session::Registry::load(&cli.skills, &cli.robots)?)
}

/// Prints every load error to stderr, one per line, `path:line: field: what`.
pub fn print_errors(loaded: &Loaded) {
    for error in loaded.errors() {
        eprintln!("error: {error}");
    }
}

pub fn n_errors(loaded: &Loaded) -> usize {
    loaded.robots.errors.len() + loaded.skills.errors.len()
}
