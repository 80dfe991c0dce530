//! The MuJoCo plugin through the host, across the real ABI: physics, not teleporting.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use drom_core::robot::load_robot;
use drom_host::robot::Robot;
use drom_plugin_sdk::{Driver, Flow, ObjectState, Perception, ResetRequest};
use nalgebra::{UnitQuaternion, Vector3};

use common::{in_world, root, search};

/// The bundled Panda, in a world of its own.
fn panda(world: &str) -> Robot {
    let mut spec = load_robot(&root().join("robots/panda/robot.yaml")).unwrap();
    in_world(&mut spec, world);
    Robot::open(&spec, search()).unwrap()
}

fn down(yaw_deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians())
        * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
}

/// Straight segments from the measured TCP `start` (`[x, y, z, qx, qy, qz, qw]`) between
/// key poses, each `(position, yaw, gripper, seconds)`, sampled at 50 Hz, each starting
/// and ending at rest.
fn path(start: [f64; 7], keys: &[([f64; 3], f64, f64, f64)]) -> Vec<[f64; 9]> {
    let mut samples = Vec::new();
    let measured = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        start[6], start[3], start[4], start[5],
    ));
    let (mut from, mut from_q, mut t0) =
        (Vector3::new(start[0], start[1], start[2]), measured, 0.0);
    samples.push(sample(0.0, &from, &from_q, -1.0));
    for &(to, yaw, gripper, seconds) in keys {
        let (to, to_q) = (Vector3::from(to), down(yaw));
        let n = (seconds * 50.0).ceil() as usize;
        for k in 1..=n {
            let u = k as f64 / n as f64;
            // From rest to rest, as the joints' acceleration limits ask.
            let s = u * u * (3.0 - 2.0 * u);
            let p = from + (to - from) * s;
            let q = from_q.slerp(&to_q, s);
            samples.push(sample(t0 + u * seconds, &p, &q, gripper));
        }
        (from, from_q, t0) = (to, to_q, t0 + seconds);
    }
    samples
}

fn sample(t: f64, p: &Vector3<f64>, q: &UnitQuaternion<f64>, g: f64) -> [f64; 9] {
    [t, p.x, p.y, p.z, q.i, q.j, q.k, q.w, g]
}

fn cube(id: &str, x: f64, y: f64, yaw: f64) -> ObjectState {
    ObjectState {
        id: id.to_string(),
        kind: "cube".to_string(),
        pose: [x, y, 0.0, yaw],
    }
}

fn reset(robot: &mut Robot, objects: Vec<ObjectState>) {
    robot
        .driver
        .reset(&ResetRequest::new("cubes", objects, 0))
        .unwrap();
}

/// Above the cube, down to its centre, the gripper set to `grip`, then up 20 cm.
fn pick(robot: &mut Robot, x: f64, y: f64, yaw: f64, grip: f64) -> serde_json::Value {
    let start = robot.driver.state().unwrap().tcp;
    let samples = path(
        start,
        &[
            ([x, y, 0.15], yaw, -1.0, 2.0),
            ([x, y, 0.025], yaw, -1.0, 1.5),
            ([x, y, 0.025], yaw, grip, 0.8),
            ([x, y, 0.225], yaw, grip, 1.5),
        ],
    );
    let trajectory = robot.driver.envelope().admit(samples).unwrap();
    let report = robot
        .driver
        .execute(&trajectory, &mut |_| Flow::Continue)
        .unwrap();
    assert!(
        report.max_tracking_error_m < 0.02,
        "tracking error {:.1} mm",
        report.max_tracking_error_m * 1e3
    );
    robot
        .driver
        .query(&serde_json::json!({"snapshot": true}))
        .unwrap()
}

#[test]
fn perception_reports_the_poses_reset_placed() {
    let mut robot = panda("perception_reports_the_poses_reset_placed");
    reset(
        &mut robot,
        vec![cube("red", 0.45, 0.05, 30.0), cube("blue", 0.35, -0.1, 0.0)],
    );
    let seen = robot.perception.as_mut().unwrap().observe().unwrap();
    let ids: Vec<&str> = seen.objects.iter().map(|o| o.id.as_str()).collect();
    assert_eq!(
        ids,
        ["red", "blue"],
        "unlisted cubes are parked out of sight"
    );
    let red = &seen.objects[0];
    assert!((red.pose[0] - 0.45).abs() < 1e-3 && (red.pose[1] - 0.05).abs() < 1e-3);
    assert!(
        red.pose[2].abs() < 2e-3,
        "resting on the table: {:?}",
        red.pose
    );
    assert!((red.pose[3] - 30.0).abs() < 0.5, "{:?}", red.pose);
}

#[test]
fn a_scripted_pick_lifts_the_cube_by_friction() {
    let mut robot = panda("a_scripted_pick_lifts_the_cube_by_friction");
    reset(&mut robot, vec![cube("red", 0.45, 0.0, 20.0)]);
    let after = pick(&mut robot, 0.45, 0.0, 20.0, 1.0);
    let red = &after["objects"]["red"];
    assert!(red["z"].as_f64().unwrap() > 0.15, "lifted: {red}");
    assert_eq!(after["gripper"]["holding"], serde_json::json!(["red"]));
    // Held for two more seconds without slipping out.
    let later = robot
        .driver
        .query(&serde_json::json!({"wait_s": 2.0}))
        .unwrap();
    let z = later["objects"]["red"]["z"].as_f64().unwrap();
    assert!(
        (z - red["z"].as_f64().unwrap()).abs() < 0.005,
        "slipped to {z}"
    );
}

#[test]
fn without_closing_the_gripper_the_cube_stays_on_the_table() {
    let mut robot = panda("without_closing_the_gripper_the_cube_stays_on_the_table");
    reset(&mut robot, vec![cube("red", 0.45, 0.0, 20.0)]);
    let after = pick(&mut robot, 0.45, 0.0, 20.0, -1.0);
    let red = &after["objects"]["red"];
    assert!(red["z"].as_f64().unwrap().abs() < 0.005, "{red}");
    assert_eq!(after["gripper"]["holding"], serde_json::json!([]));
}

#[test]
fn reset_refuses_objects_the_scene_lacks_and_keeps_the_world() {
    let mut robot = panda("reset_refuses_objects_the_scene_lacks_and_keeps_the_world");
    reset(&mut robot, vec![cube("red", 0.45, 0.0, 0.0)]);
    let error = robot
        .driver
        .reset(&ResetRequest::new(
            "cubes",
            vec![cube("orange", 0.4, 0.0, 0.0)],
            0,
        ))
        .unwrap_err();
    assert!(
        error.message.contains("no object `orange`"),
        "{}",
        error.message
    );
    assert!(
        error.message.contains("red"),
        "lists what there is: {}",
        error.message
    );
    let seen = robot.perception.as_mut().unwrap().observe().unwrap();
    assert_eq!(
        seen.objects.len(),
        1,
        "the world before the bad reset is intact"
    );
}

#[test]
fn the_envelope_refuses_a_trajectory_below_the_table() {
    let mut robot = panda("the_envelope_refuses_a_trajectory_below_the_table");
    let start = robot.driver.state().unwrap().tcp;
    let samples = path(start, &[([0.4, 0.0, -0.05], 0.0, -1.0, 3.0)]);
    let error = robot.driver.envelope().admit(samples).unwrap_err();
    assert!(
        error.to_string().contains("outside the workspace"),
        "{error}"
    );
}

#[test]
fn reset_reaches_starts_close_to_the_base() {
    let mut robot = panda("reset_reaches_starts_close_to_the_base");
    // Corners of the Panda skills' start regions (stack_cube, place_in_drawer, pick_cube).
    for (x, y, z) in [
        (0.25, 0.1, 0.14),
        (0.25, -0.1, 0.22),
        (0.5, 0.1, 0.14),
        (0.22, 0.15, 0.5),
        (0.4, -0.15, 0.35),
    ] {
        let q = down(5.0);
        robot
            .driver
            .reset(&ResetRequest {
                tcp: Some([x, y, z, q.i, q.j, q.k, q.w]),
                ..ResetRequest::new("cubes", vec![], 3)
            })
            .unwrap_or_else(|e| panic!("({x}, {y}, {z}): {e}"));
        let tcp = robot.driver.state().unwrap().tcp;
        let off = ((tcp[0] - x).powi(2) + (tcp[1] - y).powi(2) + (tcp[2] - z).powi(2)).sqrt();
        assert!(off < 2e-3, "({x}, {y}, {z}): {:.1} mm off", off * 1e3);
    }
}

#[test]
fn a_frame_renders_offscreen() {
    let mut robot = panda("a_frame_renders_offscreen");
    reset(&mut robot, vec![cube("red", 0.45, 0.0, 20.0)]);
    let dir = std::env::temp_dir().join(format!("drom-frame-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("frame.png");
    let answer = robot
        .driver
        .query(&serde_json::json!({"render": {"path": path.display().to_string(), "width": 320, "height": 240}}))
        .unwrap();
    assert_eq!(answer["width"], 320);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    // A real picture, not a blank buffer: far more than a uniform image compresses to.
    assert!(bytes.len() > 5_000, "{} bytes", bytes.len());
    std::fs::remove_dir_all(dir).unwrap();
}

/// Fingers closed on a 5 cm cube are measured half open; the executor tells the model the
/// gripper it commanded, or every skill after a pick would start "open" and be refused.
#[test]
fn after_a_pick_the_next_call_starts_with_the_gripper_closed() {
    use std::sync::{Arc, Mutex};

    use drom_core::Waypoint;
    use drom_host::executor::{CandidateSource, RobotExecutor};
    use drom_script::{Executor, SkillCall};

    let mut robot = panda("after_a_pick_the_next_call_starts_with_the_gripper_closed");
    reset(&mut robot, vec![cube("red", 0.42, 0.0, 0.0)]);
    let robots = drom_core::robot::load_robots(&root().join("robots"));
    let skill = drom_core::skill::load_skill(&root().join("skills/pick_cube"), &robots).unwrap();
    let starts: Arc<Mutex<Vec<Waypoint>>> = Arc::default();
    let seen = starts.clone();
    let source: CandidateSource = Box::new(move |call, _scene, start| {
        seen.lock().unwrap().push(*start);
        let p = start.pose().position;
        if call.step > 1 {
            let rise = (0..=10).map(|k| {
                Waypoint::from_pose(
                    &start.pose().translated([0.0, 0.0, 0.002 * k as f64]),
                    start.gripper(),
                )
            });
            return Ok(vec![rise.collect()]);
        }
        let q = start.pose().orientation;
        let samples = path(
            [p.x, p.y, p.z, q.i, q.j, q.k, q.w],
            &[
                ([0.42, 0.0, 0.15], 0.0, -1.0, 2.0),
                ([0.42, 0.0, 0.025], 0.0, -1.0, 1.5),
                ([0.42, 0.0, 0.025], 0.0, 1.0, 0.8),
                ([0.42, 0.0, 0.2], 0.0, 1.0, 1.5),
            ],
        );
        Ok(vec![
            samples
                .iter()
                .map(|s| Waypoint([s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]]))
                .collect(),
        ])
    });
    let mut executor = RobotExecutor::new(robot, vec![skill], source).unwrap();
    let state = executor.robot_mut().driver.state().unwrap();
    assert!(state.gripper < -0.9, "starts open: {}", state.gripper);
    let scene = executor.scene();
    let call = SkillCall {
        skill: "pick_cube".to_string(),
        args: vec!["red".to_string()],
        line: 1,
        step: 1,
    };
    let picked = executor.execute(&call, &scene).unwrap();
    assert!(picked.success, "{}", picked.detail);
    let measured = executor.robot_mut().driver.state().unwrap().gripper;
    assert!(
        measured < 0.0,
        "a cube between the fingers reads as {measured}"
    );
    assert_eq!(executor.gripper(), 1.0);
    executor
        .execute(&SkillCall { step: 2, ..call }, &scene)
        .unwrap();
    let starts = starts.lock().unwrap();
    assert_eq!(starts[0].gripper(), -1.0);
    assert_eq!(starts[1].gripper(), 1.0);
}

/// The pick's path from where the arm is, admitted.
fn pick_path(robot: &mut Robot) -> drom_plugin_sdk::TimedTrajectory {
    let start = robot.driver.state().unwrap().tcp;
    let samples = path(
        start,
        &[
            ([0.45, 0.1, 0.15], 0.0, -1.0, 2.0),
            ([0.45, 0.1, 0.025], 0.0, -1.0, 1.5),
            ([0.45, 0.1, 0.225], 0.0, -1.0, 1.5),
        ],
    );
    robot.driver.envelope().admit(samples).unwrap()
}

fn tcp_of(robot: &mut Robot) -> Vector3<f64> {
    let tcp = robot.driver.state().unwrap().tcp;
    Vector3::new(tcp[0], tcp[1], tcp[2])
}

#[test]
fn a_stop_mid_motion_ends_it_holds_the_arm_and_refuses_the_next_motion() {
    let mut robot = panda("stop");
    let stopper = robot.stopper();
    reset(&mut robot, Vec::new());
    let trajectory = pick_path(&mut robot);
    let full = std::time::Instant::now();
    robot
        .driver
        .execute(&trajectory, &mut |_| Flow::Continue)
        .unwrap();
    let wall = full.elapsed();
    let end = tcp_of(&mut robot);
    // Stops at five points of the motion, each from a fresh start.
    for (i, fraction) in [0.1, 0.3, 0.5, 0.7, 0.9].into_iter().enumerate() {
        reset(&mut robot, Vec::new());
        stopper.clear();
        let trajectory = pick_path(&mut robot);
        let asker = stopper.clone();
        let delay = wall.mul_f64(fraction);
        let thread = std::thread::spawn(move || {
            std::thread::sleep(delay);
            asker.request("test");
        });
        let result = robot.driver.execute(&trajectory, &mut |_| Flow::Continue);
        thread.join().unwrap();
        let Err(error) = result else {
            // The motion finished before the stop came (a loaded machine): nothing to see.
            continue;
        };
        assert_eq!(error.kind, drom_plugin_sdk::ErrorKind::Cancelled, "{error}");
        let record = robot.driver.inner().last_stop().unwrap().clone();
        assert!(record.during_motion, "stop {i}");
        // Held: the arm stays where it stopped, short of the motion's end.
        let stopped = tcp_of(&mut robot);
        robot
            .driver
            .query(&serde_json::json!({"wait_s": 1.0}))
            .unwrap();
        let later = tcp_of(&mut robot);
        assert!(
            (later - stopped).norm() < 0.003,
            "stop {i}: the arm drifted {:.1} mm after stopping",
            (later - stopped).norm() * 1e3
        );
        assert!(
            (stopped - end).norm() > 0.005,
            "stop {i}: it reached the end"
        );
        // Nothing moves until the stop is cleared (the next command).
        let from_here = pick_path(&mut robot);
        let refused = robot
            .driver
            .execute(&from_here, &mut |_| Flow::Continue)
            .unwrap_err();
        assert!(refused.message.contains("no motion runs"), "{refused}");
        assert_eq!(tcp_of(&mut robot), later);
    }
}
