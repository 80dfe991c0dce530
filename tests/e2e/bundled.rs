//! The bundled skills: they load, have the paper's demo counts, and every demo is
//! reproduced by its DMPs.

use drom_dmp::DemoModel;

use crate::bundled;

/// Table `tab:skill_demos` of the paper.
const DEMO_COUNTS: [(&str, usize); 17] = [
    ("pick_battery", 2),
    ("place_battery", 2),
    ("pick_bottle", 4),
    ("place_bottle", 4),
    ("pick_cup", 4),
    ("pour_liquid", 4),
    ("co_transport", 1),
    ("shelf", 1),
    ("button", 4),
    ("slide", 1),
    ("stir", 1),
    ("pick_cube", 1),
    ("stack_cube", 1),
    ("grab_handle", 2),
    ("open_drawer", 1),
    ("place_in_drawer", 1),
    ("close_drawer", 1),
];

#[test]
fn all_seventeen_skills_load_with_the_papers_demo_counts() {
    let (robots, skills) = bundled();
    assert!(robots.errors.is_empty(), "{:?}", robots.errors);
    assert!(skills.errors.is_empty(), "{:?}", skills.errors);
    assert_eq!(skills.skills.len(), 17);
    for (id, n_demos) in DEMO_COUNTS {
        let skill = skills
            .get(id)
            .unwrap_or_else(|| panic!("{id} is not bundled"));
        assert_eq!(skill.demos.len(), n_demos, "{id}");
        assert!(
            skill.utterances.len() >= 25,
            "{id} has {} utterances",
            skill.utterances.len()
        );
        let expected_robot = if [
            "pick_cube",
            "stack_cube",
            "grab_handle",
            "open_drawer",
            "place_in_drawer",
            "close_drawer",
        ]
        .contains(&id)
        {
            "panda"
        } else {
            "crx25ia"
        };
        assert_eq!(skill.spec.robot, expected_robot, "{id}");
    }
}

#[test]
fn demos_are_30_hz_recordings() {
    let (_, skills) = bundled();
    for skill in &skills.skills {
        for demo in &skill.demos {
            let dt: Vec<f64> = demo
                .samples
                .windows(2)
                .map(|w| w[1].t_s - w[0].t_s)
                .collect();
            assert!(
                dt.iter().all(|d| (d - 1.0 / 30.0).abs() < 1e-3),
                "{}: not 30 Hz",
                demo.path.display()
            );
        }
    }
}

#[test]
fn every_bundled_demo_is_reproduced_within_1_mm_and_half_a_degree() {
    let (_, skills) = bundled();
    for skill in &skills.skills {
        for demo in &skill.demos {
            let model = DemoModel::fit(demo, &skill.spec).unwrap();
            let rollout = model.reproduce();
            let mut sq = 0.0;
            let mut worst_deg: f64 = 0.0;
            for sample in &demo.samples {
                let pose = pose_at(&rollout, sample.t_s);
                sq += pose.distance_m(&sample.pose).powi(2);
                worst_deg = worst_deg.max(pose.angle_rad(&sample.pose).to_degrees());
            }
            let rmse_mm = (sq / demo.samples.len() as f64).sqrt() * 1e3;
            assert!(
                rmse_mm < 1.0,
                "{}: position RMSE {rmse_mm:.3} mm",
                demo.path.display()
            );
            assert!(
                worst_deg < 0.5,
                "{}: orientation error {worst_deg:.3}°",
                demo.path.display()
            );
        }
    }
}

/// The rollout's pose at time `t`, interpolated between its recorded steps.
fn pose_at(rollout: &[(f64, drom_core::Waypoint)], t: f64) -> drom_core::Pose {
    let k = rollout
        .partition_point(|(time, _)| *time <= t)
        .clamp(1, rollout.len() - 1);
    let ((t0, a), (t1, b)) = (rollout[k - 1], rollout[k]);
    let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    let (a, b) = (a.pose(), b.pose());
    drom_core::Pose {
        position: a.position.lerp(&b.position, s),
        orientation: a.orientation.slerp(&b.orientation, s),
    }
}

#[test]
fn multi_demo_skills_show_different_approach_directions() {
    // The bottle's handle at four orientations needs four approach directions: the tool's
    // pointing axis at the grasp differs by roughly 90° from one demo to the next.
    let (_, skills) = bundled();
    let bottle = skills.get("pick_bottle").unwrap();
    let grasp_axes: Vec<nalgebra::Vector3<f64>> = bottle
        .demos
        .iter()
        .map(|demo| {
            let close = demo.samples.iter().position(|s| s.gripper > 0.0).unwrap();
            demo.samples[close].pose.orientation * nalgebra::Vector3::z()
        })
        .collect();
    for i in 0..4 {
        for j in i + 1..4 {
            let angle = grasp_axes[i].angle(&grasp_axes[j]).to_degrees();
            assert!(
                angle > 45.0,
                "demos {i} and {j} approach within {angle:.0}°"
            );
        }
    }
}

#[test]
fn the_complete_example_in_skills_readme_is_valid_and_is_pick_cube() {
    let readme = std::fs::read_to_string(crate::root().join("skills/README.md")).unwrap();
    let section = readme.split("### A complete example").nth(1).unwrap();
    let yaml = section
        .split("```yaml\n")
        .nth(1)
        .unwrap()
        .split("```")
        .next()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    crate::copy_skills(dir.path(), &["pick_cube"]);
    std::fs::write(dir.path().join("pick_cube/skill.yaml"), yaml).unwrap();
    let (robots, skills) = bundled();
    let from_readme = drom_core::skill::load_skill(&dir.path().join("pick_cube"), &robots).unwrap();
    assert_eq!(from_readme.spec, skills.get("pick_cube").unwrap().spec);
}
