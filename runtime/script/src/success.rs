//! Success checks: a skill folder's `success.rhai`, evaluated on the simulator's state
//! before and after the skill ran.
//!
//! The script sees `args` (slot → object id), `before` and `after` (snapshots: maps with
//! `objects`, `gripper`, `joints`, `tcp`, `time_s`, as the simulator's `snapshot` query
//! returns them) and may call `wait(seconds)`, which holds the robot still for that long
//! and returns a fresh snapshot. It ends with `pass()` or `fail(category, detail)`; the
//! categories are the paper's failure analysis.
//!
//! ```rhai
//! // pick_cube: lifted 10 cm or more, and held.
//! let id = args.object;
//! if !after.gripper.holding.contains(id) { return fail("failed grasp", `${id} is not held`); }
//! let lift = after.objects[id].z - before.objects[id].z;
//! if lift < 0.10 { return fail("goal not reached", `lifted ${lift} m`); }
//! pass()
//! ```

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use rhai::{AST, Dynamic, Engine, EvalAltResult, Map, Scope};

use crate::engine::{Limits, sandboxed};

/// Why a skill failed, as the paper's failure analysis has it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FailureCategory {
    /// The object was not grasped, or slipped out.
    FailedGrasp,
    /// The object was released in the wrong place or toppled.
    PlacementFailure,
    /// The robot hit something it should not have.
    Collision,
    /// No candidate trajectory was reachable, safe and within limits.
    UnfeasibleTrajectory,
    /// The motion ran but the goal does not hold.
    GoalNotReached,
}

impl FailureCategory {
    /// Every category, in the paper's order.
    pub const ALL: [FailureCategory; 5] = [
        FailureCategory::FailedGrasp,
        FailureCategory::PlacementFailure,
        FailureCategory::Collision,
        FailureCategory::UnfeasibleTrajectory,
        FailureCategory::GoalNotReached,
    ];

    /// The name scripts and tables use.
    pub fn name(self) -> &'static str {
        match self {
            FailureCategory::FailedGrasp => "failed grasp",
            FailureCategory::PlacementFailure => "placement failure",
            FailureCategory::Collision => "collision",
            FailureCategory::UnfeasibleTrajectory => "unfeasible trajectory",
            FailureCategory::GoalNotReached => "goal not reached",
        }
    }

    /// The category with this name.
    pub fn parse(name: &str) -> Option<FailureCategory> {
        FailureCategory::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// What a check decided.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// The skill did what it is for.
    Success,
    /// It did not.
    Failure {
        /// Why, by category.
        category: FailureCategory,
        /// A sentence for people.
        detail: String,
    },
}

/// A compiled `success.rhai`.
#[derive(Debug, Clone)]
pub struct SuccessCheck {
    name: String,
    ast: AST,
}

const WAIT_REQUEST: &str = "drom: wait requested";

#[derive(Default)]
struct WaitState {
    /// Snapshots already taken, in call order.
    done: Vec<Dynamic>,
    /// Calls made in this pass.
    calls: usize,
    /// The wait the script asked for and that has not been performed yet.
    pending: Option<f64>,
    /// What the script printed, in order (never the process's stdout: `drom --json dev`
    /// writes one JSON event per line there).
    printed: Vec<String>,
}

/// The sandbox of a check: the task scripts' settings, tighter on operations.
const SUCCESS_LIMITS: Limits = Limits {
    max_operations: 100_000,
    max_call_levels: 16,
    max_string_len: 10_000,
    max_array_len: 10_000,
    max_map_len: 1_000,
};

fn engine(state: Arc<Mutex<WaitState>>) -> Engine {
    let mut engine = sandboxed(SUCCESS_LIMITS);
    let printed = Arc::clone(&state);
    engine.on_print(move |text| {
        if let Ok(mut state) = printed.lock() {
            state.printed.push(text.to_string());
        }
    });
    let debugged = Arc::clone(&state);
    engine.on_debug(move |text, _, position| {
        if let Ok(mut state) = debugged.lock() {
            let line = position.line().unwrap_or(0);
            state.printed.push(format!("[debug line {line}] {text}"));
        }
    });
    engine.register_fn("pass", || -> Map {
        let mut map = Map::new();
        map.insert("ok".into(), true.into());
        map
    });
    engine.register_fn("fail", |category: &str, detail: &str| -> Map {
        let mut map = Map::new();
        map.insert("ok".into(), false.into());
        map.insert("category".into(), category.into());
        map.insert("detail".into(), detail.into());
        map
    });
    // `wait` cannot call the simulator from inside rhai (the driver is borrowed by the
    // caller), so the first pass stops at an unperformed wait; the caller performs it and
    // evaluates again. The script is pure, so the replay reaches the same call.
    engine.register_fn(
        "wait",
        move |seconds: f64| -> Result<Dynamic, Box<EvalAltResult>> {
            let mut state = state
                .lock()
                .map_err(|_| "wait state poisoned".to_string())?;
            let index = state.calls;
            state.calls += 1;
            if let Some(snapshot) = state.done.get(index) {
                return Ok(snapshot.clone());
            }
            state.pending = Some(seconds);
            Err(WAIT_REQUEST.into())
        },
    );
    engine
}

/// JSON to rhai values.
pub fn to_dynamic(value: &serde_json::Value) -> Dynamic {
    match value {
        serde_json::Value::Null => Dynamic::UNIT,
        serde_json::Value::Bool(b) => (*b).into(),
        serde_json::Value::Number(n) => match n.as_i64() {
            Some(i) if n.is_i64() => i.into(),
            _ => n.as_f64().unwrap_or(f64::NAN).into(),
        },
        serde_json::Value::String(s) => s.clone().into(),
        serde_json::Value::Array(items) => {
            Dynamic::from_array(items.iter().map(to_dynamic).collect())
        }
        serde_json::Value::Object(entries) => Dynamic::from_map(
            entries
                .iter()
                .map(|(key, value)| (key.as_str().into(), to_dynamic(value)))
                .collect(),
        ),
    }
}

impl SuccessCheck {
    /// Compiles a check; `name` is used in errors (the file's path).
    pub fn compile(name: &str, source: &str) -> Result<SuccessCheck, String> {
        let ast = engine(Arc::default())
            .compile(source)
            .map_err(|error| format!("{name}: {error}"))?;
        Ok(SuccessCheck {
            name: name.to_string(),
            ast,
        })
    }

    /// Reads and compiles `path`.
    pub fn load(path: &Path) -> Result<SuccessCheck, String> {
        let source = std::fs::read_to_string(path)
            .map_err(|error| format!("{}: cannot read: {error}", path.display()))?;
        SuccessCheck::compile(&path.display().to_string(), &source)
    }

    /// Evaluates the check. `wait(seconds)` must hold the robot still for that long and
    /// return the snapshot afterwards.
    pub fn evaluate(
        &self,
        args: &BTreeMap<String, String>,
        before: &serde_json::Value,
        after: &serde_json::Value,
        wait: &mut dyn FnMut(f64) -> Result<serde_json::Value, String>,
    ) -> Result<Verdict, String> {
        let state = Arc::new(Mutex::new(WaitState::default()));
        let engine = engine(Arc::clone(&state));
        let args: Map = args
            .iter()
            .map(|(slot, id)| (slot.as_str().into(), id.clone().into()))
            .collect();
        for _ in 0..8 {
            let mut scope = Scope::new();
            scope.push_constant("args", args.clone());
            scope.push_constant("before", to_dynamic(before));
            scope.push_constant("after", to_dynamic(after));
            if let Ok(mut state) = state.lock() {
                state.calls = 0;
                state.pending = None;
                state.printed.clear();
            }
            let result = engine.eval_ast_with_scope::<Dynamic>(&mut scope, &self.ast);
            let pending = state.lock().ok().and_then(|s| s.pending);
            if pending.is_none()
                && let Ok(state) = state.lock()
            {
                for line in &state.printed {
                    tracing::info!(check = %self.name, "{line}");
                }
            }
            match (result, pending) {
                (Err(_), Some(seconds)) => {
                    let snapshot = wait(seconds)?;
                    if let Ok(mut state) = state.lock() {
                        state.done.push(to_dynamic(&snapshot));
                    }
                }
                (Err(error), None) => return Err(format!("{}: {error}", self.name)),
                (Ok(value), _) => return self.verdict(value),
            }
        }
        Err(format!("{}: more than 7 calls to wait()", self.name))
    }

    fn verdict(&self, value: Dynamic) -> Result<Verdict, String> {
        let bad = || {
            format!(
                "{}: must end with pass() or fail(category, detail)",
                self.name
            )
        };
        let map = value.try_cast::<Map>().ok_or_else(bad)?;
        let ok = map
            .get("ok")
            .and_then(|v| v.as_bool().ok())
            .ok_or_else(bad)?;
        if ok {
            return Ok(Verdict::Success);
        }
        let text = |key: &str| {
            map.get(key)
                .and_then(|v| v.clone().into_string().ok())
                .unwrap_or_default()
        };
        let name = text("category");
        let category = FailureCategory::parse(&name).ok_or_else(|| {
            format!(
                "{}: unknown failure category `{name}`; use one of: {}",
                self.name,
                FailureCategory::ALL.map(FailureCategory::name).join(", ")
            )
        })?;
        Ok(Verdict::Failure {
            category,
            detail: text("detail"),
        })
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn check(
        source: &str,
        before: serde_json::Value,
        after: serde_json::Value,
    ) -> (Result<Verdict, String>, Vec<f64>) {
        let check = SuccessCheck::compile("test.rhai", source).unwrap();
        let args = BTreeMap::from([("object".to_string(), "red".to_string())]);
        let mut waits = Vec::new();
        let verdict = check.evaluate(&args, &before, &after, &mut |s| {
            waits.push(s);
            Ok(json!({"objects": {"red": {"z": 0.5}}}))
        });
        (verdict, waits)
    }

    const PICK: &str = r#"
        let id = args.object;
        if !after.gripper.holding.contains(id) { return fail("failed grasp", `${id} is not held`); }
        let lift = after.objects[id].z - before.objects[id].z;
        if lift < 0.10 { return fail("goal not reached", `lifted ${lift} m`); }
        pass()
    "#;

    #[test]
    fn a_lifted_held_cube_passes() {
        let before = json!({"objects": {"red": {"z": 0.0}}, "gripper": {"holding": []}});
        let after = json!({"objects": {"red": {"z": 0.15}}, "gripper": {"holding": ["red"]}});
        assert_eq!(check(PICK, before, after).0, Ok(Verdict::Success));
    }

    #[test]
    fn failures_carry_their_category() {
        let before = json!({"objects": {"red": {"z": 0.0}}, "gripper": {"holding": []}});
        let after = json!({"objects": {"red": {"z": 0.0}}, "gripper": {"holding": []}});
        assert_eq!(
            check(PICK, before, after).0,
            Ok(Verdict::Failure {
                category: FailureCategory::FailedGrasp,
                detail: "red is not held".to_string()
            })
        );
    }

    /// The bundled checks of skills that start holding something, when the hand is empty.
    #[test]
    fn a_place_that_starts_with_an_empty_hand_is_a_failed_grasp() {
        let root = std::path::Path::new(
            &*std::env::var("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
        )
        .join("../../skills");
        for skill in ["stack_cube", "place_in_drawer"] {
            let check = SuccessCheck::load(&root.join(skill).join("success.rhai")).unwrap();
            let args = BTreeMap::from([
                ("target".to_string(), "blue".to_string()),
                ("drawer".to_string(), "drawer".to_string()),
            ]);
            let world = json!({"objects": {"blue": {"x": 0.4, "y": 0.0, "z": 0.025, "tilt_deg": 0.0}}, "gripper": {"holding": []}});
            let verdict = check.evaluate(&args, &world, &world, &mut |_| Ok(world.clone()));
            assert!(
                matches!(
                    verdict,
                    Ok(Verdict::Failure {
                        category: FailureCategory::FailedGrasp,
                        ..
                    })
                ),
                "{skill}: {verdict:?}"
            );
        }
    }

    #[test]
    fn wait_is_performed_by_the_caller_and_replayed() {
        let source = r#"
            let later = wait(5.0);
            if later.objects.red.z > 0.4 { pass() } else { fail("placement failure", "fell") }
        "#;
        let (verdict, waits) = check(source, json!({}), json!({}));
        assert_eq!(verdict, Ok(Verdict::Success));
        assert_eq!(waits, [5.0]);
    }

    #[test]
    fn a_check_cannot_import_grow_without_bound_or_print_to_stdout() {
        let import = SuccessCheck::compile("import.rhai", r#"import "os" as os; pass()"#);
        assert!(import.is_err(), "import must not compile");
        let doubling = r#"let s = "x"; loop { s += s; } pass()"#;
        let (verdict, _) = check(doubling, json!({}), json!({}));
        let error = verdict.unwrap_err();
        assert!(
            error.contains("too large") || error.contains("Length"),
            "{error}"
        );
        let state = Arc::new(Mutex::new(WaitState::default()));
        let engine = engine(Arc::clone(&state));
        engine.run(r#"print("held"); debug("lifted");"#).unwrap();
        let printed = state.lock().unwrap().printed.clone();
        assert_eq!(printed, ["held", "[debug line 1] \"lifted\""]);
    }

    #[test]
    fn unknown_categories_and_missing_verdicts_are_errors() {
        let (verdict, _) = check(r#"fail("oops", "x")"#, json!({}), json!({}));
        assert!(
            verdict
                .unwrap_err()
                .contains("unknown failure category `oops`")
        );
        let (verdict, _) = check("42", json!({}), json!({}));
        assert!(verdict.unwrap_err().contains("must end with pass()"));
    }
}
