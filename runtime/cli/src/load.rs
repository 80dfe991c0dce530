//! Loading robots and skills the same way for every command, and the progress bars.

use crate::Cli;

/// The skills and robots a command works on.
pub type Loaded = drom_session::Registry;

pub fn load(cli: &Cli) -> anyhow::Result<Loaded> {
    Ok(drom_session::Registry::load(&cli.skills, &cli.robots)?)
}

/// [`load`], then every load error on stderr (`path:line: field: what`) unless `--json`.
pub fn load_reporting(cli: &Cli) -> anyhow::Result<Loaded> {
    let loaded = load(cli)?;
    if !cli.json {
        print_errors(&loaded);
    }
    Ok(loaded)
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

/// A progress bar of `n` steps on stderr, `what` before it; hidden with `--json`, whose
/// lines go to stdout.
pub fn progress_bar(cli: &Cli, n: usize, what: &str) -> indicatif::ProgressBar {
    if cli.json {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    let template = format!(
        "{{spinner}} {what} [{{bar:30}}] {{pos}}/{{len}} {{msg}} ({{elapsed}}, eta {{eta}})"
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Success when `ok`, else failure.
pub fn exit_code(ok: bool) -> std::process::ExitCode {
    if ok {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::FAILURE
    }
}
