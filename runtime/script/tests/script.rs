//! Script checks and the sandbox: every bad script is refused with its line, and no
//! skill runs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // Test code: a failure should stop the test.

use drom_core::{ObjectId, ObjectPose, Pose, Scene, SceneObject};
use drom_script::{DryRun, ErrorKind, Executor, Outcome, ScriptHost, SkillCall, SkillSignature};

fn signature(id: &str, params: &[(&str, &str)], fixtures: &[(&str, &str)]) -> SkillSignature {
    let pairs = |list: &[(&str, &str)]| {
        list.iter()
            .map(|(n, k)| (n.to_string(), k.to_string()))
            .collect()
    };
    SkillSignature {
        id: id.to_string(),
        description: format!("{id} for tests"),
        params: pairs(params),
        fixtures: pairs(fixtures),
    }
}

fn host() -> ScriptHost {
    ScriptHost::new(
        vec![
            signature("pick_cube", &[("object", "cube")], &[]),
            signature("stack_cube", &[("target", "cube")], &[]),
            signature("grab_handle", &[], &[("drawer", "drawer")]),
            signature("open_drawer", &[], &[("drawer", "drawer")]),
            signature("place_in_drawer", &[], &[("drawer", "drawer")]),
        ],
        Pose::identity(),
    )
}

fn object(id: &str, kind: &str, x: f64) -> SceneObject {
    SceneObject {
        id: ObjectId(id.to_string()),
        kind: kind.to_string(),
        pose: ObjectPose {
            position: [x, 0.0, 0.02],
            yaw_rad: 0.0,
        },
    }
}

fn scene() -> Scene {
    Scene {
        objects: vec![
            object("red", "cube", 0.3),
            object("blue", "cube", 0.35),
            object("drawer", "drawer", 0.6),
        ],
    }
}

/// Checks `source` and, if it passes, runs it with a dry run; returns the errors of the
/// check (joined) and how many skills the run executed.
fn check_error(source: &str) -> (drom_script::CheckFailed, usize) {
    let host = host();
    match host.check("test.rhai", source, &scene()) {
        Ok(script) => {
            let (dry_run, _) = host.run(&script, DryRun::new(scene(), Pose::identity()));
            panic!("the check passed; the run made {} calls", dry_run.log.len())
        }
        Err(failed) => (failed, 0),
    }
}

#[test]
fn an_unknown_skill_is_named_with_its_line_and_the_alternatives() {
    let (failed, executed) = check_error("pick_cube(\"red\");\n\npik_cube(\"blue\");\n");
    let error = &failed.0[0];
    assert_eq!(error.line, Some(3));
    assert_eq!(error.kind, ErrorKind::Check);
    assert!(error.message.contains("`pik_cube`"), "{error}");
    assert!(error.message.contains("did you mean pick_cube"), "{error}");
    assert!(
        error.message.contains("place_in_drawer"),
        "lists the skills: {error}"
    );
    assert!(failed.to_string().contains("nothing was run"));
    assert_eq!(executed, 0);
}

#[test]
fn a_wrong_argument_count_is_reported_with_the_signature() {
    let (failed, _) = check_error("grab_handle();\npick_cube();\nopen_drawer(\"drawer\");\n");
    let lines: Vec<Option<usize>> = failed.0.iter().map(|e| e.line).collect();
    assert_eq!(lines, [Some(2), Some(3)], "{failed}");
    assert!(
        failed.0[0].message.contains("pick_cube(object: cube)"),
        "{failed}"
    );
    assert!(
        failed.0[1].message.contains("takes 0 arguments"),
        "{failed}"
    );
}

#[test]
fn an_object_not_in_the_scene_is_reported_with_the_ones_that_are() {
    let (failed, _) = check_error("pick_cube(\"red\");\nstack_cube(\"green\");\n");
    let error = &failed.0[0];
    assert_eq!(error.line, Some(2));
    assert!(error.message.contains("no object `green`"), "{error}");
    assert!(error.message.contains("red, blue"), "{error}");
    let (wrong_type, _) = check_error("pick_cube(\"drawer\");");
    assert!(
        wrong_type.0[0].message.contains("is a drawer"),
        "{wrong_type}"
    );
}

#[test]
fn ids_computed_at_run_time_are_caught_by_the_rehearsal_before_anything_moves() {
    let (failed, _) =
        check_error("pick_cube(\"red\");\nlet id = \"gre\" + \"en\";\nstack_cube(id);\n");
    let error = &failed.0[0];
    assert_eq!(error.line, Some(3), "{error}");
    assert!(error.message.contains("no object `green`"), "{error}");
    assert!(error.message.contains("rehearsal"), "{error}");
}

#[test]
fn an_endless_loop_hits_the_operation_limit_before_any_skill_runs() {
    let (failed, _) = check_error("let n = 0;\nloop {\n    n += 1;\n    pick_cube(\"red\");\n}\n");
    let error = &failed.0[0];
    assert_eq!(error.kind, ErrorKind::Limit, "{error}");
    assert!(error.message.contains("operations"), "{error}");
    assert!(error.line.is_some_and(|l| (2..=4).contains(&l)), "{error}");
}

#[test]
fn runaway_recursion_hits_the_call_depth_limit() {
    let (failed, _) = check_error("fn deeper(n) {\n    deeper(n + 1)\n}\ndeeper(0);\n");
    let error = &failed.0[0];
    assert_eq!(error.kind, ErrorKind::Limit, "{error}");
    assert!(error.message.contains("nested deeper"), "{error}");
    assert!(error.line.is_some(), "{error}");
}

#[test]
fn eval_and_import_are_not_available() {
    let (failed, _) = check_error("eval(\"pick_cube(\\\"red\\\")\");");
    assert_eq!(failed.0[0].kind, ErrorKind::Syntax, "{failed}");
    let (failed, _) = check_error("import \"os\" as os;");
    assert_eq!(failed.0[0].kind, ErrorKind::Syntax, "{failed}");
}

#[test]
fn huge_strings_and_arrays_are_stopped() {
    let (failed, _) = check_error("let s = \"x\";\nfor i in 0..20 { s += s; }\n");
    assert_eq!(failed.0[0].kind, ErrorKind::Limit, "{failed}");
    let (failed, _) = check_error("let a = [];\nfor i in 0..100000 { a.push(i); }\n");
    assert_eq!(failed.0[0].kind, ErrorKind::Limit, "{failed}");
}

#[test]
fn a_loop_over_the_scene_calls_a_skill_per_cube() {
    let host = host();
    let source = "grab_handle();\nopen_drawer();\nfor cube in scene().objects(\"cube\") {\n    pick_cube(cube);\n    place_in_drawer();\n}\nprint(`${scene().ids().len()} objects, robot at z ${robot().z}`);\n";
    let script = host.check("clean.rhai", source, &scene()).unwrap();
    let calls: Vec<String> = script.rehearsed.iter().map(SkillCall::display).collect();
    assert_eq!(
        calls,
        [
            "grab_handle()",
            "open_drawer()",
            "pick_cube(\"red\")",
            "place_in_drawer()",
            "pick_cube(\"blue\")",
            "place_in_drawer()"
        ]
    );
    assert_eq!(script.rehearsed[4].line, 4);
    assert_eq!(script.rehearsed[4].step, 5);
    let (dry_run, report) = host.run(&script, DryRun::new(scene(), Pose::identity()));
    let report = report.unwrap();
    assert_eq!(report.output, ["3 objects, robot at z 0.0"]);
    assert_eq!(dry_run.log.len(), 6);
}

/// Fails one skill, as a robot would when a grasp slips.
struct FailingOn(&'static str, Vec<String>);

impl Executor for FailingOn {
    fn execute(&mut self, call: &SkillCall, _: &Scene) -> Result<Outcome, String> {
        self.1.push(call.display());
        Ok(Outcome {
            success: call.skill != self.0,
            detail: if call.skill == self.0 {
                "the cube slipped".into()
            } else {
                "ok".into()
            },
            end_pose: None,
        })
    }
    fn home(&mut self) -> Result<(), String> {
        self.1.push("home()".into());
        Ok(())
    }
    fn robot_pose(&self) -> Pose {
        Pose::identity()
    }
    fn gripper(&self) -> f64 {
        -1.0
    }
    fn scene(&self) -> Scene {
        scene()
    }
}

#[test]
fn a_failed_skill_raises_an_error_naming_skill_step_and_reason() {
    let host = host();
    let script = host
        .check(
            "stack.rhai",
            "pick_cube(\"red\");\nstack_cube(\"blue\");\npick_cube(\"blue\");\n",
            &scene(),
        )
        .unwrap();
    let (executor, result) = host.run(&script, FailingOn("stack_cube", Vec::new()));
    let error = result.unwrap_err();
    assert_eq!(error.kind, ErrorKind::SkillFailed);
    assert_eq!(error.line, Some(2));
    assert!(
        error
            .message
            .contains("stack_cube(\"blue\") failed at step 2: the cube slipped"),
        "{error}"
    );
    assert_eq!(
        executor.1,
        ["pick_cube(\"red\")", "stack_cube(\"blue\")"],
        "the script stops there"
    );
}

#[test]
fn scripts_can_catch_a_failure_and_recover() {
    let host = host();
    let source = "pick_cube(\"red\");\ntry {\n    stack_cube(\"blue\");\n} catch (err) {\n    print(`${err.called} failed at step ${err.step}: ${err.reason}`);\n    home();\n}\n";
    let script = host.check("recover.rhai", source, &scene()).unwrap();
    let (executor, result) = host.run(&script, FailingOn("stack_cube", Vec::new()));
    let report = result.unwrap();
    assert_eq!(
        report.output,
        ["stack_cube(\"blue\") failed at step 2: the cube slipped"]
    );
    assert_eq!(executor.1.last().map(String::as_str), Some("home()"));
}
