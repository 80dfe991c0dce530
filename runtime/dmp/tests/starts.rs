//! The start distribution a skill declares (`Skill::nearest_start`) is the one
//! augmentation draws from, on the bundled skills.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use drom_core::Pose;
use drom_core::robot::load_robots;
use drom_core::skill::{Skill, load_skills};
use drom_dmp::{AugmentOptions, augment_skill};
use nalgebra::{UnitQuaternion, Vector3};

fn root() -> PathBuf {
    PathBuf::from(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

fn skills() -> Vec<Skill> {
    let root = root();
    let robots = load_robots(&root.join("robots"));
    let set = load_skills(&root.join("skills"), &robots);
    assert!(set.errors.is_empty(), "{:?}", set.errors);
    set.skills
}

#[test]
fn every_augmented_start_lies_in_the_declared_start_distribution() {
    let root = root();
    let robots = load_robots(&root.join("robots"));
    for mut skill in skills() {
        skill.spec.augmentation.count = 24;
        let workspace = robots
            .robots
            .iter()
            .find(|r| r.id == skill.spec.robot)
            .unwrap()
            .workspace;
        let options = AugmentOptions {
            seed: 11,
            horizon: drom_core::DEFAULT_HORIZON,
        };
        let samples = augment_skill(&skill, &workspace, &options).unwrap();
        for (trajectory, objects) in samples.trajectories.iter().zip(&samples.contexts) {
            let start = trajectory.waypoints()[0].pose();
            let nearest = skill.nearest_start(objects, &start).unwrap();
            assert!(
                nearest.distance_m(&start) < 1e-6 && nearest.angle_rad(&start) < 1e-6,
                "{}: an augmented start {:?} is {:.1} mm, {:.2}° outside",
                skill.spec.id,
                start.position,
                nearest.distance_m(&start) * 1e3,
                nearest.angle_rad(&start).to_degrees()
            );
        }
    }
}

#[test]
fn a_start_outside_is_brought_to_the_regions_edge_and_turned_by_at_most_the_jitter() {
    let skills = skills();
    let stack = skills.iter().find(|s| s.spec.id.0 == "stack_cube").unwrap();
    let region = stack.spec.augmentation.start.region.unwrap();
    let jitter = stack.spec.augmentation.start.jitter_rad;
    let centre = stack.demo_start(0, &[]).unwrap();
    // 10 cm above the region, turned 30° about the vertical.
    let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians());
    let far = Pose {
        position: Vector3::new(0.35, 0.0, region.max[2] + 0.10),
        orientation: turned * centre.orientation,
    };
    let nearest = stack.nearest_start(&[], &far).unwrap();
    assert!((nearest.position.z - region.max[2]).abs() < 1e-9);
    assert!((nearest.position.x - 0.35).abs() < 1e-9 && nearest.position.y.abs() < 1e-9);
    assert!((nearest.angle_rad(&centre) - jitter).abs() < 1e-6);
    // Turned towards the request, not away: what is left is the other 22°.
    assert!((nearest.angle_rad(&far) - (30f64.to_radians() - jitter)).abs() < 1e-6);
}
