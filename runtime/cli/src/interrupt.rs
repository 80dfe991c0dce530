//! Ctrl-C while a robot is attached: the first stops the arm (the motion in progress and
//! the rest of the script), a second one before the next command quits.
//!
//! Commands that drive a robot call [`stop_robot_on_ctrl_c`] with the robot's stopper;
//! until one does, Ctrl-C ends the process as usual.

use std::sync::{Mutex, OnceLock};

use drom_host::supervisor::Stopper;
use signal_hook::consts::SIGINT;

/// The stopper Ctrl-C reaches; replaced when another robot is opened.
fn current() -> &'static Mutex<Option<Stopper>> {
    static CURRENT: OnceLock<Mutex<Option<Stopper>>> = OnceLock::new();
    CURRENT.get_or_init(Mutex::default)
}

/// From now on, Ctrl-C stops `stopper`'s robot instead of ending the process.
pub fn stop_robot_on_ctrl_c(stopper: Stopper) -> anyhow::Result<()> {
    static INSTALLED: OnceLock<()> = OnceLock::new();
    *current()
        .lock()
        .unwrap_or_else(|poison| poison.into_inner()) = Some(stopper);
    if INSTALLED.get().is_some() {
        return Ok(());
    }
    let mut signals = signal_hook::iterator::Signals::new([SIGINT])?;
    std::thread::Builder::new()
        .name("drom-ctrl-c".to_string())
        .spawn(move || {
            for _ in signals.forever() {
                let stopper = current()
                    .lock()
                    .unwrap_or_else(|poison| poison.into_inner())
                    .clone();
                match stopper {
                    Some(stopper) if !stopper.is_requested() => {
                        stopper.request("Ctrl-C");
                        eprintln!("\nCtrl-C: stopping the arm (press it again to quit)");
                    }
                    _ => {
                        eprintln!("\nCtrl-C: quitting");
                        std::process::exit(130);
                    }
                }
            }
        })?;
    let _ = INSTALLED.set(());
    Ok(())
}
