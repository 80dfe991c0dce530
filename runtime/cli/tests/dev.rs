//! `drom dev` driven like a program would: requests on stdin, JSON lines back, files
//! written to its skills and scripts folders while it runs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code: a failure should stop the test.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;

use common::{copy_dir, root, use_installed_models};

struct Session {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<Value>,
}

impl Session {
    fn start(home: &Path, skills: &Path, scripts: &Path) -> Session {
        Session::start_with(home, skills, scripts, &[])
    }

    fn start_with(home: &Path, skills: &Path, scripts: &Path, extra: &[&str]) -> Session {
        let mut command = Command::new(env!("CARGO_BIN_EXE_drom"));
        command
            .arg("--skills")
            .arg(skills)
            .arg("--robots")
            .arg(root().join("robots"))
            .arg("--json")
            .arg("dev")
            .arg("--scene")
            .arg(root().join("scenes/lab.yaml"))
            .arg("--scripts")
            .arg(scripts)
            .arg("--debounce-ms")
            .arg("300")
            .args(extra)
            .env("DROM_HOME", home)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        use_installed_models(&mut command);
        let mut child = command.spawn().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                let value: Value = serde_json::from_str(&line)
                    .unwrap_or_else(|e| panic!("not a JSON line: {line}: {e}"));
                if tx.send(value).is_err() {
                    break;
                }
            }
        });
        let stdin = child.stdin.take();
        Session {
            child,
            stdin,
            lines: rx,
        }
    }

    /// The next line that satisfies `wanted`, skipping others; panics after `within`.
    fn next(&self, within: Duration, what: &str, mut wanted: impl FnMut(&Value) -> bool) -> Value {
        let deadline = Instant::now() + within;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(value) if wanted(&value) => return value,
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout) => panic!("no {what} within {within:?}"),
                Err(RecvTimeoutError::Disconnected) => panic!("the session ended before {what}"),
            }
        }
    }

    /// Every line that arrives within `quiet`.
    fn drain(&self, quiet: Duration) -> Vec<Value> {
        let mut out = Vec::new();
        while let Ok(value) = self.lines.recv_timeout(quiet) {
            out.push(value);
        }
        out
    }

    fn send(&mut self, line: &str) {
        let stdin = self.stdin.as_mut().unwrap();
        writeln!(stdin, "{line}").unwrap();
        stdin.flush().unwrap();
    }

    /// Sends a request or command and returns its answer (events in between are skipped).
    fn ask(&mut self, line: &str) -> Value {
        self.send(line);
        self.next(Duration::from_secs(60), line, |v| v.get("event").is_none())
    }

    fn reload(&self) -> Value {
        self.next(Duration::from_secs(60), "a reload event", |v| {
            v["event"] == "reload"
        })
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        drop(self.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
    }
}

fn skill_ids(answer: &Value) -> Vec<String> {
    answer["skills"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap().to_string())
        .collect()
}

/// A skill the bundled set does not have: close_drawer's demos, its own words.
/// A one-epoch checkpoint of the tiny test config for the skills in `skills`, in `home`.
fn train_tiny_checkpoint(home: &Path, skills: &Path) {
    let mut train = Command::new(env!("CARGO_BIN_EXE_drom"));
    train
        .arg("--skills")
        .arg(skills)
        .arg("--robots")
        .arg(root().join("robots"))
        .args(["train", "--epochs", "1", "--no-replay", "--config"])
        .arg(root().join("tests/data/diffusion_tiny.yaml"))
        .env("DROM_HOME", home);
    use_installed_models(&mut train);
    let trained = train.output().unwrap();
    assert!(
        trained.status.success(),
        "{}",
        String::from_utf8_lossy(&trained.stderr)
    );
}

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

/// What a session does is tested in-process (`runtime/session/tests/session.rs`); this
/// test drives the binary: the watcher, the debounce and the JSON lines.
#[test]
fn a_session_watches_its_folders_and_answers_in_json_lines() {
    let dir = tempfile::tempdir().unwrap();
    let skills = dir.path().join("skills");
    for id in ["pick_cube", "grab_handle", "open_drawer"] {
        copy_dir(&root().join("skills").join(id), &skills.join(id));
    }
    let scripts = dir.path().join("scripts");
    std::fs::create_dir_all(&scripts).unwrap();
    let mut session = Session::start(&dir.path().join("home"), &skills, &scripts);
    let ready = session.next(Duration::from_secs(120), "ready", |v| v["event"] == "ready");
    assert_eq!(ready["skills"], 3, "{ready}");
    assert_eq!(ready["watching"].as_array().unwrap().len(), 3, "{ready}");
    let listed = session.ask(":skills");
    assert_eq!(
        skill_ids(&listed),
        ["grab_handle", "open_drawer", "pick_cube"],
        "{listed}"
    );
    // Routed to the skill or planned (the three skills' thresholds decide): one pick either way.
    let answer = session.ask("pick up the red cube");
    assert!(
        answer["route"] == "skill" || answer["route"] == "planner",
        "{answer}"
    );
    assert!(
        answer["script"]
            .as_str()
            .unwrap()
            .contains("pick_cube(\"red\");"),
        "{answer}"
    );
    assert_eq!(answer["ok"], true, "{answer}");

    // Ten saves within 100 ms are one rebuild.
    let utterances = skills.join("pick_cube/utterances.txt");
    let original = std::fs::read_to_string(&utterances).unwrap();
    let started = Instant::now();
    for i in 0..10 {
        std::fs::write(&utterances, format!("{original}grab cube number {i}\n")).unwrap();
    }
    assert!(started.elapsed() < Duration::from_millis(100));
    let event = session.reload();
    assert_eq!(
        event["changed"],
        serde_json::json!(["pick_cube"]),
        "{event}"
    );
    let later = session.drain(Duration::from_secs(2));
    assert!(
        later.iter().all(|v| v["event"] != "reload"),
        "a second rebuild after one burst: {later:?}"
    );

    // A script saved into the scripts folder is checked and rerun.
    std::fs::write(
        scripts.join("tidy.rhai"),
        "grab_handle();\nopen_drawer();\n",
    )
    .unwrap();
    let event = session.next(Duration::from_secs(30), "a script event", |v| {
        v["event"] == "script"
    });
    assert_eq!(event["ok"], true, "{event}");
    assert_eq!(event["calls"].as_array().unwrap().len(), 2, "{event}");
    let failed = session.ask(":run no/such/script.rhai");
    assert_eq!(failed["command"], "run", "{failed}");
    assert_eq!(failed["ok"], false, "{failed}");
}

#[test]
fn run_watch_reruns_a_script_on_save() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("watched.rhai");
    std::fs::write(&script, "grab_handle();\nopen_drawer();\n").unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_drom"))
        .arg("--skills")
        .arg(root().join("skills"))
        .arg("--robots")
        .arg(root().join("robots"))
        .arg("--json")
        .arg("run")
        .arg("--watch")
        .arg(&script)
        .arg("--scene")
        .arg(root().join("scenes/lab.yaml"))
        .env("DROM_HOME", dir.path().join("home"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx
                .send(serde_json::from_str::<Value>(&line).unwrap())
                .is_err()
            {
                break;
            }
        }
    });
    let first = rx.recv_timeout(Duration::from_secs(60)).unwrap();
    assert_eq!(first["calls"].as_array().unwrap().len(), 2, "{first}");
    // Let the watcher settle before the edit.
    std::thread::sleep(Duration::from_millis(300));
    std::fs::write(
        &script,
        "grab_handle();\nopen_drawer();\npick_cube(\"red\");\n",
    )
    .unwrap();
    let second = rx.recv_timeout(Duration::from_secs(60));
    let _ = child.kill();
    let _ = child.wait();
    let second = second.expect("no rerun after the save");
    assert_eq!(second["ok"], true, "{second}");
    assert_eq!(second["calls"].as_array().unwrap().len(), 3, "{second}");
}

#[test]
fn a_new_skill_is_learned_in_the_background_and_its_checkpoint_swapped_in() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let skills = dir.path().join("skills");
    for id in ["pick_cube", "button"] {
        copy_dir(&root().join("skills").join(id), &skills.join(id));
    }
    let scripts = dir.path().join("scripts");
    std::fs::create_dir_all(&scripts).unwrap();
    // A tiny checkpoint of the two skills, for the session to fine-tune.
    train_tiny_checkpoint(&home, &skills);

    let mut session = Session::start_with(
        &home,
        &skills,
        &scripts,
        &[
            "--no-replay",
            "--train-budget",
            "120s",
            "--train-learning-rate",
            "1e-4",
        ],
    );
    session.next(Duration::from_secs(120), "ready", |v| v["event"] == "ready");
    let status = session.ask(":status");
    assert_eq!(status["untrained"], serde_json::json!([]), "{status}");

    write_wave_skill(&skills);
    let event = session.reload();
    assert_eq!(event["added"], serde_json::json!(["wave_hello"]), "{event}");
    assert_eq!(
        event["training"]["skills"],
        serde_json::json!(["wave_hello"]),
        "{event}"
    );

    // Until the checkpoint knows it, a request for it says so, with the time left.
    session.send("wave hello to the visitor");
    let mut learned_first = false;
    let answer = session.next(Duration::from_secs(60), "the answer", |v| {
        learned_first |= v["event"] == "trained";
        v.get("event").is_none()
    });
    assert!(
        answer["script"].as_str().unwrap().contains("wave_hello("),
        "{answer}"
    );
    if !learned_first {
        assert_eq!(answer["model"]["status"], "being learned", "{answer}");
        assert!(
            answer["model"]["eta_s"].as_f64().unwrap() >= 0.0,
            "{answer}"
        );
        let done = session.next(Duration::from_secs(300), "the trained event", |v| {
            v["event"] == "trained" || v["event"] == "training_failed"
        });
        assert_eq!(done["event"], "trained", "{done}");
        assert_eq!(done["skills"], serde_json::json!(["wave_hello"]), "{done}");
    }
    let status = session.ask(":status");
    assert_eq!(status["untrained"], serde_json::json!([]), "{status}");
    assert_eq!(status["training"]["finished"], true, "{status}");
    let model = home.join("models/diffusion");
    assert!(model.join("default/manifest.json").is_file());
    assert!(model.join("default.previous/manifest.json").is_file());
    // The two skills it knew stay with the network that learned them.
    let manifest: Value = serde_json::from_str(
        &std::fs::read_to_string(model.join("default/manifest.json")).unwrap(),
    )
    .unwrap();
    let served = &manifest["served_by"][0];
    assert_eq!(
        served["skills"],
        serde_json::json!(["button", "pick_cube"]),
        "{manifest}"
    );
    let network = model.join("default").join(served["dir"].as_str().unwrap());
    assert_eq!(
        std::fs::read(network.join("model.safetensors")).unwrap(),
        std::fs::read(model.join("default.previous/model.safetensors")).unwrap()
    );
    let after = session.ask("wave hello to the visitor");
    assert!(after.get("model").is_none(), "{after}");
}

#[test]
fn a_session_with_a_robot_runs_each_request_in_the_simulator() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let skills = dir.path().join("skills");
    copy_dir(&root().join("skills/pick_cube"), &skills.join("pick_cube"));
    let scripts = dir.path().join("scripts");
    std::fs::create_dir_all(&scripts).unwrap();
    train_tiny_checkpoint(&home, &skills);

    let recording = dir.path().join("session.rrd");
    let recording_arg = recording.display().to_string();
    let mut session = Session::start_with(
        &home,
        &skills,
        &scripts,
        &[
            "--robot",
            "panda",
            "--no-train",
            "--no-watch",
            "--record",
            &recording_arg,
        ],
    );
    session.next(Duration::from_secs(120), "ready", |v| v["event"] == "ready");
    let answer = session.ask("pick up the red cube");
    assert_eq!(answer["robot"], "panda", "{answer}");
    let calls = answer["calls"].as_array().unwrap();
    assert_eq!(calls.len(), 1, "{answer}");
    assert_eq!(calls[0]["call"], "pick_cube(\"red\")", "{answer}");
    // The simulator's account: candidates tried, and the success check's verdict when one
    // ran (a one-epoch model rarely gets that far).
    let detail = calls[0]["detail"].as_str().unwrap();
    assert!(detail.contains("candidate"), "{answer}");
    assert_eq!(answer["ok"], calls[0]["success"], "{answer}");
    // `:stop` is answered while a request runs (it does not wait its turn), and the
    // request it stopped says so; the next request moves again.
    session.send("pick up the red cube");
    session.send(":stop");
    let first = session.next(Duration::from_secs(60), "an answer", |v| {
        v.get("event").is_none()
    });
    assert_eq!(
        first["command"], "stop",
        "`:stop` waited for the request: {first}"
    );
    assert_eq!(first["robot"], true, "{first}");
    let stopped = session.next(Duration::from_secs(60), "the request's answer", |v| {
        v.get("event").is_none()
    });
    if first["running"] == true {
        assert_eq!(stopped["ok"], false, "{stopped}");
        assert!(stopped.to_string().contains("stopped (:stop)"), "{stopped}");
    }
    let again = session.ask("pick up the red cube");
    assert!(!again.to_string().contains("stopped (:stop)"), "{again}");
    assert_eq!(again["robot"], "panda", "{again}");
    // The run went to the session's rerun recording (its contents: drom-viewer's tests).
    drop(session);
    let bytes = std::fs::read(&recording).unwrap();
    assert!(bytes.starts_with(b"RRF2"), "not an rrd file");
    assert!(bytes.len() > 10_000, "only {} bytes recorded", bytes.len());
}
