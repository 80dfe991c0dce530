//! The FANUC driver against the RMI emulator on loopback: state, timed motion, gripper
//! outputs, stop, and each injected fault.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::time::{Duration, Instant};

use common::{crx, emulator};
use drom_fanuc_emulator::{Emulator, Fault, codes};
use drom_plugin_fanuc::Fanuc;
use drom_plugin_sdk::{Driver, ErrorKind, Flow, Open, TimedTrajectory};
use serde_json::{Value, json};

fn config(emulator: &Emulator) -> Value {
    json!({
        "address": emulator.address().ip().to_string(),
        "port": emulator.address().port(),
        "tool": [0.0, 0.0, 160.0, 0.0, 0.0, 0.0],
        "timeout_s": 1.0,
        "gripper": {
            "close": [{"port": 1, "value": true}, {"port": 2, "value": false}],
            "open": [{"port": 1, "value": false}, {"port": 2, "value": true}],
            "settle_s": 0.05,
        },
    })
}

fn open(emulator: &Emulator) -> Fanuc {
    Fanuc::open(&config(emulator)).unwrap()
}

/// From the arm's TCP, `dx` metres along x in `duration_s`, smoothly, the gripper
/// closing from `close_at_s` on.
fn slide(from: &[f64; 7], dx: f64, duration_s: f64, close_at_s: Option<f64>) -> TimedTrajectory {
    let samples: Vec<[f64; 9]> = (0..=50)
        .map(|k| {
            let s = k as f64 / 50.0;
            let t = duration_s * s;
            let x = from[0] + dx * s * s * (3.0 - 2.0 * s);
            let g = if close_at_s.is_some_and(|at| t >= at) {
                1.0
            } else {
                -1.0
            };
            [
                t, x, from[1], from[2], from[3], from[4], from[5], from[6], g,
            ]
        })
        .collect();
    TimedTrajectory::new(samples).unwrap()
}

fn distance_mm(a: &[f64; 7], b: &[f64]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt() * 1e3
}

#[test]
fn the_driver_reads_the_arm_where_the_controller_has_it_in_the_urdf_convention() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let state = driver.state().unwrap();
    let home = crx().home;
    let tcp = emulator.tcp();
    assert!(
        distance_mm(&state.tcp, tcp.position.as_slice()) < 0.01,
        "{state:?}"
    );
    assert!(
        (tcp.position - home.position).norm() < 1e-3,
        "the emulator starts at home"
    );
    let dot: f64 = state
        .tcp
        .iter()
        .skip(3)
        .zip(tcp.quat_xyzw())
        .map(|(a, b)| a * b)
        .sum();
    assert!(dot.abs() > 1.0 - 1e-9, "orientation {state:?} vs {tcp:?}");
    // The controller reported J3 from the horizontal; the driver gives the URDF's.
    for (got, want) in state.joints.iter().zip(emulator.joints()) {
        assert!(
            (got - want).abs() < 1e-6,
            "{:?} vs {:?}",
            state.joints,
            emulator.joints()
        );
    }
    let packets = emulator.packets();
    let names: Vec<&str> = packets
        .iter()
        .filter_map(|p| {
            p.get("Command")
                .or(p.get("Communication"))
                .and_then(Value::as_str)
        })
        .collect();
    assert_eq!(
        &names[..5],
        [
            "FRC_Connect",
            "FRC_GetStatus",
            "FRC_Initialize",
            "FRC_SetOverRide",
            "FRC_SetUFrameUTool"
        ]
    );
}

#[test]
fn a_timed_trajectory_is_followed_in_time_with_consecutive_sequence_ids() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let start = driver.state().unwrap().tcp;
    let trajectory = slide(&start, 0.10, 1.0, None);
    let started = Instant::now();
    let mut reports = 0;
    let report = driver
        .execute(&trajectory, &mut |_| {
            reports += 1;
            Flow::Continue
        })
        .unwrap();
    let wall = started.elapsed().as_secs_f64();
    assert!(
        (0.95..2.0).contains(&wall),
        "1 s planned, {wall:.2} s taken"
    );
    assert!(reports > 50, "progress at least every 10 ms: {reports}");
    let end = trajectory.samples().last().unwrap();
    assert!(distance_mm(&report.end.tcp, &end[1..4]) < 0.5, "{report:?}");
    assert!(report.max_tracking_error_m < 5e-4, "{report:?}");
    let sequences: Vec<u64> = emulator
        .packets()
        .iter()
        .filter(|p| p.get("Instruction").and_then(Value::as_str) == Some("FRC_LinearMotion"))
        .map(|p| p["SequenceID"].as_u64().unwrap())
        .collect();
    assert_eq!(sequences, (1..=20).collect::<Vec<_>>(), "20 Hz over 1 s");
    // A second motion continues the count.
    let back = slide(&report.end.tcp, -0.05, 0.5, None);
    driver.execute(&back, &mut |_| Flow::Continue).unwrap();
    assert_eq!(emulator.completed(), 30);
}

#[test]
fn the_gripper_switches_through_the_outputs_once_the_arm_is_at_rest() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let start = driver.state().unwrap().tcp;
    driver
        .execute(&slide(&start, 0.05, 1.0, Some(0.5)), &mut |_| {
            Flow::Continue
        })
        .unwrap();
    assert_eq!(emulator.outputs(), [(1, true), (2, false)]);
    assert_eq!(driver.state().unwrap().gripper, 1.0);
    // The outputs were written between a FINE move and the next instruction.
    let packets = emulator.packets();
    let dout = packets
        .iter()
        .position(|p| p.get("Command").and_then(Value::as_str) == Some("FRC_WriteDOUT"))
        .unwrap();
    let before = packets[..dout]
        .iter()
        .rev()
        .find(|p| p.get("Instruction").is_some())
        .unwrap();
    assert_eq!(before["TermType"], "FINE");
    // Opening again.
    let here = driver.state().unwrap().tcp;
    let open_samples: Vec<[f64; 9]> = (0..=10)
        .map(|k| {
            let t = 0.05 * k as f64;
            [
                t, here[0], here[1], here[2], here[3], here[4], here[5], here[6], -1.0,
            ]
        })
        .collect();
    driver
        .execute(&TimedTrajectory::new(open_samples).unwrap(), &mut |_| {
            Flow::Continue
        })
        .unwrap();
    assert_eq!(emulator.outputs()[2..], [(1, false), (2, true)]);
}

#[test]
fn a_cancel_mid_motion_aborts_it_and_the_next_motion_runs() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let start = driver.state().unwrap().tcp;
    let trajectory = slide(&start, 0.20, 2.0, None);
    let started = Instant::now();
    let error = driver
        .execute(&trajectory, &mut |_| {
            if started.elapsed() > Duration::from_millis(600) {
                Flow::Cancel
            } else {
                Flow::Continue
            }
        })
        .unwrap_err();
    assert_eq!(error.kind, ErrorKind::Cancelled, "{error}");
    assert!(
        started.elapsed() < Duration::from_millis(800),
        "stopped promptly"
    );
    assert_eq!(emulator.buffered(), 0, "the buffer was discarded");
    let stopped = emulator.tcp().position.x;
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(emulator.tcp().position.x, stopped, "the arm is at rest");
    let moved_mm = (stopped - start[0]) * 1e3;
    assert!(
        (5.0..150.0).contains(&moved_mm),
        "it stopped part-way: {moved_mm:.1} mm"
    );
    // The next motion starts from there: RMI was initialised again.
    let here = driver.state().unwrap().tcp;
    driver
        .execute(&slide(&here, -0.02, 0.3, None), &mut |_| Flow::Continue)
        .unwrap();
    let names: Vec<String> = emulator
        .packets()
        .iter()
        .filter_map(|p| p.get("Command").and_then(Value::as_str).map(str::to_string))
        .collect();
    let abort = names.iter().position(|n| n == "FRC_Abort").unwrap();
    assert_eq!(names[abort + 1], "FRC_Initialize");
}

#[test]
fn an_error_id_names_the_packet_and_its_meaning_and_the_driver_recovers() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let start = driver.state().unwrap().tcp;
    emulator.inject(Fault::ErrorOn {
        packet: "FRC_LinearMotion".to_string(),
        code: codes::INVALID_DESTINATION,
    });
    let error = driver
        .execute(&slide(&start, 0.05, 0.5, None), &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(
        error.message.contains(
            "refused FRC_LinearMotion (sequence 1): error 2556964 (invalid destination position)"
        ),
        "{error}"
    );
    assert!(error.message.contains("the motion was aborted"), "{error}");
    let here = driver.state().unwrap().tcp;
    driver
        .execute(&slide(&here, 0.02, 0.3, None), &mut |_| Flow::Continue)
        .unwrap();
}

#[test]
fn a_dropped_connection_is_an_error_and_every_later_call_says_so() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let start = driver.state().unwrap().tcp;
    emulator.inject(Fault::DropAfter(3));
    let error = driver
        .execute(&slide(&start, 0.05, 1.0, None), &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(error.message.contains("closed the connection"), "{error}");
    let error = driver.state().unwrap_err();
    assert!(error.message.contains("reopen the robot"), "{error}");
    // A new connection works.
    let mut again = open(&emulator);
    again.state().unwrap();
}

#[test]
fn a_controller_that_stops_answering_is_reported_as_stalled() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let start = driver.state().unwrap().tcp;
    emulator.inject(Fault::StallAfter(2));
    let started = Instant::now();
    let error = driver
        .execute(&slide(&start, 0.05, 1.0, None), &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(error.message.contains("stalled"), "{error}");
    assert!(error.message.contains("could not be aborted"), "{error}");
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
}

#[test]
fn a_skipped_sequence_id_is_a_protocol_error_not_ignored() {
    let emulator = emulator();
    let mut driver = open(&emulator);
    let start = driver.state().unwrap().tcp;
    emulator.inject(Fault::SkipSequence);
    let error = driver
        .execute(&slide(&start, 0.05, 0.5, None), &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(
        error
            .message
            .contains("completed sequence 2 while 1 (FRC_LinearMotion) was the oldest"),
        "{error}"
    );
}

#[test]
fn a_controller_that_cannot_move_is_refused_at_connect_with_the_reason() {
    let emulator = emulator();
    emulator.set_servo_ready(false);
    let error = Fanuc::open(&config(&emulator)).err().unwrap();
    assert!(error.message.contains("servos are off"), "{error}");
    emulator.set_servo_ready(true);
    emulator.set_teach_pendant(true);
    let error = Fanuc::open(&config(&emulator)).err().unwrap();
    assert!(
        error.message.contains("teach pendant is enabled"),
        "{error}"
    );
    emulator.set_teach_pendant(false);
    // A tool frame on the controller other than robot.yaml's TCP.
    let mut wrong = config(&emulator);
    wrong["tool"] = json!([0.0, 0.0, 200.0, 0.0, 0.0, 0.0]);
    let error = Fanuc::open(&wrong).err().unwrap();
    assert!(error.message.contains("UTool 1"), "{error}");
    // Nothing listening.
    let mut nowhere = config(&emulator);
    nowhere["port"] = json!(1);
    let error = Fanuc::open(&nowhere).err().unwrap();
    assert!(
        error.message.contains("cannot connect to 127.0.0.1:1"),
        "{error}"
    );
    assert!(error.message.contains("R912"), "{error}");
}
