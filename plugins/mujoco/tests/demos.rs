//! Every Panda demo, replayed in MuJoCo with its own timing, must pass its skill's
//! `success.rhai`: the demos are what the whole pipeline learns from.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use drom_core::robot::load_robots;
use drom_core::skill::load_skills;
use drom_host::robot::Robot;
use drom_host::rollout::SimSkill;

use common::{in_world, root, search};

#[test]
fn every_panda_demo_succeeds_in_simulation() {
    let robots = load_robots(&root().join("robots"));
    assert!(robots.errors.is_empty(), "{:?}", robots.errors);
    let skills = load_skills(&root().join("skills"), &robots);
    assert!(skills.errors.is_empty(), "{:?}", skills.errors);
    let mut spec = robots.get("panda").unwrap().clone();
    in_world(&mut spec, "demos");
    // Raw recordings carry the sensor's jitter (0.2 mm, 0.03° at 30 Hz), whose finite
    // differences exceed the Panda's joint acceleration limits; no skill executes a raw
    // demo (its DMP smooths it), so this replay checks the demos' physics without them.
    if let Some(kinematics) = spec.kinematics.as_mut() {
        kinematics.max_acceleration_rad_s2.clear();
        kinematics.max_jerk_rad_s3.clear();
    }
    let mut robot = Robot::open(&spec, search()).unwrap();
    let mut failures = Vec::new();
    let mut replayed = 0;
    for skill in skills.skills.iter().filter(|s| s.spec.robot == "panda") {
        let sim = SimSkill::new(skill).unwrap();
        for demo in &skill.demos {
            let first = demo.samples[0];
            let [qx, qy, qz, qw] = first.pose.quat_xyzw();
            let p = first.pose.position;
            let start = [p.x, p.y, p.z, qx, qy, qz, qw];
            let (ids, before) = sim
                .reset(&mut robot, &demo.objects, start, first.gripper, 0)
                .unwrap();
            let samples: Vec<[f64; 9]> = demo
                .samples
                .iter()
                .map(|s| {
                    let [qx, qy, qz, qw] = s.pose.quat_xyzw();
                    let p = s.pose.position;
                    [s.t_s - first.t_s, p.x, p.y, p.z, qx, qy, qz, qw, s.gripper]
                })
                .collect();
            let trajectory = robot
                .driver
                .envelope()
                .admit(samples)
                .unwrap_or_else(|violation| {
                    panic!(
                        "{}/{}: refused by the envelope: {violation}",
                        skill.spec.id, demo.name
                    )
                });
            let outcome = sim.run(&mut robot, ids, &before, &trajectory).unwrap();
            replayed += 1;
            if !outcome.success() {
                let tracking = outcome
                    .report
                    .as_ref()
                    .map_or(f64::NAN, |r| r.max_tracking_error_m);
                failures.push(format!(
                    "{}/{}: {:?} (max tracking error {:.1} mm)",
                    skill.spec.id,
                    demo.name,
                    outcome.verdict,
                    tracking * 1e3
                ));
            }
        }
    }
    assert_eq!(replayed, 7, "six Panda skills, grab_handle has two demos");
    assert!(
        failures.is_empty(),
        "demos that fail in simulation:\n{}",
        failures.join("\n")
    );
}
