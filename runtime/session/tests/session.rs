//! A live session in-process, on copies of six bundled skills and the real MiniLM (which
//! the README's set-up installs): skills added, broken, fixed and removed while it answers,
//! and scripts checked again when they change.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use drom_core::SceneFile;
use drom_language::{ConformalOptions, Encoder};
use drom_session::{
    Answer, Command, Event, EventSink, FineTuneConfig, Home, PlannerChoice, PlannerOptions,
    RequestAnswer, Route, Session, SessionConfig,
};

fn root() -> PathBuf {
    Path::new(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Keeps what the session says on its own.
#[derive(Default)]
struct Collected(Mutex<Vec<Event>>);

impl EventSink for Collected {
    fn event(&self, event: &Event) {
        self.0.lock().unwrap().push(event.clone());
    }
}

/// A skill the bundled set does not have: close_drawer's demos, its own words.
fn write_wave_skill(skills: &Path) -> PathBuf {
    let folder = skills.join("wave_hello");
    copy_dir(&root().join("skills/close_drawer"), &folder);
    let yaml = std::fs::read_to_string(folder.join("skill.yaml"))
        .unwrap()
        .replace("id: close_drawer", "id: wave_hello")
        .replace(
            "description: Push the open drawer fully closed.",
            "description: Wave the gripper to greet a visitor.",
        )
        .replace("query: \"Close the drawer\"", "query: \"Wave hello\"")
        .replace("action: close_drawer", "action: wave_hello")
        .replace("simple: close_drawer", "simple: wave_hello");
    std::fs::write(folder.join("skill.yaml"), yaml).unwrap();
    std::fs::write(
        folder.join("utterances.txt"),
        "wave hello\nwave to the visitor\ngive a friendly wave\nwave goodbye to the guests\n\
         say hi with a wave\ngreet the visitor with a wave\nwave at me\nwave your hand\n\
         do a little wave\nwave to greet everyone\n",
    )
    .unwrap();
    folder
}

fn request(session: &Session, text: &str) -> RequestAnswer {
    match session.answer(text) {
        Answer::Request(answer) => *answer,
        other => panic!("{text}: {other:?}"),
    }
}

fn routed_skill(answer: &RequestAnswer) -> Option<&str> {
    match &answer.scripted.route {
        Route::Skill { step } => Some(step.action.as_str()),
        Route::Planner { .. } => None,
    }
}

fn skill_rows(session: &Session) -> Vec<(String, bool, bool)> {
    match session.answer(":skills") {
        Answer::Command(Command::Skills { skills, .. }) => skills
            .into_iter()
            .map(|s| (s.id, s.routable, s.plannable))
            .collect(),
        other => panic!(":skills: {other:?}"),
    }
}

#[test]
fn a_session_reloads_skills_and_scripts_without_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let skills = dir.path().join("skills");
    for id in [
        "pick_cube",
        "stack_cube",
        "grab_handle",
        "open_drawer",
        "close_drawer",
        "place_in_drawer",
    ] {
        copy_dir(&root().join("skills").join(id), &skills.join(id));
    }
    let scripts = dir.path().join("scripts");
    std::fs::create_dir_all(&scripts).unwrap();
    let installed = Home::from_env();
    let encoder = Encoder::load(&installed.minilm_dir(), &burn::prelude::Device::flex())
        .expect("./run.sh test installs all-MiniLM-L6-v2");
    let config = SessionConfig {
        skills_dir: skills.clone(),
        robots_dir: root().join("robots"),
        scripts_dir: scripts.clone(),
        scene: SceneFile::load(&root().join("scenes/lab.yaml")).unwrap(),
        // Datasets and embedding caches of the test's own.
        home: Home::at(dir.path().join("home")),
        router: ConformalOptions::default(),
        planner: PlannerOptions {
            choice: PlannerChoice::Embedded {
                path: installed.llm_file(),
            },
            examples: 6,
            mode: Default::default(),
        },
        fine_tune: FineTuneConfig {
            budget: Duration::from_secs(10),
            learning_rate: None,
            automatic: false,
            replay: false,
        },
    };
    let sink = Arc::new(Collected::default());
    let (session, ready) = Session::start(config, Arc::new(encoder), None, sink.clone()).unwrap();
    assert_eq!((ready.version, ready.skills), (1, 6), "{ready:?}");
    assert!(ready.errors.is_empty(), "{ready:?}");

    // Routed to the skill or planned (the six skills' thresholds decide): one pick either way.
    let before = request(&session, "pick up the red cube");
    assert!(before.ok, "{before:?}");
    assert!(
        before
            .scripted
            .script
            .as_deref()
            .unwrap()
            .contains("pick_cube(\"red\");"),
        "{before:?}"
    );

    // A new folder becomes routable and plannable.
    let folder = write_wave_skill(&skills);
    let reload = session.reload("command", 0);
    assert_eq!(reload.added, ["wave_hello"], "{reload:?}");
    assert!(
        reload.augmented.contains(&"wave_hello".into()),
        "{reload:?}"
    );
    assert_eq!(reload.version, 2);
    assert!(
        skill_rows(&session).contains(&("wave_hello".into(), true, true)),
        "{:?}",
        skill_rows(&session)
    );
    let routed = request(&session, "please wave hello to our visitor");
    assert_eq!(routed_skill(&routed), Some("wave_hello"), "{routed:?}");
    assert!(
        routed
            .scripted
            .script
            .as_deref()
            .unwrap()
            .contains("wave_hello()"),
        "{routed:?}"
    );

    // A broken skill.yaml is reported with its file; the last good version keeps serving.
    let yaml_path = folder.join("skill.yaml");
    let good = std::fs::read_to_string(&yaml_path).unwrap();
    std::fs::write(
        &yaml_path,
        good.replace("robot: panda", "robot: panda\nspeed: fast"),
    )
    .unwrap();
    let reload = session.reload("command", 0);
    let errors = reload.errors.join("\n");
    assert!(
        errors.contains("skill.yaml") && errors.contains("speed"),
        "{reload:?}"
    );
    assert!(reload.kept.contains_key("wave_hello"), "{reload:?}");
    let still = request(&session, "please wave hello to our visitor");
    assert_eq!(routed_skill(&still), Some("wave_hello"), "{still:?}");

    // Fixed: it reloads without a restart.
    std::fs::write(&yaml_path, &good).unwrap();
    let reload = session.reload("command", 0);
    assert!(reload.errors.is_empty(), "{reload:?}");
    assert!(reload.kept.is_empty(), "{reload:?}");

    // A burst of changes under one skill is one rebuild that names it.
    let utterances = skills.join("pick_cube/utterances.txt");
    let original = std::fs::read_to_string(&utterances).unwrap();
    std::fs::write(&utterances, format!("{original}grab cube number 7\n")).unwrap();
    let events = session.on_changes(&[utterances.clone(), utterances.clone()]);
    let [Event::Reload(reload)] = events.as_slice() else {
        panic!("one rebuild: {events:?}")
    };
    assert_eq!(reload.changed, ["pick_cube"], "{reload:?}");

    // A removed folder leaves routing and planning.
    std::fs::remove_dir_all(&folder).unwrap();
    let events = session.on_changes(&[folder.join("skill.yaml")]);
    let [Event::Reload(reload)] = events.as_slice() else {
        panic!("one rebuild: {events:?}")
    };
    assert_eq!(reload.removed, ["wave_hello"], "{reload:?}");
    assert!(
        skill_rows(&session)
            .iter()
            .all(|(id, ..)| id != "wave_hello"),
        "{:?}",
        skill_rows(&session)
    );
    let after = request(&session, "please wave hello to our visitor");
    assert_ne!(routed_skill(&after), Some("wave_hello"), "{after:?}");

    // A changed script is checked and rerun; a file elsewhere is ignored.
    let script = scripts.join("tidy.rhai");
    std::fs::write(&script, "grab_handle();\nopen_drawer();\n").unwrap();
    let notes = dir.path().join("notes.txt");
    std::fs::write(&notes, "not watched").unwrap();
    let events = session.on_changes(&[script.clone(), notes]);
    let [Event::Script(report)] = events.as_slice() else {
        panic!("one rerun: {events:?}")
    };
    assert!(report.ok, "{report:?}");
    assert_eq!(report.calls.len(), 2, "{report:?}");
    std::fs::write(&script, "grab_handle();\nwave_hello();\n").unwrap();
    let events = session.on_changes(std::slice::from_ref(&script));
    let [Event::Script(report)] = events.as_slice() else {
        panic!("one rerun: {events:?}")
    };
    assert!(!report.ok, "{report:?}");
    assert!(
        report.error.as_deref().unwrap().contains("wave_hello"),
        "{report:?}"
    );
    assert_eq!(report.lines, [2], "{report:?}");

    // Without a checkpoint there is nothing to fine-tune, said as an answer, not a crash.
    let Answer::Failed { error, .. } = session.answer(":train") else {
        panic!(":train without a checkpoint")
    };
    assert!(error.contains("drom train"), "{error}");
    assert!(matches!(
        session.answer(":frobnicate"),
        Answer::Failed { ref error, .. } if error.contains(":help")
    ));
    // Nothing ran in the background.
    assert!(sink.0.lock().unwrap().is_empty());
}
