//! The plugin boundary, through real cdylibs: the example plugin, a plugin from a future
//! ABI, and one that panics.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use drom_host::HostError;
use drom_host::plugin::{Plugin, SearchPath, file_name};
use drom_plugin_sdk::{Driver, ErrorKind, Flow, Perception, TimedTrajectory};
use serde_json::json;

mod common;
use common::plugin_dir;

fn load(name: &str) -> Result<Plugin, HostError> {
    Plugin::find(name, &SearchPath(vec![plugin_dir().clone()]))
}

fn line(duration: f64, n: usize) -> TimedTrajectory {
    let samples = (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1) as f64;
            [
                s * duration,
                0.3 + 0.1 * s,
                0.0,
                0.4,
                1.0,
                0.0,
                0.0,
                0.0,
                if s < 0.5 { -1.0 } else { 1.0 },
            ]
        })
        .collect();
    TimedTrajectory::new(samples).unwrap()
}

#[test]
fn example_plugin_round_trips_a_trajectory() {
    let plugin = load("example").unwrap();
    assert_eq!(plugin.name(), "example");
    assert!(plugin.has_driver() && plugin.has_perception());
    let mut driver = plugin
        .open_driver(&json!({"robot": "panda", "joints": 7}))
        .unwrap();
    let description = driver.describe().unwrap();
    assert_eq!(description.robot, "panda");
    assert_eq!(description.joints.len(), 7);

    let trajectory = line(2.0, 11);
    let mut fractions = Vec::new();
    let report = driver
        .execute(&trajectory, &mut |fraction| {
            fractions.push(fraction);
            Flow::Continue
        })
        .unwrap();
    assert_eq!(report.duration_s, 2.0);
    let end = driver.state().unwrap();
    assert!((end.tcp[0] - 0.4).abs() < 1e-12, "ended at {:?}", end.tcp);
    assert_eq!(end.gripper, 1.0);
    assert!(fractions.len() > 100, "progress every control tick");
    assert!(fractions.windows(2).all(|w| w[1] >= w[0]));
    assert_eq!(*fractions.last().unwrap(), 1.0);

    let mut perception = plugin
        .open_perception(
            &json!({"objects": [{"id": "red", "type": "cube", "pose": [0.4, 0.0, 0.0, 30.0]}]}),
        )
        .unwrap();
    let seen = perception.observe().unwrap();
    assert_eq!(seen.objects.len(), 1);
    assert_eq!(seen.objects[0].id, "red");
}

#[test]
fn cancelling_through_progress_stops_execution() {
    let plugin = load("example").unwrap();
    let mut driver = plugin.open_driver(&json!({"robot": "panda"})).unwrap();
    let error = driver
        .execute(&line(2.0, 11), &mut |fraction| {
            if fraction > 0.25 {
                Flow::Cancel
            } else {
                Flow::Continue
            }
        })
        .unwrap_err();
    assert_eq!(error.kind, ErrorKind::Cancelled);
    let stopped = driver.state().unwrap();
    assert!(
        stopped.tcp[0] < 0.33,
        "stopped near a quarter: {:?}",
        stopped.tcp
    );
}

#[test]
fn a_bad_config_is_an_error_naming_the_plugin() {
    let plugin = load("example").unwrap();
    let error = plugin
        .open_driver(&json!({"robot": "panda", "wheels": 4}))
        .err()
        .unwrap();
    let message = error.to_string();
    assert!(message.contains("plugin `example`"), "{message}");
    assert!(message.contains("failed to start"), "{message}");
    assert!(message.contains("wheels"), "{message}");
}

#[test]
fn a_plugin_of_another_abi_version_is_refused() {
    let error = load("abi_mismatch").unwrap_err();
    match &error {
        HostError::AbiMismatch {
            found,
            expected,
            path,
        } => {
            assert_eq!(*expected, drom_plugin_sdk::ABI_VERSION);
            assert_eq!(*found, drom_plugin_sdk::ABI_VERSION + 1);
            assert!(path.ends_with(file_name("abi_mismatch")));
        }
        other => panic!("expected an ABI mismatch, got {other}"),
    }
    let message = error.to_string();
    assert!(
        message.contains("ABI version 2") && message.contains("speaks version 1"),
        "{message}"
    );
}

#[test]
fn panics_stop_at_the_boundary_and_the_host_keeps_running() {
    let plugin = load("panicking").unwrap();
    let error = plugin
        .open_driver(&json!({"panic_in": "open"}))
        .err()
        .unwrap();
    assert!(
        error.to_string().contains("deliberate panic in `open`"),
        "{error}"
    );

    let mut driver = plugin.open_driver(&json!({"panic_in": "execute"})).unwrap();
    let error = driver
        .execute(&line(1.0, 3), &mut |_| Flow::Continue)
        .unwrap_err();
    assert_eq!(error.kind, ErrorKind::Panicked);
    assert!(
        error.message.contains("deliberate panic in `execute`"),
        "{}",
        error.message
    );
    // The instance is poisoned; the host is not.
    let again = driver.state().unwrap_err();
    assert_eq!(again.kind, ErrorKind::Panicked);
    assert!(again.message.contains("earlier call"), "{}", again.message);

    let mut healthy = plugin.open_driver(&json!({"panic_in": "nothing"})).unwrap();
    assert!(healthy.state().is_ok());
    let example = load("example").unwrap();
    assert!(example.open_driver(&json!({"robot": "panda"})).is_ok());
}

#[test]
fn a_missing_plugin_names_the_file_and_the_folders() {
    let error = load("no_such_robot").unwrap_err();
    let message = error.to_string();
    assert!(message.contains(&file_name("no_such_robot")), "{message}");
    assert!(
        message.contains(&plugin_dir().display().to_string()),
        "{message}"
    );
}

#[test]
fn a_library_that_is_not_a_plugin_is_refused() {
    let dir = plugin_dir();
    // Any shared library without the entry symbol: libc is always there.
    let not_a_plugin = [
        "/lib/x86_64-linux-gnu/libm.so.6",
        "/usr/lib/x86_64-linux-gnu/libm.so.6",
    ]
    .iter()
    .map(PathBuf::from)
    .find(|p| p.is_file());
    if let Some(path) = not_a_plugin {
        let error = Plugin::load(&path).unwrap_err();
        assert!(matches!(error, HostError::MissingSymbol { .. }), "{error}");
    }
    let garbage = dir.join("libdrom_plugin_garbage_test.so");
    std::fs::write(&garbage, b"not an ELF file").unwrap();
    let error = Plugin::load(&garbage).unwrap_err();
    assert!(matches!(error, HostError::Load { .. }), "{error}");
    std::fs::remove_file(garbage).unwrap();
}

#[test]
fn the_host_stops_a_plugin_motion_that_overruns_and_gives_up_on_one_that_hangs() {
    use std::time::{Duration, Instant};

    use drom_host::supervisor::{Deadlines, Supervised};
    let plugin = load("example").unwrap();
    let deadlines = Deadlines {
        motion_factor: 1.0,
        motion_slack: Duration::from_millis(100),
        call_timeout: Duration::from_secs(5),
        stop_grace: Duration::from_millis(300),
    };
    // Three times slower than planned: the watchdog ends it, then calls `stop`.
    let slow = plugin
        .open_driver(&json!({"robot": "panda", "time_scale": 3.0}))
        .unwrap();
    let mut slow = Supervised::new(slow, deadlines).unwrap();
    let error = slow
        .execute(&line(0.3, 4), &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(error.message.starts_with("watchdog:"), "{error}");
    assert!(
        error.message.contains("cancelled at"),
        "the plugin saw the cancel: {error}"
    );
    assert_eq!(slow.query(&json!({"stops": true})).unwrap()["stops"], 1);
    // A stop request mid-motion, from another thread.
    let generous = Deadlines {
        motion_factor: 10.0,
        ..deadlines
    };
    let mut patient = Supervised::new(
        plugin
            .open_driver(&json!({"robot": "panda", "time_scale": 1.0}))
            .unwrap(),
        generous,
    )
    .unwrap();
    let patient_stopper = patient.stopper();
    let asker_patient = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(150));
        patient_stopper.request("test");
    });
    let error = patient
        .execute(&line(2.0, 4), &mut |_| Flow::Continue)
        .unwrap_err();
    asker_patient.join().unwrap();
    assert_eq!(error.kind, ErrorKind::Cancelled, "{error}");
    assert!(error.message.starts_with("stopped (test)"), "{error}");
    assert_eq!(patient.query(&json!({"stops": true})).unwrap()["stops"], 1);
    // A controller that stops answering: the host answers within the grace, and does not
    // call the driver again.
    let hung = plugin
        .open_driver(&json!({"robot": "panda", "hang_once_s": 3.0}))
        .unwrap();
    let mut hung = Supervised::new(hung, deadlines).unwrap();
    let started = Instant::now();
    let error = hung
        .execute(&line(0.2, 4), &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "the host waited it out"
    );
    assert!(error.message.contains("treated as hung"), "{error}");
    let error = hung.state().unwrap_err();
    assert!(error.message.contains("reconnect the robot"), "{error}");
}
