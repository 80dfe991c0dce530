//! What the MuJoCo tests share: where the project is, the built plugin, own worlds.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use std::path::PathBuf;
use std::sync::OnceLock;

use drom_core::robot::RobotSpec;
use drom_host::plugin::SearchPath;

pub fn root() -> PathBuf {
    // Cargo's path at run time: a target dir shared by several checkouts reuses unchanged
    // test binaries, whose compile-time path names the checkout that built them.
    PathBuf::from(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

/// `cargo test` does not build cdylibs; build (or find fresh) the plugin once.
pub fn search() -> &'static SearchPath {
    static SEARCH: OnceLock<SearchPath> = OnceLock::new();
    SEARCH.get_or_init(|| {
        let status = std::process::Command::new(env!("CARGO"))
            .args(["build", "--quiet", "-p", "drom-plugin-mujoco"])
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building the MuJoCo plugin failed");
        let exe = std::env::current_exe().unwrap();
        SearchPath(vec![exe.parent().unwrap().parent().unwrap().to_path_buf()])
    })
}

/// Gives the robot's simulation a world of its own: tests run in parallel in one
/// process, and driver and perception find each other by world name.
pub fn in_world(spec: &mut RobotSpec, world: &str) {
    for plugin in [
        spec.driver.as_mut().unwrap(),
        spec.perception.as_mut().unwrap(),
    ] {
        plugin.config["world"] = serde_yaml::Value::from(world);
    }
}
