//! Augmentation of the bundled skills: shares, validity, generalisation, determinism.

use drom_core::robot::Aabb;
use drom_dmp::{AugmentOptions, DmpError, augment_skill};

use crate::bundled;

fn options(seed: u64) -> AugmentOptions {
    AugmentOptions { seed, horizon: 64 }
}

#[test]
fn a_four_demo_skill_gets_75_samples_from_each_demo() {
    let (robots, skills) = bundled();
    let skill = skills.get("pick_bottle").unwrap();
    let samples = augment_skill(
        skill,
        &robots.get("crx25ia").unwrap().workspace,
        &options(7),
    )
    .unwrap();
    assert_eq!(samples.trajectories.len(), 300);
    for demo in 0..4 {
        assert_eq!(
            samples.demo_index.iter().filter(|&&d| d == demo).count(),
            75,
            "demo {demo}"
        );
    }
    // Each demo's share covers its own mode of the bottle's yaw (0, 90, 180, 270 ± 30°).
    for (objects, &demo) in samples.contexts.iter().zip(&samples.demo_index) {
        let yaw = objects[0].yaw_rad.to_degrees();
        let centre = 90.0 * demo as f64;
        assert!(
            (yaw - centre).abs() <= 30.0 + 1e-9,
            "demo {demo}: yaw {yaw}"
        );
    }
}

#[test]
fn augmented_trajectories_are_valid_and_grasp_where_the_cube_is() {
    let (robots, skills) = bundled();
    let skill = skills.get("pick_cube").unwrap();
    let workspace = robots.get("panda").unwrap().workspace;
    let samples = augment_skill(skill, &workspace, &options(11)).unwrap();
    assert_eq!(samples.trajectories.len(), 300);
    for (trajectory, objects) in samples.trajectories.iter().zip(&samples.contexts) {
        assert_eq!(trajectory.len(), 64);
        assert_eq!(trajectory.gripper_pattern(), vec![-1, 1]);
        assert!(
            trajectory
                .waypoints()
                .iter()
                .all(|w| workspace.contains([w.0[0], w.0[1], w.0[2]]))
        );
        // At the waypoint where the gripper closes the TCP is at the cube's centre and
        // turned like the cube (modulo its 90° symmetry).
        let close = trajectory
            .waypoints()
            .iter()
            .position(|w| w.gripper() > 0.0)
            .unwrap();
        let grasp = trajectory.waypoints()[close].pose();
        let cube = objects[0];
        let horizontal = ((grasp.position.x - cube.position[0]).powi(2)
            + (grasp.position.y - cube.position[1]).powi(2))
        .sqrt();
        assert!(horizontal < 0.004, "grasp {horizontal:.4} m from the cube");
        assert!(
            (grasp.position.z - (cube.position[2] + 0.025)).abs() < 0.004,
            "grasp height {:.4} for a cube at {:.4}",
            grasp.position.z,
            cube.position[2]
        );
        let tool_x = grasp.orientation * nalgebra::Vector3::x();
        let tool_yaw = tool_x.y.atan2(tool_x.x).to_degrees();
        let diff = (tool_yaw - cube.yaw_rad.to_degrees()).rem_euclid(90.0);
        assert!(
            diff.min(90.0 - diff) < 2.0,
            "tool yaw {tool_yaw:.1}° vs cube {:.1}°",
            cube.yaw_rad.to_degrees()
        );
    }
}

#[test]
fn same_seed_same_trajectories_other_seed_others() {
    let (robots, skills) = bundled();
    let skill = skills.get("stir").unwrap();
    let workspace = robots.get("crx25ia").unwrap().workspace;
    let a = augment_skill(skill, &workspace, &options(3)).unwrap();
    let b = augment_skill(skill, &workspace, &options(3)).unwrap();
    let c = augment_skill(skill, &workspace, &options(4)).unwrap();
    assert_eq!(a.trajectories, b.trajectories);
    assert_eq!(a.contexts, b.contexts);
    assert_ne!(a.trajectories, c.trajectories);
}

#[test]
fn leaving_the_workspace_is_rejected_and_redrawn() {
    let (robots, skills) = bundled();
    let skill = skills.get("pick_cube").unwrap();
    let mut workspace = robots.get("panda").unwrap().workspace;
    workspace.max[0] = 0.45; // cubes beyond x = 0.45 cannot be reached any more
    let samples = augment_skill(skill, &workspace, &options(7)).unwrap();
    assert_eq!(samples.trajectories.len(), 300);
    assert!(samples.rejections.workspace > 0);
    assert!(
        samples
            .trajectories
            .iter()
            .all(|t| t.waypoints().iter().all(|w| w.0[0] <= 0.45))
    );

    let nowhere = Aabb {
        min: [0.0; 3],
        max: [0.01; 3],
    };
    match augment_skill(skill, &nowhere, &options(7)) {
        Err(DmpError::Exhausted {
            skill,
            attempts,
            last_reason,
            ..
        }) => {
            assert_eq!(skill, "pick_cube");
            assert_eq!(attempts, 50);
            assert!(last_reason.contains("workspace"), "{last_reason}");
        }
        other => panic!("expected an exhausted augmentation, got {other:?}"),
    }
}
