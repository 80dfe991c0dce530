//! IK over the bundled robots' URDFs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use drom_core::Pose;
use drom_core::robot::{RobotSpec, load_robot};
use drom_host::kinematics::{Chain, Infeasible};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn robot(id: &str) -> RobotSpec {
    let root = PathBuf::from(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..");
    load_robot(&root.join("robots").join(id).join("robot.yaml")).unwrap()
}

fn chain(robot: &RobotSpec) -> Chain {
    Chain::load(
        robot
            .kinematics
            .as_ref()
            .expect("robot declares kinematics"),
    )
    .unwrap()
}

/// Poses reached by random joint configurations, kept where the TCP is in the
/// workspace above the table, then solved from the home configuration.
fn check_reaches_sampled_poses(id: &str, n: usize) {
    let robot = robot(id);
    let chain = chain(&robot);
    let home = chain
        .inverse(&robot.home, &chain.mid_range())
        .expect("home is reachable");
    assert!(chain.forward(&home).distance_m(&robot.home) < 1e-4);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    let mut attempts = 0;
    while checked < n {
        attempts += 1;
        assert!(
            attempts < 100 * n,
            "too few configurations land in the workspace"
        );
        let q: Vec<f64> = chain
            .joints
            .iter()
            .map(|joint| rng.random_range(joint.lower..joint.upper))
            .collect();
        let target = chain.forward(&q);
        let p = target.position;
        if !robot.workspace.contains([p.x, p.y, p.z]) || p.z < 0.05 {
            continue;
        }
        checked += 1;
        let solved = chain
            .inverse(&target, &home)
            .unwrap_or_else(|error| panic!("{id}: no IK solution for {target:?}: {error:?}"));
        assert!(chain.within_limits(&solved));
        let reached = chain.forward(&solved);
        assert!(
            reached.distance_m(&target) < 1e-3,
            "{id}: {:.2} mm off",
            reached.distance_m(&target) * 1e3
        );
        assert!(reached.angle_rad(&target) < 0.5_f64.to_radians());
    }
}

#[test]
fn panda_ik_reaches_sampled_workspace_poses_within_a_millimetre() {
    check_reaches_sampled_poses("panda", 60);
}

#[test]
fn crx25ia_ik_reaches_sampled_workspace_poses_within_a_millimetre() {
    check_reaches_sampled_poses("crx25ia", 30);
}

#[test]
fn panda_urdf_matches_its_published_geometry() {
    let chain = chain(&robot("panda"));
    assert_eq!(chain.dof(), 7);
    // All joints zero, from Franka's published DH table: the arm stands straight up, the
    // wrist 0.088 m forward, the hand pointing down, so the TCP is below the wrist by the
    // flange (0.107) and the TCP offset (0.1034).
    let zero = chain.forward(&[0.0; 7]);
    assert!(
        (zero.position.x - 0.088).abs() < 1e-9,
        "{:?}",
        zero.position
    );
    assert!(zero.position.y.abs() < 1e-9);
    assert!((zero.position.z - (0.333 + 0.316 + 0.384 - 0.107 - 0.1034)).abs() < 1e-9);
}

#[test]
fn an_unreachable_pose_is_an_error_with_the_distance() {
    let robot = robot("panda");
    let chain = chain(&robot);
    let far = Pose::from_xyz_rpy([1.5, 0.0, 0.3], [std::f64::consts::PI, 0.0, 0.0]);
    let error = chain
        .track(&[robot.home, far], &[0.0, 1.0], &chain.mid_range(), 0.8)
        .unwrap_err();
    match error {
        Infeasible::Unreachable {
            waypoint,
            position_error_mm,
            ..
        } => {
            assert_eq!(waypoint, 1);
            assert!(position_error_mm > 100.0, "{position_error_mm}");
        }
        other => panic!("expected unreachable, got {other}"),
    }
}

#[test]
fn an_unreachable_error_names_the_joints_at_their_limits() {
    let robot = robot("panda");
    let chain = chain(&robot);
    let mut q = chain.mid_range();
    assert!(chain.at_limit(&q).is_empty());
    q[3] = chain.joints[3].upper;
    q[5] = chain.joints[5].lower + 0.005;
    assert_eq!(
        chain.at_limit(&q),
        vec!["panda_joint4=-0.07", "panda_joint6=-0.01"]
    );
    let error = Infeasible::Unreachable {
        waypoint: 16,
        position_error_mm: 8.1,
        orientation_error_deg: 0.8,
        at_limit: chain.at_limit(&q),
    };
    assert_eq!(
        error.to_string(),
        "waypoint 16: unreachable (closest 8.1 mm, 0.8° away; at its limit: panda_joint4=-0.07, panda_joint6=-0.01)"
    );
}

#[test]
fn a_move_too_fast_for_the_joints_is_refused() {
    let robot = robot("panda");
    let chain = chain(&robot);
    let turned = Pose {
        position: robot.home.position,
        orientation: nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 1.2)
            * robot.home.orientation,
    };
    let poses = [robot.home, turned];
    // 1.2 rad of wrist turn in 0.1 s needs 12 rad/s; allowed in 2 s.
    let error = chain
        .track(&poses, &[0.0, 0.1], &chain.mid_range(), 0.8)
        .unwrap_err();
    assert!(matches!(error, Infeasible::JointTooFast { .. }), "{error}");
    assert!(
        chain
            .track(&poses, &[0.0, 2.0], &chain.mid_range(), 0.8)
            .is_ok()
    );
}

#[test]
fn a_path_whose_first_pose_needs_other_joints_than_the_measured_ones_is_refused() {
    use drom_core::Waypoint;
    use drom_host::timing::{TimingOptions, time_waypoints};
    let robot = robot("panda");
    let chain = chain(&robot);
    let home = chain
        .inverse(&robot.home, &chain.mid_range())
        .expect("home is reachable");
    let line = |from: &Pose| -> Vec<Waypoint> {
        (0..5)
            .map(|i| {
                let mut pose = *from;
                pose.position.z += 0.001 * i as f64;
                Waypoint::from_pose(&pose, -1.0)
            })
            .collect()
    };
    let limits = &robot.limits;
    let options = TimingOptions::default();
    // From where the arm is, as it is: timed.
    assert!(time_waypoints(&line(&robot.home), limits, Some((&chain, &home)), &options).is_ok());
    // The arm measured with its elbow 10° past the URDF's limit (a calibration that
    // disagrees with the model): IK keeps the joint inside, so the planned path starts
    // in another configuration than the arm's and would jump.
    let mut beyond = home.clone();
    let elbow = chain
        .joints
        .iter()
        .position(|j| j.name == "panda_joint4")
        .unwrap();
    beyond[elbow] = chain.joints[elbow].upper + 10f64.to_radians();
    // The path starts 2 mm from there (within the start tolerance): solved afresh.
    let here = chain.forward(&beyond).translated([0.0, 0.0, 0.002]);
    let error =
        time_waypoints(&line(&here), limits, Some((&chain, &beyond)), &options).unwrap_err();
    assert!(matches!(error, Infeasible::AwayFromStart { .. }), "{error}");
    assert!(
        error.to_string().contains("from where it is measured"),
        "{error}"
    );
}

/// A 1 cm rise from the Panda's home in `duration` seconds, from rest to rest, as
/// timing would give it.
fn rise(robot: &RobotSpec, duration: f64, n: usize) -> (Vec<Pose>, Vec<f64>) {
    let poses = (0..n)
        .map(|i| {
            // Smoothstep: slow at both ends, as demonstrations are.
            let s = i as f64 / (n - 1) as f64;
            robot
                .home
                .translated([0.0, 0.0, 0.01 * s * s * (3.0 - 2.0 * s)])
        })
        .collect();
    let times = (0..n)
        .map(|i| duration * i as f64 / (n - 1) as f64)
        .collect();
    (poses, times)
}

#[test]
fn a_joint_accelerating_past_its_limit_is_refused_and_a_slower_timing_is_not() {
    let robot = robot("panda");
    let mut chain = chain(&robot);
    let home = chain.inverse(&robot.home, &chain.mid_range()).unwrap();
    let (poses, times) = rise(&robot, 0.1, 6);
    // No acceleration limit: the speeds alone are fine.
    chain.limit_dynamics(&[], &[]).unwrap();
    chain.track(&poses, &times, &home, 0.8).unwrap();
    chain.limit_dynamics(&[1.0; 7], &[]).unwrap();
    let error = chain.track(&poses, &times, &home, 0.8).unwrap_err();
    assert!(
        matches!(error, Infeasible::JointTooAbrupt { order: 2, .. }),
        "{error}"
    );
    assert!(
        error.to_string().contains("acceleration (rad/s²)"),
        "{error}"
    );
    // Ten times slower: a hundredth of the acceleration.
    let slow: Vec<f64> = times.iter().map(|t| 10.0 * t).collect();
    chain.track(&poses, &slow, &home, 0.8).unwrap();
}

#[test]
fn a_joint_jerking_past_its_limit_is_refused() {
    let robot = robot("panda");
    let mut chain = chain(&robot);
    let home = chain.inverse(&robot.home, &chain.mid_range()).unwrap();
    let (poses, times) = rise(&robot, 0.2, 6);
    chain.limit_dynamics(&[], &[2.0; 7]).unwrap();
    // (the chain a robot opens carries the robot file's limits; these replace them)
    let error = chain.track(&poses, &times, &home, 0.8).unwrap_err();
    assert!(
        matches!(error, Infeasible::JointTooAbrupt { order: 3, .. }),
        "{error}"
    );
    assert!(error.to_string().contains("jerk (rad/s³)"), "{error}");
    // The robot's own (Franka's) limits allow it.
    let spec = robot.kinematics.as_ref().unwrap();
    chain
        .limit_dynamics(&spec.max_acceleration_rad_s2, &spec.max_jerk_rad_s3)
        .unwrap();
    chain.track(&poses, &times, &home, 0.8).unwrap();
}

#[test]
fn timing_stretches_a_path_until_its_joints_are_within_acceleration_and_jerk() {
    use drom_core::Waypoint;
    use drom_host::timing::{TimingOptions, time_waypoints};
    let robot = robot("panda");
    let mut chain = chain(&robot);
    let home = chain.inverse(&robot.home, &chain.mid_range()).unwrap();
    let (poses, _) = rise(&robot, 1.0, 6);
    let waypoints: Vec<Waypoint> = poses.iter().map(|p| Waypoint::from_pose(p, -1.0)).collect();
    let options = TimingOptions::default();
    chain.limit_dynamics(&[], &[]).unwrap();
    let free = time_waypoints(&waypoints, &robot.limits, Some((&chain, &home)), &options).unwrap();
    chain.limit_dynamics(&[0.5; 7], &[5.0; 7]).unwrap();
    let limited =
        time_waypoints(&waypoints, &robot.limits, Some((&chain, &home)), &options).unwrap();
    let duration = |samples: &[[f64; 9]]| samples.last().unwrap()[0];
    assert!(
        duration(&limited) > 1.5 * duration(&free),
        "{} s vs {} s",
        duration(&limited),
        duration(&free)
    );
    let times: Vec<f64> = limited.iter().map(|s| s[0]).collect();
    chain.track(&poses, &times, &home, 0.8).unwrap();
    // The Panda file names its limits, and the chain a robot opens carries them.
    let spec = robot.kinematics.as_ref().unwrap();
    assert_eq!(spec.max_acceleration_rad_s2.len(), 7);
    assert_eq!(spec.max_jerk_rad_s3[1], 3750.0);
    let loaded = Chain::load(spec).unwrap();
    assert_eq!(loaded.joints[1].max_acceleration, Some(7.5));
}

#[test]
fn joint_limits_of_the_wrong_length_are_named() {
    let robot = robot("crx25ia");
    let mut chain = chain(&robot);
    let error = chain.limit_dynamics(&[1.0; 7], &[]).unwrap_err();
    assert!(
        error.contains("`limits.joint_acceleration_rad_s2` has 7 values for a chain of 6 joints"),
        "{error}"
    );
}

#[test]
fn the_envelope_refuses_a_trajectory_too_abrupt_for_the_joints_before_the_driver() {
    use drom_host::envelope::{Guarded, SafetyEnvelope};
    use drom_plugin_sdk::testing::FakeDriver;
    use drom_plugin_sdk::{Driver, Flow};
    let robot = robot("panda");
    let mut chain = chain(&robot);
    let home = chain.inverse(&robot.home, &chain.mid_range()).unwrap();
    chain.limit_dynamics(&[1.0; 7], &[]).unwrap();
    let (position, orientation) = (robot.home.position, robot.home.orientation);
    let q = orientation.quaternion();
    let mut fake = FakeDriver::at([position.x, position.y, position.z, q.i, q.j, q.k, q.w]);
    fake.state.joints = home.clone();
    let executed = fake.executed.clone();
    let envelope = SafetyEnvelope {
        workspace: robot.workspace,
        limits: robot.limits,
    };
    let mut guarded = Guarded::new(fake, envelope).with_chain(chain);
    let trajectory = |duration: f64| {
        let (poses, times) = rise(&robot, duration, 6);
        let samples = poses
            .iter()
            .zip(&times)
            .map(|(pose, &t)| {
                let (p, q) = (pose.position, pose.orientation.quaternion());
                [t, p.x, p.y, p.z, q.i, q.j, q.k, q.w, -1.0]
            })
            .collect();
        envelope.admit(samples).unwrap()
    };
    // Within the TCP speed limit (0.1 m/s at most), beyond the joints' acceleration.
    let error = guarded
        .execute(&trajectory(0.15), &mut |_| Flow::Continue)
        .unwrap_err();
    assert!(error.to_string().contains("(joints)"), "{error}");
    assert!(error.to_string().contains("acceleration"), "{error}");
    assert!(executed.lock().unwrap().is_empty());
    guarded
        .execute(&trajectory(3.0), &mut |_| Flow::Continue)
        .unwrap();
    assert_eq!(executed.lock().unwrap().len(), 1);
}
