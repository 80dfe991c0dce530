//! The planner against the bundled registry: grammar, semantics, compiler, backends,
//! and the real embedded model end to end.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code: a failure should stop the test.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::Duration;

use drom_core::SceneFile;
use drom_core::plan::{PlanItem, PlanStep};
use drom_core::skill::SkillSpec;
use drom_planner::compile::{Body, Header, plan_of_script, to_script};
use drom_planner::grammar::{constraint, goal_constraint};
use drom_planner::semantics::{check, complete};
use drom_planner::{
    ApiKey, Backend, Decision, Embedded, OpenAiHttp, PlanMode, Planner, World, api_key_for,
    check_transport, without_userinfo,
};
use drom_script::{DryRun, ScriptHost, SkillSignature};

fn root() -> PathBuf {
    Path::new(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..")
}

fn specs() -> Vec<SkillSpec> {
    let robots = drom_core::robot::load_robots(&root().join("robots"));
    let skills = drom_core::skill::load_skills(&root().join("skills"), &robots);
    assert!(skills.errors.is_empty(), "{:?}", skills.errors);
    skills.skills.into_iter().map(|s| s.spec).collect()
}

fn scene(name: &str) -> SceneFile {
    SceneFile::load(&root().join("scenes").join(name)).unwrap()
}

fn world(name: &str) -> World {
    World::new(&specs(), &scene(name))
}

fn step(action: &str, object: Option<&str>) -> PlanStep {
    PlanStep {
        action: action.to_string(),
        object: object.map(str::to_string),
    }
}

fn host(world: &World) -> ScriptHost {
    let signatures: Vec<SkillSignature> =
        world.skills.iter().map(|s| s.signature.clone()).collect();
    ScriptHost::new(signatures, drom_core::Pose::identity())
}

#[test]
fn a_missing_drawer_opening_is_inserted_and_marked() {
    let world = world("table.yaml");
    let plan = [
        step("pick_cube", Some("red")),
        step("place_in_drawer", None),
    ];
    let unmet = check(&world, &plan).unwrap_err();
    assert_eq!(unmet.step, 2);
    assert_eq!(unmet.requirement, "drawer_open");
    let completed = complete(&world, &plan).unwrap();
    let actions: Vec<&str> = completed.iter().map(|s| s.step.action.as_str()).collect();
    assert_eq!(
        actions,
        ["grab_handle", "open_drawer", "pick_cube", "place_in_drawer"]
    );
    assert!(
        completed[0]
            .added
            .as_deref()
            .unwrap()
            .contains("drawer_open")
    );
    assert!(completed[2].added.is_none());
    let header = Header {
        request: "put red in the drawer".into(),
        planner: "test".into(),
        thinking: None,
        planned_at: "then".into(),
    };
    let script = to_script(&header, &Body::Steps(&completed));
    assert!(
        script.contains("grab_handle(); // added: place_in_drawer needs `drawer_open`"),
        "{script}"
    );
}

#[test]
fn plans_the_registry_cannot_repair_are_left_unmet() {
    let world = world("table.yaml");
    // Nothing is held: no parameterless chain picks a cube without choosing one.
    let unmet = complete(&world, &[step("place_in_drawer", None)]).unwrap_err();
    assert_eq!(unmet.requirement, "holding(_)");
    // Stacking a cube on itself.
    let unmet = check(
        &world,
        &[
            step("pick_cube", Some("red")),
            step("stack_cube", Some("red")),
        ],
    )
    .unwrap_err();
    assert_eq!(unmet.requirement, "not holding(red)");
    // Two picks in a row.
    assert!(
        check(
            &world,
            &[
                step("pick_cube", Some("red")),
                step("pick_cube", Some("blue"))
            ]
        )
        .is_err()
    );
}

#[test]
fn the_grammar_only_holds_actions_and_objects_the_scene_allows() {
    let mut scene = scene("table.yaml");
    scene
        .scene
        .objects
        .retain(|o| o.id.0 != "red" && o.id.0 != "drawer");
    let world = World::new(&specs(), &scene);
    let grammar = constraint(&world, None);
    assert!(
        !grammar.gbnf.contains("\\\"red\\\""),
        "no red cube in the scene"
    );
    assert!(grammar.gbnf.contains("\\\"blue\\\""));
    assert!(
        !grammar.gbnf.contains("grab_handle"),
        "no drawer, no drawer skills"
    );
    assert!(
        !grammar.gbnf.contains("pick_battery"),
        "no battery in this scene"
    );
    let schema = grammar.json_schema.to_string();
    assert!(!schema.contains("\"red\"") && schema.contains("\"blue\""));
    // Named objects narrow it further.
    let named = constraint(&world, Some(&["blue".to_string()]));
    assert!(!named.gbnf.contains("\\\"green\\\""));
}

#[test]
fn the_goal_grammar_closes_only_once_every_named_object_is_mentioned() {
    let world = world("table.yaml");
    let named = ["red".to_string(), "blue".to_string()];
    let grammar = goal_constraint(&world, Some(&named));
    let rule = |name: &str| -> String {
        grammar
            .gbnf
            .lines()
            .find_map(|line| line.strip_prefix(&format!("{name} ::= ")))
            .unwrap_or_else(|| panic!("no rule {name} in\n{}", grammar.gbnf))
            .to_string()
    };
    // States are (literals written, objects mentioned as bits: red 1, blue 2).
    let closes = |rhs: &str| rhs.contains("ws \"]\"");
    assert!(
        !closes(&rule("after-1-1")),
        "red alone: {}",
        rule("after-1-1")
    );
    assert!(!closes(&rule("after-1-2")), "blue alone");
    assert!(closes(&rule("after-1-3")), "both");
    assert!(closes(&rule("after-2-3")));
    // `in_drawer(red)` mentions red: it leads from nothing to red only.
    assert!(rule("facts-1").contains("in_drawer(red)"));
    assert!(rule("facts-3").contains("on(red, blue)"));
    assert!(!rule("facts-0").contains("red"));
}

fn dev_cases() -> Vec<(SceneFile, Vec<Vec<PlanStep>>)> {
    let base = scene("lab.yaml");
    let text = std::fs::read_to_string(root().join("tests/data/planner_dev.jsonl")).unwrap();
    let mut cases = Vec::new();
    for line in text.lines() {
        let value: serde_json::Value = serde_json::from_str(line).unwrap();
        if value.get("plans").is_none() {
            continue;
        }
        let mut scene = base.clone();
        if let Some(cubes) = value["scene"]["cubes"].as_array() {
            let wanted: Vec<&str> = cubes.iter().filter_map(|c| c.as_str()).collect();
            scene
                .scene
                .objects
                .retain(|o| o.kind != "cube" || wanted.contains(&o.id.0.as_str()));
        }
        cases.push((
            scene,
            serde_json::from_value(value["plans"].clone()).unwrap(),
        ));
    }
    cases
}

#[test]
fn every_development_plan_survives_compile_parse_and_rehearsal() {
    let header = Header {
        request: "round trip".into(),
        planner: "test".into(),
        thinking: Some("a \"quoted\" thought\nover two lines".into()),
        planned_at: "2026-12-14 12:00:00 UTC".into(),
    };
    let mut checked = 0;
    for (scene, plans) in dev_cases() {
        let world = World::new(&specs(), &scene);
        let host = host(&world);
        for plan in plans {
            let items: Vec<PlanItem> = plan.iter().cloned().map(PlanItem::Step).collect();
            let script = to_script(&header, &Body::Items(&items));
            assert_eq!(
                script,
                to_script(&header, &Body::Items(&items)),
                "deterministic"
            );
            let back = plan_of_script(&host, "plan.rhai", &script, &scene.scene).unwrap();
            assert_eq!(back, plan, "{script}");
            checked += 1;
        }
    }
    assert!(checked >= 40, "{checked} plans");
}

#[test]
fn a_loop_plan_compiles_to_a_loop_and_expands_in_the_scene() {
    let world = world("table.yaml");
    let items: Vec<PlanItem> = serde_json::from_str(
        r#"[{"action": "grab_handle"}, {"action": "open_drawer"},
            {"action": "for_each", "object": "cube", "do": [{"action": "pick_cube", "object": "each"}, {"action": "place_in_drawer"}]},
            {"action": "close_drawer"}]"#,
    )
    .unwrap();
    let steps = world.validate(&items).unwrap();
    assert_eq!(steps.len(), 2 + 2 * 7 + 1);
    assert!(check(&world, &steps).is_ok());
    let header = Header {
        request: "clean up".into(),
        planner: "test".into(),
        thinking: None,
        planned_at: "now".into(),
    };
    let script = to_script(&header, &Body::Items(&items));
    assert!(
        script.contains("for object in scene().objects(\"cube\") {"),
        "{script}"
    );
    let back = plan_of_script(&host(&world), "clean.rhai", &script, &world.scene).unwrap();
    assert_eq!(back, steps);
}

/// A loopback server speaking OpenAI's chat-completions protocol: the first request gets
/// a 503 (to exercise the retry), later ones a fixed answer; it records each body.
fn fake_openai_server(
    answer: &'static str,
) -> (String, std::sync::mpsc::Receiver<serde_json::Value>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let (bodies, received) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for (index, stream) in listener.incoming().enumerate().take(3) {
            let mut stream = stream.unwrap();
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut request_line = String::new();
            reader.read_line(&mut request_line).unwrap();
            let mut length = 0;
            let mut authorized = false;
            loop {
                let mut header = String::new();
                reader.read_line(&mut header).unwrap();
                if header.trim().is_empty() {
                    break;
                }
                let lower = header.to_ascii_lowercase();
                if let Some(value) = lower.strip_prefix("content-length:") {
                    length = value.trim().parse().unwrap();
                }
                authorized |= lower.starts_with("authorization: bearer test-key");
            }
            let mut body = vec![0; length];
            reader.read_exact(&mut body).unwrap();
            let body: serde_json::Value = serde_json::from_slice(&body).unwrap();
            assert!(
                request_line.starts_with("POST /v1/chat/completions"),
                "{request_line}"
            );
            assert!(authorized);
            let _ = bodies.send(body);
            let (status, reply) = if index == 0 {
                (
                    "503 Service Unavailable",
                    "{\"error\": \"warming up\"}".to_string(),
                )
            } else {
                let reply = serde_json::json!({
                    "id": "x", "object": "chat.completion", "model": "test",
                    "choices": [{"index": 0, "finish_reason": "stop",
                                 "message": {"role": "assistant", "content": answer}}]
                });
                ("200 OK", reply.to_string())
            };
            write!(
                stream,
                "HTTP/1.1 {status}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reply}",
                reply.len()
            )
            .unwrap();
        }
    });
    (url, received)
}

#[test]
fn the_http_backend_speaks_openai_chat_completions_with_a_json_schema() {
    let answer = r#"{"thinking": "pick red, put it on blue", "plan": [{"action": "pick_cube", "object": "red"}, {"action": "stack_cube", "object": "blue"}]}"#;
    let (mut planner, bodies) = http_planner(answer);
    planner.mode = PlanMode::Sequence;
    assert!(planner.describe().contains("gpt-oss-120b"));
    let world = world("table.yaml");
    let planned = planner
        .plan("stack the red cube on the blue one", &world, None)
        .unwrap();
    let Decision::Plan(plan) = planned.decision else {
        panic!("{planned:?}")
    };
    assert_eq!(
        plan.plain_steps(),
        [
            step("pick_cube", Some("red")),
            step("stack_cube", Some("blue"))
        ]
    );
    let first = bodies.recv().unwrap();
    let retried = bodies.recv().unwrap();
    assert_eq!(first, retried, "the 503 was retried with the same request");
    assert_eq!(first["model"], "gpt-oss-120b");
    assert_eq!(first["response_format"]["type"], "json_schema");
    assert!(
        first["messages"][0]["content"]
            .as_str()
            .unwrap()
            .contains("\"stack_cube\"")
    );
    let schema = first["response_format"]["json_schema"]["schema"].to_string();
    assert!(schema.contains("\"purple\"") && !schema.contains("\"battery\""));
}

fn http_planner(answer: &'static str) -> (Planner, std::sync::mpsc::Receiver<serde_json::Value>) {
    let (url, bodies) = fake_openai_server(answer);
    let backend = OpenAiHttp {
        base_url: url,
        model: "gpt-oss-120b".into(),
        api_key: Some(ApiKey::new("test-key")),
        timeout: Duration::from_secs(10),
        retries: 2,
        insecure: false,
    };
    (Planner::new(Box::new(backend)), bodies)
}

#[test]
fn an_api_key_goes_only_where_it_was_meant_and_is_never_printed() {
    let env = |drom: Option<&'static str>, openai: Option<&'static str>| {
        move |name: &str| match name {
            "DROM_LLM_API_KEY" => drom.map(str::to_string),
            "OPENAI_API_KEY" => openai.map(str::to_string),
            _ => None,
        }
    };
    // An OpenAI key is for OpenAI's host, not for a server on the LAN.
    assert!(api_key_for("http://10.0.0.5:8080/v1", env(None, Some("sk-openai"))).is_none());
    let openai = api_key_for("https://api.openai.com/v1", env(None, Some("sk-openai")));
    assert_eq!(openai.unwrap().expose(), "sk-openai");
    let own = api_key_for(
        "http://10.0.0.5:8080/v1",
        env(Some("lan-key"), Some("sk-openai")),
    );
    assert_eq!(own.as_ref().unwrap().expose(), "lan-key");
    // Plain http only to this machine, or when asked.
    assert!(check_transport("https://example.com/v1", false).is_ok());
    assert!(check_transport("http://127.0.0.1:8080/v1", false).is_ok());
    assert!(check_transport("http://localhost:8080/v1", false).is_ok());
    let refused = check_transport("http://user:pw@10.0.0.5:8080/v1", false)
        .unwrap_err()
        .to_string();
    assert!(
        refused.contains("--llm-insecure") && !refused.contains("pw"),
        "{refused}"
    );
    assert!(check_transport("http://10.0.0.5:8080/v1", true).is_ok());
    // Nothing prints the key or the URL's password.
    let backend = OpenAiHttp {
        base_url: "https://user:secret-pw@llm.example.com/v1".into(),
        model: "m".into(),
        api_key: own,
        timeout: Duration::from_secs(1),
        retries: 0,
        insecure: false,
    };
    let shown = format!("{backend:?} {}", backend.describe());
    assert!(
        !shown.contains("lan-key") && shown.contains("<redacted>"),
        "{shown}"
    );
    assert!(backend.describe().contains("https://llm.example.com/v1"));
    assert!(!backend.describe().contains("secret-pw"));
    assert_eq!(
        without_userinfo("https://a:b@host:1/v1?x=@"),
        "https://host:1/v1?x=@"
    );
    // The key is refused before anything is sent.
    let lan = OpenAiHttp {
        base_url: "http://10.255.255.1:9/v1".into(),
        insecure: false,
        ..backend
    };
    let constraint = drom_planner::grammar::constraint(&world("table.yaml"), None);
    let error = lan
        .complete(&[("user".into(), "hi".into())], &constraint, None)
        .unwrap_err();
    assert!(
        matches!(error, drom_planner::BackendError::Insecure { .. }),
        "{error}"
    );
}

#[test]
fn a_goal_from_the_model_is_planned_by_the_search() {
    let (planner, bodies) = http_planner(r#"{"goal": ["on(red, blue)"]}"#);
    let world = world("table.yaml");
    let planned = planner
        .plan("stack the red cube on the blue one", &world, None)
        .unwrap();
    let Decision::Plan(plan) = planned.decision else {
        panic!("{planned:?}")
    };
    assert_eq!(plan.goal, ["on(red, blue)"]);
    assert_eq!(
        plan.plain_steps(),
        [
            step("pick_cube", Some("red")),
            step("stack_cube", Some("blue"))
        ]
    );
    let first = bodies.recv().unwrap();
    let schema = first["response_format"]["json_schema"]["schema"].to_string();
    // The request's cubes only, and only literals some plan can reach.
    assert!(schema.contains("on(red, blue)") && !schema.contains("on(red, red)"));
    assert!(!schema.contains("green"));
}

#[test]
fn a_goal_that_leaves_out_a_named_object_is_asked_again_then_refused() {
    let (planner, _bodies) = http_planner(r#"{"goal": ["in_drawer(red)"]}"#);
    let world = world("table.yaml");
    let planned = planner
        .plan("put the red and the blue cube in the drawer", &world, None)
        .unwrap();
    assert_eq!(planned.outputs.len(), 2, "one retry");
    let Decision::Refusal { reason, by_model } = planned.decision else {
        panic!("{planned:?}")
    };
    assert!(!by_model);
    assert!(reason.contains("blue"), "{reason}");
}

fn embedded_model() -> PathBuf {
    if let Ok(path) = std::env::var("DROM_LLM_MODEL") {
        return PathBuf::from(path);
    }
    let home = std::env::var("DROM_HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(std::env::var("HOME").unwrap_or_default()).join(".cache/drom")
        });
    home.join("models/llm").join(drom_planner::DEFAULT_LLM_FILE)
}

#[test]
fn the_embedded_model_plans_and_cannot_name_absent_objects() {
    let backend =
        Embedded::load(&embedded_model()).expect("./run.sh test installs the bundled model");
    let mut planner = Planner::new(Box::new(backend));
    planner.mode = PlanMode::Sequence;
    let world = world("table.yaml");

    // A stack request: a valid plan whose script checks and dry-runs.
    let request = "stack the red cube on the blue one";
    let planned = planner.plan(request, &world, None).unwrap();
    let Decision::Plan(plan) = &planned.decision else {
        panic!("{planned:?}")
    };
    let steps = world.validate(&plan.items).unwrap();
    assert!(check(&world, &steps).is_ok());
    let header = Header {
        request: request.into(),
        planner: planned.backend.clone(),
        thinking: Some(plan.thinking.clone()),
        planned_at: "now".into(),
    };
    let script = to_script(&header, &Body::Items(&plan.items));
    let host = host(&world);
    let checked = host.check("stack.rhai", &script, &world.scene).unwrap();
    let (dry_run, report) = host.run(
        &checked,
        DryRun::new(world.scene.clone(), drom_core::Pose::identity()),
    );
    assert!(report.is_ok());
    assert_eq!(dry_run.log.len(), steps.len());

    // Out-of-scope requests are refused by the CLI's MiniLM scope check before the model
    // is asked (Gemma 3 270M alone plans for almost anything): see the CLI tests.

    // The request names a cube the scene lacks: decoding cannot produce it.
    let mut scene = scene("table.yaml");
    scene.scene.objects.retain(|o| o.id.0 != "purple");
    let world = World::new(&specs(), &scene);
    let planned = planner
        .plan("pick up the purple cube", &world, None)
        .unwrap();
    for output in &planned.outputs {
        let value: serde_json::Value = serde_json::from_str(output).unwrap();
        let objects: Vec<&str> = value["plan"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|step| step["object"].as_str())
            .collect();
        assert!(!objects.contains(&"purple"), "{output}");
    }

    // The goal route on the same model: a goal the search turns into a runnable plan.
    planner.mode = PlanMode::Goals;
    let world = World::new(
        &specs(),
        &SceneFile::load(&root().join("scenes/table.yaml")).unwrap(),
    );
    let planned = planner
        .plan("stack the red cube on the blue one", &world, None)
        .unwrap();
    let Decision::Plan(plan) = &planned.decision else {
        panic!("{planned:?}")
    };
    assert!(!plan.goal.is_empty());
    assert!(check(&world, &plan.plain_steps()).is_ok());

    // Two cubes named: the grammar does not let the goal end before both are mentioned.
    let planned = planner
        .plan("put the red and the blue cube in the drawer", &world, None)
        .unwrap();
    let first: serde_json::Value = serde_json::from_str(&planned.outputs[0]).unwrap();
    if let Some(goal) = first["goal"].as_array() {
        let text = serde_json::to_string(goal).unwrap();
        assert!(text.contains("red") && text.contains("blue"), "{text}");
    }
}

#[test]
fn a_single_skill_request_is_judged_where_its_skill_can_run() {
    let world = world("lab.yaml");
    let facts = |action: &str, object: Option<&str>| {
        let step = PlanStep {
            action: action.into(),
            object: object.map(String::from),
        };
        let mut facts = drom_planner::semantics::world_where_runnable(&world, &step)
            .unwrap()
            .facts;
        facts.sort();
        facts
    };
    assert_eq!(facts("pick_cube", Some("red")), ["hand_empty"]);
    assert_eq!(facts("open_drawer", None), ["handle_grasped"]);
    assert_eq!(facts("place_battery", None), ["holding_battery"]);
    // The cube taken first is not the one to stack on.
    let stack = facts("stack_cube", Some("red"));
    assert!(
        stack.len() == 1 && stack[0].starts_with("holding(") && stack[0] != "holding(red)",
        "{stack:?}"
    );
    let drawer = facts("place_in_drawer", None);
    assert!(drawer.contains(&"drawer_open".to_string()), "{drawer:?}");
    assert!(
        drawer.iter().any(|f| f.starts_with("holding(")),
        "{drawer:?}"
    );
}

#[test]
fn only_a_dead_model_worker_counts_as_gone() {
    let gone = drom_planner::BackendError::Local(drom_llm::LlmError::WorkerGone);
    assert!(
        gone.is_gone(),
        "the session loads the model again after this"
    );
    let http = drom_planner::BackendError::Http {
        url: "https://example.com/v1".into(),
        reason: "HTTP 500".into(),
    };
    assert!(!http.is_gone());
}
