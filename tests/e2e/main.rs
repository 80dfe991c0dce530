//! End-to-end tests across DROM's crates, on the bundled skills and robots.
//! One binary, one module per flow (house rule 13).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code: a failure should stop the test.

mod augment;
mod bundled;
mod cache;
mod release;

use std::path::{Path, PathBuf};

use drom_core::robot::{RobotSet, load_robots};
use drom_core::skill::{SkillSet, load_skills};

/// The repository root.
pub fn root() -> PathBuf {
    // Cargo's path at run time: a target dir shared by several checkouts reuses unchanged
    // test binaries, whose compile-time path names the checkout that built them.
    Path::new(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("..")
}

pub fn bundled() -> (RobotSet, SkillSet) {
    let robots = load_robots(&root().join("robots"));
    let skills = load_skills(&root().join("skills"), &robots);
    (robots, skills)
}

/// Copies bundled skill folders into `dir`.
pub fn copy_skills(dir: &Path, ids: &[&str]) {
    for id in ids {
        copy_dir(&root().join("skills").join(id), &dir.join(id));
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}
