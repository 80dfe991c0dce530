//! Fixtures shared by the host's integration tests.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, dead_code)]

use std::path::PathBuf;
use std::sync::OnceLock;

use drom_host::plugin::file_name;

pub const FIXTURES: [&str; 3] = ["example", "abi_mismatch", "panicking"];

/// Where cargo put the workspace's cdylibs. `cargo test` builds libraries as test
/// harnesses, not as cdylibs, so the fixtures are built (or found fresh) here once.
pub fn plugin_dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().unwrap();
        let dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
        let mut cargo = std::process::Command::new(env!("CARGO"));
        cargo.args(["build", "--quiet"]);
        for name in FIXTURES {
            cargo.args(["-p", &format!("drom-plugin-{}", name.replace('_', "-"))]);
        }
        let status = cargo.status().expect("cargo runs");
        assert!(status.success(), "building the fixture plugins failed");
        assert!(
            dir.join(file_name("example")).is_file(),
            "no plugins in {}",
            dir.display()
        );
        dir
    })
}
