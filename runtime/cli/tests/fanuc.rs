//! `drom run SCRIPT --robot crx25ia` end to end against the emulated FANUC controller: the
//! shipped model proposes, the host checks and streams RMI instructions, the emulated arm
//! moves (a button press, then a pick), and the run's outcome is reported.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::process::Command;

use common::{copy_dir, root, use_installed_models};
use drom_fanuc_emulator::{Emulator, Options};
use serde_json::Value;

#[test]
fn a_script_runs_on_the_emulated_crx_through_the_fanuc_driver() {
    let status = Command::new(env!("CARGO"))
        .args([
            "build",
            "--quiet",
            "-p",
            "drom-plugin-fanuc",
            "-p",
            "drom-plugin-example",
        ])
        .status()
        .unwrap();
    assert!(status.success(), "building the plugins failed");
    let spec = drom_core::robot::load_robot(&root().join("robots/crx25ia/robot.yaml")).unwrap();
    let emulator = Emulator::start(&spec, Options::for_robot(&spec)).unwrap();

    // The bundled robots, the CRX's driver pointed at the emulator, and fixed perception that
    // sees the lab scene's button.
    let dir = tempfile::tempdir().unwrap();
    let robots = dir.path().join("robots");
    copy_dir(&root().join("robots/crx25ia"), &robots.join("crx25ia"));
    // The Panda too: the shipped model knows the skills of both.
    copy_dir(&root().join("robots/panda"), &robots.join("panda"));
    let yaml_path = robots.join("crx25ia/robot.yaml");
    let yaml = std::fs::read_to_string(&yaml_path).unwrap();
    let yaml = yaml
        .replace(
            "address: 192.168.1.100",
            &format!(
                "address: {}\n    port: {}",
                emulator.address().ip(),
                emulator.address().port()
            ),
        )
        .replace("settle_s: 0.5", "settle_s: 0.1");
    assert!(yaml.contains("port:"), "the driver section moved: {yaml}");
    let yaml = format!(
        "{yaml}perception:\n  plugin: example\n  config:\n    objects: [{{id: button, type: button, pose: [0.55, 0.40, 0.02, 0.0]}}, {{id: battery, type: battery, pose: [0.40, 0.35, 0.02, 10.0]}}]\n"
    );
    std::fs::write(&yaml_path, yaml).unwrap();
    let script = dir.path().join("press.rhai");
    std::fs::write(
        &script,
        "// Press the lab's button, then pick up the battery.\nbutton();\npick_battery();\n",
    )
    .unwrap();

    let mut run = Command::new(env!("CARGO_BIN_EXE_drom"));
    run.arg("--skills")
        .arg(root().join("skills"))
        .arg("--robots")
        .arg(&robots)
        .arg("--json")
        .arg("run")
        .arg(&script)
        .args(["--robot", "crx25ia", "--scene"])
        .arg(root().join("scenes/lab.yaml"))
        .env("DROM_HOME", dir.path().join("home"))
        // The shipped model is found from the project's root, where users run `drom`.
        .current_dir(root());
    use_installed_models(&mut run);
    let output = run.output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    let report: Value = serde_json::from_slice(&output.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}\n{stderr}", String::from_utf8_lossy(&output.stdout)));
    assert_eq!(report["robot"], "crx25ia", "{report}\n{stderr}");
    // The call ran on the arm: the shipped model's candidate, checked and followed.
    let call = &report["calls"][0];
    assert_eq!(call["call"], "button()", "{report}\n{stderr}");
    let detail = call["detail"].as_str().unwrap();
    assert!(detail.contains("candidate"), "{report}\n{stderr}");
    assert_eq!(report["ok"], true, "{report}\n{stderr}");
    // The button is pressed with the fingers closed, as its demonstrations are: the
    // driver wrote the gripper's close outputs before the motion. The pick after it
    // starts open (the press left the hand empty), and closes on the battery.
    assert!(detail.starts_with("closed the gripper first"), "{report}");
    let pick = &report["calls"][1];
    assert_eq!(pick["call"], "pick_battery()", "{report}");
    assert!(
        pick["detail"]
            .as_str()
            .unwrap()
            .contains("opened the gripper first"),
        "{report}"
    );
    let (close, open) = ((1, true), (1, false));
    assert_eq!(
        emulator.outputs(),
        [close, (2, false), open, (2, true), close, (2, false)],
        "{report}"
    );
    let motions = emulator
        .packets()
        .iter()
        .filter(|p| p.get("Instruction").and_then(Value::as_str) == Some("FRC_LinearMotion"))
        .count();
    assert!(
        motions > 20,
        "{motions} instructions reached the controller: {report}\n{stderr}"
    );
    assert!(
        emulator.completed() as usize == motions,
        "every instruction completed: {report}"
    );
    assert!(
        output.status.success() == (report["ok"] == true),
        "{report}\n{stderr}"
    );
}
