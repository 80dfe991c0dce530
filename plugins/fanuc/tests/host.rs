//! The FANUC plugin through the C ABI, behind the host's envelope and supervisor, against
//! the RMI emulator: the measured joints must agree with the URDF at the measured TCP (the
//! envelope's start check), a stop reaches a motion in progress, faults leave the host
//! running.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::{crx, emulator};
use drom_core::robot::{PluginUse, RobotSpec};
use drom_fanuc_emulator::{Emulator, Fault};
use drom_host::plugin::SearchPath;
use drom_host::robot::Robot;
use drom_plugin_sdk::{Driver, ErrorKind, Flow, TimedTrajectory};
use serde_json::{Value, json};

/// `cargo test` does not build cdylibs; build (or find fresh) the plugin once.
fn search() -> &'static SearchPath {
    static SEARCH: OnceLock<SearchPath> = OnceLock::new();
    SEARCH.get_or_init(|| {
        let status = std::process::Command::new(env!("CARGO"))
            .args(["build", "--quiet", "-p", "drom-plugin-fanuc"])
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building the FANUC plugin failed");
        let exe = std::env::current_exe().unwrap();
        SearchPath(vec![exe.parent().unwrap().parent().unwrap().to_path_buf()])
    })
}

/// The CRX-25iA with its driver pointed at `emulator`.
fn crx_at(emulator: &Emulator) -> RobotSpec {
    let mut spec = crx();
    let config = json!({
        "address": emulator.address().ip().to_string(),
        "port": emulator.address().port(),
        "tool": [0.0, 0.0, 160.0, 0.0, 0.0, 0.0],
        "timeout_s": 1.0,
    });
    spec.driver = Some(PluginUse {
        plugin: "fanuc".to_string(),
        config: serde_yaml::to_value(config).unwrap(),
    });
    spec
}

fn start() -> (Emulator, Robot) {
    let emulator = emulator();
    let robot = Robot::open(&crx_at(&emulator), search()).unwrap();
    (emulator, robot)
}

/// Down `dz` metres from where the arm is, in `duration_s`, rest to rest.
fn descent(robot: &mut Robot, dz: f64, duration_s: f64) -> TimedTrajectory {
    let tcp = robot.driver.state().unwrap().tcp;
    let samples: Vec<[f64; 9]> = (0..=60)
        .map(|k| {
            let s = k as f64 / 60.0;
            let z = tcp[2] - dz * s * s * (3.0 - 2.0 * s);
            [
                duration_s * s,
                tcp[0],
                tcp[1],
                z,
                tcp[3],
                tcp[4],
                tcp[5],
                tcp[6],
                -1.0,
            ]
        })
        .collect();
    robot.driver.envelope().admit(samples).unwrap()
}

#[test]
fn a_motion_through_the_host_passes_the_envelope_and_is_followed() {
    let (emulator, mut robot) = start();
    let trajectory = descent(&mut robot, 0.10, 1.5);
    let report = robot
        .driver
        .execute(&trajectory, &mut |_| Flow::Continue)
        .unwrap();
    let end = trajectory.samples().last().unwrap();
    let reached = emulator.tcp().position;
    let off_mm = ((reached.x - end[1]).powi(2)
        + (reached.y - end[2]).powi(2)
        + (reached.z - end[3]).powi(2))
    .sqrt()
        * 1e3;
    assert!(off_mm < 0.5, "{off_mm:.2} mm from the end; {report:?}");
    // The next trajectory starts where the arm now is: the envelope checked the measured
    // joints (J3 converted from FANUC's convention) against the URDF at the measured TCP.
    let back = descent(&mut robot, -0.10, 1.0);
    robot
        .driver
        .execute(&back, &mut |_| Flow::Continue)
        .unwrap();
}

#[test]
fn a_stop_request_reaches_the_controller_mid_motion() {
    let (emulator, mut robot) = start();
    let trajectory = descent(&mut robot, 0.20, 3.0);
    let stopper = robot.stopper();
    let asker = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(500));
        stopper.request("test");
    });
    let started = Instant::now();
    let error = robot
        .driver
        .execute(&trajectory, &mut |_| Flow::Continue)
        .unwrap_err();
    asker.join().unwrap();
    assert_eq!(error.kind, ErrorKind::Cancelled, "{error}");
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "{:?}",
        started.elapsed()
    );
    let record = robot.driver.inner().last_stop().cloned().unwrap();
    assert!(
        record.during_motion && record.latency < Duration::from_millis(200),
        "{record:?}"
    );
    assert_eq!(emulator.buffered(), 0);
    let aborts = emulator
        .packets()
        .iter()
        .filter(|p| p.get("Command").and_then(Value::as_str) == Some("FRC_Abort"))
        .count();
    assert!(aborts >= 1, "FRC_Abort reached the controller");
}

#[test]
fn a_controller_that_hangs_mid_motion_leaves_the_host_running() {
    let (emulator, mut robot) = start();
    let trajectory = descent(&mut robot, 0.10, 1.0);
    emulator.inject(Fault::StallAfter(3));
    let started = Instant::now();
    let error = robot
        .driver
        .execute(&trajectory, &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(error.message.contains("stalled"), "{error}");
    assert!(
        started.elapsed() < Duration::from_secs(6),
        "{:?}",
        started.elapsed()
    );
    let error = robot.driver.state().unwrap_err();
    assert!(error.message.contains("no answer"), "{error}");
}
