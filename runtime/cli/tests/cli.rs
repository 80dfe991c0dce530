//! The `drom` binary as a user runs it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code: a failure should stop the test.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn drom(home: &Path, skills: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_drom"))
        .args(args)
        .arg("--skills")
        .arg(skills)
        .arg("--robots")
        .arg(root().join("robots"))
        .env("DROM_HOME", home)
        .output()
        .unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn augment_writes_5100_trajectories_and_a_second_run_does_no_work() {
    let home = tempfile::tempdir().unwrap();
    let skills = root().join("skills");
    let first = drom(home.path(), &skills, &["augment", "--json"]);
    assert!(first.status.success(), "{}", text(&first.stderr));
    let report: serde_json::Value = serde_json::from_slice(&first.stdout).unwrap();
    assert_eq!(report["combined"], "written");
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(home.path().join("datasets/manifest.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(manifest["n_trajectories"], 17 * 300);
    assert_eq!(manifest["skills"].as_array().unwrap().len(), 17);
    assert!(manifest["skills"].as_array().unwrap().iter().all(|s| {
        s["entry"]["folder_hash"]
            .as_str()
            .is_some_and(|h| h.len() == 64)
    }));

    let second = drom(home.path(), &skills, &["augment"]);
    assert!(second.status.success());
    let out = text(&second.stdout);
    assert!(
        out.contains("0 skills generated (0 trajectories), 17 cached"),
        "{out}"
    );
    assert!(out.contains("(unchanged)"), "{out}");
}

#[test]
fn skills_reports_a_broken_folder_with_file_and_line_and_exits_non_zero() {
    let home = tempfile::tempdir().unwrap();
    let skills = tempfile::tempdir().unwrap();
    let ok = drom(home.path(), &root().join("skills"), &["skills"]);
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    assert!(text(&ok.stdout).contains("17 skills valid, 0 invalid"));

    let broken = skills.path().join("wave");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(
        broken.join("skill.yaml"),
        "id: wave\nrobot: panda\ndescription: wave\nspeed: fast\n",
    )
    .unwrap();
    let bad = drom(home.path(), skills.path(), &["skills"]);
    assert!(!bad.status.success());
    let err = text(&bad.stderr);
    assert!(
        err.contains("wave/skill.yaml:4: `speed`: unknown field `speed`"),
        "{err}"
    );
}

#[test]
fn augment_refuses_an_unknown_skill_by_name() {
    let home = tempfile::tempdir().unwrap();
    let out = drom(
        home.path(),
        &root().join("skills"),
        &["augment", "--skill", "juggle"],
    );
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("no valid skill `juggle`") && err.contains("pick_cube"),
        "{err}"
    );
}

#[test]
fn plot_writes_a_png() {
    let home = tempfile::tempdir().unwrap();
    let png = home.path().join("pick_cube.png");
    let out = drom(
        home.path(),
        &root().join("skills"),
        &[
            "plot",
            "--skill",
            "pick_cube",
            "--out",
            png.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(
        bytes.len() > 20_000,
        "a plot with curves is not {} bytes",
        bytes.len()
    );
}
