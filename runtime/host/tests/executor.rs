//! The executor between skill calls, on the kinematic example driver with the Panda's
//! URDF: where the hand is when the model is asked for a motion.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use drom_core::robot::{PluginUse, load_robot, load_robots};
use drom_core::skill::load_skill;
use drom_core::{Pose, Waypoint};
use drom_host::executor::RobotExecutor;
use drom_host::plugin::SearchPath;
use drom_host::robot::Robot;
use drom_script::{Executor, SkillCall};

fn root() -> PathBuf {
    PathBuf::from(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

/// The Panda's description driven by the example plugin, its TCP starting at `tcp`, seeing
/// a red cube at `cube` (`x, y, z, yaw°`).
fn panda(tcp: [f64; 7], cube: [f64; 4]) -> Robot {
    panda_seeing(
        tcp,
        serde_json::json!([{"id": "red", "type": "cube", "pose": cube}]),
    )
}

/// The Panda's description driven by the example plugin, its TCP at `tcp`, seeing `objects`
/// (the example perception's `objects` config).
fn panda_seeing(tcp: [f64; 7], objects: serde_json::Value) -> Robot {
    panda_driven(serde_json::json!({"robot": "panda", "tcp": tcp}), objects)
}

/// The Panda's description driven by the example plugin with `driver` as its config.
fn panda_driven(driver: serde_json::Value, objects: serde_json::Value) -> Robot {
    let mut spec = load_robot(&root().join("robots/panda/robot.yaml")).unwrap();
    let yaml = |v: serde_json::Value| serde_yaml::to_value(v).unwrap();
    spec.driver = Some(PluginUse {
        plugin: "example".to_string(),
        config: yaml(driver),
    });
    spec.perception = Some(PluginUse {
        plugin: "example".to_string(),
        config: yaml(serde_json::json!({ "objects": objects })),
    });
    Robot::open(&spec, &SearchPath(vec![common::plugin_dir().clone()])).unwrap()
}

fn skill(id: &str) -> drom_core::skill::Skill {
    let robots = load_robots(&root().join("robots"));
    let mut skill = load_skill(&root().join("skills").join(id), &robots).unwrap();
    // The example driver answers no state questions, so no success check can run on it.
    skill.folder = root().join("skills").join("no success check here");
    skill
}

/// A source that remembers the start it was given and answers with a 2 cm rise from it.
fn recording_source(starts: Arc<Mutex<Vec<Waypoint>>>) -> drom_host::executor::CandidateSource {
    Box::new(move |_call, _scene, start| {
        starts.lock().unwrap().push(*start);
        let pose = start.pose();
        let rise = (0..=10)
            .map(|k| {
                Waypoint::from_pose(
                    &pose.translated([0.0, 0.0, 0.002 * k as f64]),
                    start.gripper(),
                )
            })
            .collect();
        Ok(vec![rise])
    })
}

fn call(skill: &str, object: &str) -> SkillCall {
    SkillCall {
        skill: skill.to_string(),
        args: vec![object.to_string()],
        line: 1,
        step: 1,
    }
}

fn down(position: [f64; 3]) -> [f64; 7] {
    [position[0], position[1], position[2], 1.0, 0.0, 0.0, 0.0]
}

fn assert_inside(skill: &drom_core::skill::Skill, cube: [f64; 4], start: &Pose) {
    let objects = [drom_core::ObjectPose {
        position: [cube[0], cube[1], cube[2]],
        yaw_rad: cube[3].to_radians(),
    }];
    let nearest = skill.nearest_start(&objects, start).unwrap();
    assert!(
        nearest.distance_m(start) < 2e-3 && nearest.angle_rad(start) < 0.5_f64.to_radians(),
        "the model was asked from {start:?}, outside the start distribution (nearest {nearest:?})"
    );
}

/// Runs `stack_cube("red")` with the hand at `tcp`: the call's detail and the start the
/// model was asked from.
fn stack_from(stack: &drom_core::skill::Skill, tcp: [f64; 7], cube: [f64; 4]) -> (String, Pose) {
    let starts = Arc::new(Mutex::new(Vec::new()));
    let mut executor = RobotExecutor::new(
        panda(tcp, cube),
        vec![stack.clone()],
        recording_source(starts.clone()),
    )
    .unwrap();
    let scene = executor.scene();
    let outcome = executor
        .execute(&call("stack_cube", "red"), &scene)
        .unwrap();
    let start = starts.lock().unwrap()[0].pose();
    (outcome.detail, start)
}

#[test]
fn a_hand_outside_the_skills_start_region_is_moved_into_it_first() {
    let stack = skill("stack_cube");
    let cube = [0.40, 0.0, 0.025, 30.0];
    // 6 cm below stack_cube's start region, as a pick that lifted little leaves it.
    let low = down([0.40, 0.05, 0.08]);
    let (detail, start) = stack_from(&stack, low, cube);
    assert!(detail.starts_with("moved"), "{detail}");
    assert!(
        start.position.z >= 0.14 - 1e-3,
        "asked from z {}",
        start.position.z
    );
    assert_inside(&stack, cube, &start);
}

/// The TCP (x y z qx qy qz qw) at the centre of `skill`'s start region, oriented as its
/// first demo starts.
fn hand_at_start_region_centre(skill: &drom_core::skill::Skill) -> [f64; 7] {
    let region = skill.spec.augmentation.start.region.unwrap();
    let centre: Vec<f64> = (0..3)
        .map(|i| 0.5 * (region.min[i] + region.max[i]))
        .collect();
    let demo_start = skill.demo_start(0, &[]).unwrap();
    let q = demo_start.orientation.quaternion();
    [centre[0], centre[1], centre[2], q.i, q.j, q.k, q.w]
}

#[test]
fn a_hand_inside_the_start_region_starts_where_it_is() {
    let stack = skill("stack_cube");
    let cube = [0.40, 0.0, 0.025, 30.0];
    let tcp = hand_at_start_region_centre(&stack);
    let (detail, start) = stack_from(&stack, tcp, cube);
    assert!(!detail.contains("moved"), "{detail}");
    assert!(
        start.distance_m(&Pose::from_xyz_quat(
            [tcp[0], tcp[1], tcp[2]],
            [tcp[3], tcp[4], tcp[5], tcp[6]]
        )) < 1e-9
    );
}

/// A source whose first draw only reaches far out of the Panda's reach and whose later
/// draws rise 2 cm: how many times it was asked.
fn out_of_reach_first(asked: Arc<Mutex<usize>>) -> drom_host::executor::CandidateSource {
    Box::new(move |_call, _scene, start| {
        let mut count = asked.lock().unwrap();
        *count += 1;
        let pose = start.pose();
        let (step, n) = if *count == 1 { (0.2, 10) } else { (0.002, 10) };
        let path = (0..=n)
            .map(|k| {
                Waypoint::from_pose(
                    &pose.translated([step * k as f64, 0.0, 0.0]),
                    start.gripper(),
                )
            })
            .collect();
        Ok(vec![path])
    })
}

#[test]
fn a_call_draws_again_when_no_candidate_is_feasible() {
    let stack = skill("stack_cube");
    let cube = [0.40, 0.0, 0.025, 30.0];
    let demo_start = stack.demo_start(0, &[]).unwrap();
    let q = demo_start.orientation.quaternion();
    let p = demo_start.position;
    let tcp = [p.x, p.y, p.z, q.i, q.j, q.k, q.w];

    let asked = Arc::new(Mutex::new(0));
    let mut executor = RobotExecutor::new(
        panda(tcp, cube),
        vec![stack.clone()],
        out_of_reach_first(asked.clone()),
    )
    .unwrap();
    let scene = executor.scene();
    let outcome = executor
        .execute(&call("stack_cube", "red"), &scene)
        .unwrap();
    assert!(outcome.success, "{}", outcome.detail);
    assert!(
        outcome.detail.contains("candidate 2 of 2"),
        "{}",
        outcome.detail
    );
    assert_eq!(*asked.lock().unwrap(), 2);

    // One draw only: the out-of-reach candidate is all there is.
    let asked = Arc::new(Mutex::new(0));
    let mut executor = RobotExecutor::new(
        panda(tcp, cube),
        vec![stack],
        out_of_reach_first(asked.clone()),
    )
    .unwrap()
    .with_draws(1);
    let scene = executor.scene();
    let refused = executor.execute(&call("stack_cube", "red"), &scene);
    let text = match refused {
        Err(error) => error.to_string(),
        Ok(outcome) => {
            assert!(!outcome.success, "{}", outcome.detail);
            outcome.detail
        }
    };
    assert!(text.contains("in 1 draw:"), "{text}");
    assert_eq!(*asked.lock().unwrap(), 1);
}

#[test]
fn a_second_cube_for_the_drawer_is_planned_beside_the_first() {
    let place = skill("place_in_drawer");
    let tcp = hand_at_start_region_centre(&place);
    let drawer = [0.68, 0.0, 0.12, 180.0];
    // Where the demos let go (7 cm in front of the closed handle, towards the robot),
    // a cube already lies.
    let objects = serde_json::json!([
        {"id": "drawer", "type": "drawer", "pose": drawer},
        {"id": "blue", "type": "cube", "pose": [0.61, 0.01, 0.065, 0.0]},
    ]);
    let robot = panda_seeing(tcp, objects);
    let asked = Arc::new(Mutex::new(Vec::new()));
    let record = asked.clone();
    let mut rise = recording_source(Arc::new(Mutex::new(Vec::new())));
    let source: drom_host::executor::CandidateSource = Box::new(move |call, scene, start| {
        record
            .lock()
            .unwrap()
            .push(scene.find("drawer").unwrap().pose);
        rise(call, scene, start)
    });
    let mut executor = RobotExecutor::new(robot, vec![place], source).unwrap();
    let scene = executor.scene();
    let call = SkillCall {
        skill: "place_in_drawer".to_string(),
        args: Vec::new(),
        line: 1,
        step: 1,
    };
    let outcome = executor.execute(&call, &scene).unwrap();
    assert!(
        outcome.detail.contains("letting go at spot 2 of"),
        "{}",
        outcome.detail
    );
    let planned = asked.lock().unwrap()[0];
    // Spot 2 lies 6.5 cm deeper in the drawer: the drawer is planned 6.5 cm further out.
    assert!((planned.position[0] - 0.745).abs() < 1e-9, "{planned:?}");
    assert!(planned.position[1].abs() < 1e-9, "{planned:?}");
    // The scene itself is not moved.
    assert_eq!(
        executor.scene().find("drawer").unwrap().pose.position[0],
        0.68
    );
}

#[test]
fn a_skill_of_another_robot_is_refused_before_anything_moves() {
    let button = skill("button");
    let tcp = down([0.4, 0.0, 0.3]);
    let starts = Arc::new(Mutex::new(Vec::new()));
    let mut executor = RobotExecutor::new(
        panda(tcp, [0.40, 0.0, 0.025, 0.0]),
        vec![button],
        recording_source(starts.clone()),
    )
    .unwrap();
    let scene = executor.scene();
    let call = SkillCall {
        skill: "button".to_string(),
        args: Vec::new(),
        line: 1,
        step: 1,
    };
    let text = match executor.execute(&call, &scene) {
        Err(error) => error.to_string(),
        Ok(outcome) => {
            assert!(!outcome.success, "{}", outcome.detail);
            outcome.detail
        }
    };
    assert!(
        text.contains("skill `button` is for the `crx25ia` robot; the attached robot is `panda`"),
        "{text}"
    );
    assert!(
        starts.lock().unwrap().is_empty(),
        "no trajectory was asked for"
    );
}

#[test]
fn after_a_driver_error_mid_motion_the_arm_is_where_it_stopped() {
    let stack = skill("stack_cube");
    let cube = [0.40, 0.0, 0.025, 30.0];
    let tcp = hand_at_start_region_centre(&stack);
    let robot = panda_driven(
        serde_json::json!({"robot": "panda", "tcp": tcp, "fail_once_at_s": 0.05}),
        serde_json::json!([{"id": "red", "type": "cube", "pose": cube}]),
    );
    let starts = Arc::new(Mutex::new(Vec::new()));
    let mut executor =
        RobotExecutor::new(robot, vec![stack], recording_source(starts.clone())).unwrap();
    let before = executor.robot_pose();
    let scene = executor.scene();
    let error = executor
        .execute(&call("stack_cube", "red"), &scene)
        .unwrap_err();
    assert!(error.contains("injected fault"), "{error}");
    // The rise stopped part-way: the executor knows where, before anything is planned.
    let measured = drom_plugin_sdk::Driver::state(&mut executor.robot_mut().driver)
        .unwrap()
        .tcp;
    let after = executor.robot_pose();
    let measured = Pose::from_xyz_quat(
        [measured[0], measured[1], measured[2]],
        [measured[3], measured[4], measured[5], measured[6]],
    );
    assert!(after.distance_m(&measured) < 1e-9);
    assert!(
        after.distance_m(&before) > 1e-4,
        "the arm moved before it stopped"
    );
    // And the next call plans from there.
    let scene = executor.scene();
    executor
        .execute(&call("stack_cube", "red"), &scene)
        .unwrap();
    let second = starts.lock().unwrap()[1].pose();
    assert!(second.distance_m(&measured) < 1e-9);
}
