//! Helpers shared by the CLI's test binaries.
#![allow(dead_code, clippy::unwrap_used)] // Each test binary uses a subset.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

pub fn root() -> PathBuf {
    // Cargo's path at run time: a target dir shared by several checkouts reuses unchanged
    // test binaries, whose compile-time path names the checkout that built them.
    Path::new(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Points a command with its own `DROM_HOME` at the models the README's set-up installs
/// (unless the environment already names them), with the MuJoCo plugin built.
pub fn use_installed_models(command: &mut Command) {
    build_simulator_plugin();
    let user_home = PathBuf::from(std::env::var_os("HOME").unwrap_or_default());
    if std::env::var_os("DROM_MINILM_DIR").is_none() {
        command.env(
            "DROM_MINILM_DIR",
            user_home.join(".cache/drom/models/all-MiniLM-L6-v2"),
        );
    }
    if std::env::var_os("DROM_LLM_MODEL").is_none() {
        command.env(
            "DROM_LLM_MODEL",
            user_home.join(".cache/drom/models/llm/gemma-3-270m-q4_k_m.gguf"),
        );
    }
}

/// Builds the MuJoCo plugin once per test binary, into the folder of the `drom` under test,
/// where it looks for plugins. `cargo test` builds libraries as test harnesses, not as
/// cdylibs, so on a fresh machine nothing else puts it there.
pub fn build_simulator_plugin() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let status = Command::new(env!("CARGO"))
            .args(["build", "--quiet", "-p", "drom-plugin-mujoco"])
            .status()
            .unwrap();
        assert!(status.success(), "building the MuJoCo plugin failed");
    });
}
