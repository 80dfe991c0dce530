//! What the FANUC tests share: the project's root, the bundled CRX, an emulator of it.
#![allow(clippy::unwrap_used, dead_code)]

use std::path::PathBuf;

use drom_core::robot::{RobotSpec, load_robot};
use drom_fanuc_emulator::{Emulator, Options};

pub fn root() -> PathBuf {
    // Cargo's path at run time: a target dir shared by several checkouts reuses unchanged
    // test binaries, whose compile-time path names the checkout that built them.
    PathBuf::from(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

/// The bundled CRX-25iA.
pub fn crx() -> RobotSpec {
    load_robot(&root().join("robots/crx25ia/robot.yaml")).unwrap()
}

/// An emulated controller for it, at home, on a free loopback port.
pub fn emulator() -> Emulator {
    let spec = crx();
    Emulator::start(&spec, Options::for_robot(&spec)).unwrap()
}
