//! A recording written to an `.rrd` file holds what the crate docs promise, on the
//! timelines they name; bad destinations are clear errors.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::io::BufReader;

use drom_core::{ObjectId, ObjectPose, Pose, Scene, SceneObject, Waypoint};
use drom_host::executor::{Executed, Moment, Observer};
use drom_script::{Outcome, SkillCall};
use drom_viewer::{Recorder, Sink, ViewerError};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

fn scene() -> Scene {
    Scene {
        objects: vec![
            SceneObject {
                id: ObjectId("red".to_string()),
                kind: "cube".to_string(),
                pose: ObjectPose {
                    position: [0.4, 0.0, 0.0],
                    yaw_rad: 0.3,
                },
            },
            SceneObject {
                id: ObjectId("drawer".to_string()),
                kind: "drawer".to_string(),
                pose: ObjectPose {
                    position: [0.6, 0.2, 0.1],
                    yaw_rad: 3.1,
                },
            },
        ],
    }
}

fn moment(scene: &Scene) -> Moment<'_> {
    Moment {
        scene,
        tcp: Pose::from_xyz_quat([0.3, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0]),
        gripper: -1.0,
        arm: vec![[0.0, 0.0, 0.0], [0.0, 0.0, 0.33], [0.3, 0.0, 0.4]],
        picture: None,
    }
}

/// A call that sent a one-second line down to the cube, drawn from three candidates.
fn executed(step: usize, skill: &str, success: bool) -> Executed {
    let line = |dy: f64| -> Vec<Waypoint> {
        (0..=10)
            .map(|k| {
                let s = k as f64 / 10.0;
                Waypoint([0.3 + 0.1 * s, dy, 0.4 - 0.35 * s, 1.0, 0.0, 0.0, 0.0, -1.0])
            })
            .collect()
    };
    let samples = (0..=20)
        .map(|k| {
            let s = k as f64 / 20.0;
            [
                s,
                0.3 + 0.1 * s,
                0.0,
                0.4 - 0.35 * s,
                1.0,
                0.0,
                0.0,
                0.0,
                -1.0,
            ]
        })
        .collect();
    Executed {
        call: SkillCall {
            skill: skill.to_string(),
            args: vec!["red".to_string()],
            line: step,
            step,
        },
        outcome: Outcome {
            success,
            detail: "candidate 1 of 3".to_string(),
            end_pose: None,
        },
        samples,
        candidates: vec![line(0.0), line(0.02), line(-0.02)],
        start_joints: vec![0.0; 7],
    }
}

/// Entity path → the largest `sim_time` (seconds) it was logged at, for every chunk in
/// the file.
fn read(path: &std::path::Path) -> BTreeMap<String, f64> {
    let file = std::fs::File::open(path).expect("the recording exists");
    let mut entities = BTreeMap::new();
    for message in DecoderApp::decode_eager(BufReader::new(file)).expect("an rrd file") {
        let LogMsg::ArrowMsg(_, arrow) = message.expect("decodes") else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
        let latest = chunk
            .timelines()
            .iter()
            .find(|(name, _)| name.as_str() == "sim_time")
            .map_or(-1.0, |(_, column)| {
                column.time_range().max().as_i64() as f64 * 1e-9
            });
        let entry = entities
            .entry(chunk.entity_path().to_string())
            .or_insert(f64::MIN);
        *entry = entry.max(latest);
    }
    entities
}

#[test]
fn an_rrd_file_holds_the_scene_the_candidates_and_the_motion_on_the_sim_timeline() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("runs").join("demo.rrd");
    let scene = scene();
    {
        let mut recorder = Recorder::open("test", &[Sink::File(path.clone())]).expect("opens");
        recorder.start(&moment(&scene));
        let motion = vec![(0.0, vec![[0.0; 3]; 3]), (1.0, vec![[0.1; 3]; 3])];
        recorder.call(&executed(1, "pick_cube", true), &motion, &moment(&scene));
        recorder.call(
            &executed(2, "place_in_drawer", false),
            &motion,
            &moment(&scene),
        );
        recorder
            .flush(std::time::Duration::from_secs(10))
            .expect("flushes");
    }
    let entities = read(&path);
    let names: BTreeSet<&str> = entities.keys().map(String::as_str).collect();
    for expected in [
        "/world/objects/red",
        "/world/objects/drawer",
        "/world/arm",
        "/world/tcp",
        "/world/calls/01_pick_cube/candidates",
        "/world/calls/01_pick_cube/executed",
        "/world/calls/02_place_in_drawer/executed",
        "/gripper",
        "/log",
    ] {
        assert!(names.contains(expected), "no {expected} in {names:?}");
    }
    // Two one-second calls end to end: the hand's last sample is at 2 s of motion.
    let tcp_end = entities["/world/tcp"];
    assert!(
        (tcp_end - 2.0).abs() < 1e-6,
        "tcp last logged at {tcp_end} s"
    );
    // The second call's trajectory starts where the first ended.
    let second = entities["/world/calls/02_place_in_drawer/executed"];
    assert!(
        (second - 1.0).abs() < 1e-6,
        "second call drawn at {second} s"
    );
}

#[test]
fn a_bad_address_or_an_unwritable_file_is_a_clear_error() {
    match Recorder::open("test", &[Sink::Connect("localhost 9876".to_string())]) {
        Err(ViewerError::Address { url, .. }) => assert_eq!(url, "localhost 9876"),
        other => panic!("expected an address error, got {other:?}"),
    }
    let dir = tempfile::tempdir().expect("temp dir");
    // A folder where the file should be.
    match Recorder::open("test", &[Sink::File(dir.path().to_path_buf())]) {
        Err(error @ ViewerError::File { .. }) => {
            assert!(
                error
                    .to_string()
                    .contains(&dir.path().display().to_string())
            )
        }
        other => panic!("expected a file error, got {other:?}"),
    }
}
