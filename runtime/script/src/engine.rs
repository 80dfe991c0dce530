//! The sandboxed rhai engine: checking a script before it runs, and running it.

use std::any::TypeId;
use std::collections::BTreeSet;
use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};

use drom_core::{Pose, Scene};
use rhai::{
    ASTNode, Array, Dynamic, Engine, EvalAltResult, Expr, ImmutableString, Map, NativeCallContext,
    OptimizationLevel, Position,
};

use crate::api::{DryRun, Executor, Outcome, SkillCall, SkillSignature, ids_of_kind};

/// Sandbox limits. A script that exceeds one stops with an error naming the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Operations per run (an endless loop ends here).
    pub max_operations: u64,
    /// Nested function calls (runaway recursion ends here).
    pub max_call_levels: usize,
    /// Characters in one string.
    pub max_string_len: usize,
    /// Elements in one array.
    pub max_array_len: usize,
    /// Entries in one object map.
    pub max_map_len: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_operations: 1_000_000,
            max_call_levels: 32,
            max_string_len: 10_000,
            max_array_len: 10_000,
            max_map_len: 1_000,
        }
    }
}

/// A rhai engine with `limits`, no modules (`import` and `eval` are not symbols), and
/// `print` / `debug` discarded until the caller routes them: the settings every script
/// DROM runs shares, task scripts and `success.rhai` alike.
pub(crate) fn sandboxed(limits: Limits) -> Engine {
    let mut engine = Engine::new();
    engine
        .set_optimization_level(OptimizationLevel::None)
        .set_max_operations(limits.max_operations)
        .set_max_call_levels(limits.max_call_levels)
        .set_max_string_size(limits.max_string_len)
        .set_max_array_size(limits.max_array_len)
        .set_max_map_size(limits.max_map_len)
        .set_max_expr_depths(64, 32)
        .set_module_resolver(rhai::module_resolvers::DummyModuleResolver::new());
    engine.disable_symbol("eval");
    engine.disable_symbol("import");
    engine.on_print(|_| {});
    engine.on_debug(|_, _, _| {});
    engine
}

/// What went wrong, and where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ErrorKind {
    /// The script does not parse.
    Syntax,
    /// Found by the check before anything ran: unknown skill, wrong arity, absent object.
    Check,
    /// A sandbox limit was hit.
    Limit,
    /// A skill call failed (its executor said so or could not try).
    SkillFailed,
    /// Any other runtime error of the script itself.
    Runtime,
}

/// One error of a script, with its line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScriptError {
    /// The script's name (its path, for people).
    pub script: String,
    /// 1-based line, where known.
    pub line: Option<usize>,
    /// What kind of error.
    pub kind: ErrorKind,
    /// What happened, with the known alternatives where there are some.
    pub message: String,
}

impl fmt::Display for ScriptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}: {}", self.script, self.message),
            None => write!(f, "{}: {}", self.script, self.message),
        }
    }
}

impl std::error::Error for ScriptError {}

/// Every error the check found (at least one).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckFailed(pub Vec<ScriptError>);

impl fmt::Display for CheckFailed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (index, error) in self.0.iter().enumerate() {
            if index > 0 {
                writeln!(f)?;
            }
            write!(f, "{error}")?;
        }
        write!(f, "\nnothing was run")
    }
}

impl std::error::Error for CheckFailed {}

/// A script that parsed and passed the check.
#[derive(Debug, Clone)]
pub struct Script {
    /// Its name (path) for messages.
    pub name: String,
    /// The source text.
    pub source: String,
    ast: rhai::AST,
    /// The skill calls a rehearsal made (every skill succeeding, the scene as given).
    pub rehearsed: Vec<SkillCall>,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    /// Each skill call with its outcome, in order.
    pub calls: Vec<(SkillCall, Outcome)>,
    /// What the script printed.
    pub output: Vec<String>,
}

/// Runs task scripts against the skills of a registry.
#[derive(Debug, Clone)]
pub struct ScriptHost {
    skills: Vec<SkillSignature>,
    limits: Limits,
    home: Pose,
}

// Names scripts may call besides skills and the standard library.
const API_FUNCTIONS: &[&str] = &["scene", "robot", "home"];
// Calls the parser treats specially; they never show up as registered functions.
const KEYWORD_FUNCTIONS: &[&str] = &[
    "Fn",
    "call",
    "curry",
    "is_def_var",
    "is_def_fn",
    "is_shared",
    "type_of",
    "print",
    "debug",
];

impl ScriptHost {
    /// A host for these skills; `home` is where rehearsals start.
    pub fn new(skills: Vec<SkillSignature>, home: Pose) -> ScriptHost {
        ScriptHost {
            skills,
            limits: Limits::default(),
            home,
        }
    }

    /// Other sandbox limits.
    pub fn with_limits(mut self, limits: Limits) -> ScriptHost {
        self.limits = limits;
        self
    }

    /// The skills scripts can call.
    pub fn skills(&self) -> &[SkillSignature] {
        &self.skills
    }

    /// Parses `source`, checks every call against the registry and the scene, and
    /// rehearses it (skills recorded, not executed) so that limits and dynamic errors
    /// show before anything moves.
    pub fn check(&self, name: &str, source: &str, scene: &Scene) -> Result<Script, CheckFailed> {
        let checker = self.engine(Arc::new(Mutex::new(RunState::new(DryRun::new(
            scene.clone(),
            self.home,
        )))));
        let ast = checker
            .compile_with_scope(&rhai::Scope::new(), source)
            .map_err(|error| {
                CheckFailed(vec![ScriptError {
                    script: name.to_string(),
                    line: error.1.line(),
                    kind: ErrorKind::Syntax,
                    message: error.0.to_string(),
                }])
            })?;
        drop(checker);
        let errors = self.static_errors(name, &ast, scene);
        if !errors.is_empty() {
            return Err(CheckFailed(errors));
        }
        let mut script = Script {
            name: name.to_string(),
            source: source.to_string(),
            ast,
            rehearsed: Vec::new(),
        };
        let (rehearsal, result) = self.run(&script, DryRun::new(scene.clone(), self.home));
        match result {
            Ok(_) => {
                script.rehearsed = rehearsal.log.into_iter().map(|(call, _)| call).collect();
                Ok(script)
            }
            Err(mut error) => {
                if error.kind == ErrorKind::SkillFailed {
                    error.kind = ErrorKind::Check;
                }
                error.message = format!("{} (found by a rehearsal)", error.message);
                Err(CheckFailed(vec![error]))
            }
        }
    }

    /// Runs a checked script with `executor`; gives the executor back with the result.
    pub fn run<E: Executor + 'static>(
        &self,
        script: &Script,
        executor: E,
    ) -> (E, Result<RunReport, ScriptError>) {
        let state = Arc::new(Mutex::new(RunState::new(executor)));
        let engine = self.engine(state.clone());
        let result = engine.run_ast(&script.ast);
        drop(engine);
        let state = match Arc::try_unwrap(state) {
            Ok(mutex) => mutex
                .into_inner()
                .unwrap_or_else(|poison| poison.into_inner()),
            Err(_) => unreachable_state(),
        };
        let report = RunReport {
            calls: state.calls,
            output: state.output,
        };
        let result = match result {
            Ok(()) => Ok(report),
            Err(error) => Err(describe(&script.name, &error, &self.limits)),
        };
        (state.executor, result)
    }

    fn static_errors(&self, name: &str, ast: &rhai::AST, scene: &Scene) -> Vec<ScriptError> {
        let script_functions: BTreeSet<String> =
            ast.iter_functions().map(|f| f.name.to_string()).collect();
        let library = standard_function_names();
        let mut errors = Vec::new();
        ast.walk(&mut |path: &[ASTNode]| {
            let Some(ASTNode::Expr(Expr::FnCall(call, position))) = path.last() else {
                return true;
            };
            if call.is_operator_call() || call.is_qualified() {
                return true;
            }
            let function = call.name.as_str();
            let error = |message: String| ScriptError {
                script: name.to_string(),
                line: position.line(),
                kind: ErrorKind::Check,
                message,
            };
            if let Some(skill) = self.skills.iter().find(|s| s.id == function) {
                if call.args.len() != skill.params.len() {
                    errors.push(error(format!(
                        "`{function}` takes {} argument{}: {}; this call passes {}",
                        skill.params.len(),
                        if skill.params.len() == 1 { "" } else { "s" },
                        skill.display(),
                        call.args.len()
                    )));
                    return true;
                }
                for (arg, (slot, kind)) in call.args.iter().zip(&skill.params) {
                    if let Expr::StringConstant(id, _) = arg {
                        match scene.find(id) {
                            None => errors.push(error(format!(
                                "no object `{id}` in the scene for `{function}`'s `{slot}`; {kind}s in the scene: {}",
                                ids_of_kind(scene, kind)
                            ))),
                            Some(object) if &object.kind != kind => errors.push(error(format!(
                                "`{id}` is a {}, but `{function}`'s `{slot}` takes a {kind}; {kind}s in the scene: {}",
                                object.kind,
                                ids_of_kind(scene, kind)
                            ))),
                            Some(_) => {}
                        }
                    }
                }
                for (slot, kind) in &skill.fixtures {
                    let count = scene.of_kind(kind).count();
                    if count != 1 {
                        errors.push(error(format!(
                            "`{function}` needs exactly one {kind} in the scene (its `{slot}`), found {count}"
                        )));
                    }
                }
            } else if !(script_functions.contains(function)
                || API_FUNCTIONS.contains(&function)
                || KEYWORD_FUNCTIONS.contains(&function)
                || library.contains(function))
            {
                errors.push(error(self.unknown_function_message(function)));
            }
            true
        });
        errors
    }

    fn unknown_function_message(&self, function: &str) -> String {
        let mut by_distance: Vec<(usize, &str)> = self
            .skills
            .iter()
            .map(|s| (edit_distance(function, &s.id), s.id.as_str()))
            .collect();
        by_distance.sort();
        let close: Vec<&str> = by_distance
            .iter()
            .filter(|(d, _)| *d <= 3)
            .map(|(_, id)| *id)
            .take(3)
            .collect();
        let all: Vec<&str> = self.skills.iter().map(|s| s.id.as_str()).collect();
        let hint = if close.is_empty() {
            String::new()
        } else {
            format!("did you mean {}? ", close.join(" or "))
        };
        format!(
            "unknown skill or function `{function}`; {hint}skills: {}",
            all.join(", ")
        )
    }

    fn engine<E: Executor + 'static>(&self, state: Arc<Mutex<RunState<E>>>) -> Engine {
        let mut engine = sandboxed(self.limits);

        let printed = state.clone();
        engine.on_print(move |text| lock(&printed).output.push(text.to_string()));
        let debugged = state.clone();
        engine.on_debug(move |text, _, position| {
            lock(&debugged).output.push(format!(
                "[debug line {}] {text}",
                position.line().unwrap_or(0)
            ))
        });

        engine
            .register_type_with_name::<ScriptObject>("Object")
            .register_get("id", |o: &mut ScriptObject| o.id.clone())
            .register_get("kind", |o: &mut ScriptObject| o.kind.clone())
            .register_get("x", |o: &mut ScriptObject| o.x)
            .register_get("y", |o: &mut ScriptObject| o.y)
            .register_get("z", |o: &mut ScriptObject| o.z)
            .register_get("yaw_deg", |o: &mut ScriptObject| o.yaw_deg)
            .register_fn("to_string", |o: &mut ScriptObject| {
                format!(
                    "{} ({}) at ({:.3}, {:.3}, {:.3})",
                    o.id, o.kind, o.x, o.y, o.z
                )
            });
        engine
            .register_type_with_name::<ScriptScene>("Scene")
            .register_fn("objects", |s: &mut ScriptScene, kind: ImmutableString| {
                s.0.of_kind(&kind)
                    .map(|o| Dynamic::from(ScriptObject::of(o)))
                    .collect::<Array>()
            })
            .register_fn("all", |s: &mut ScriptScene| {
                s.0.objects
                    .iter()
                    .map(|o| Dynamic::from(ScriptObject::of(o)))
                    .collect::<Array>()
            })
            .register_fn("ids", |s: &mut ScriptScene| {
                s.0.objects
                    .iter()
                    .map(|o| Dynamic::from(o.id.0.clone()))
                    .collect::<Array>()
            })
            .register_fn("has", |s: &mut ScriptScene, id: ImmutableString| {
                s.0.find(&id).is_some()
            })
            .register_fn("find", |s: &mut ScriptScene, id: ImmutableString| {
                match s.0.find(&id) {
                    Some(o) => Dynamic::from(ScriptObject::of(o)),
                    None => Dynamic::UNIT,
                }
            });
        engine
            .register_type_with_name::<ScriptPose>("Pose")
            .register_get("x", |p: &mut ScriptPose| p.x)
            .register_get("y", |p: &mut ScriptPose| p.y)
            .register_get("z", |p: &mut ScriptPose| p.z)
            .register_get("gripper", |p: &mut ScriptPose| p.gripper);

        let for_scene = state.clone();
        engine.register_fn("scene", move || {
            ScriptScene(Arc::new(lock(&for_scene).executor.scene()))
        });
        let for_robot = state.clone();
        engine.register_fn("robot", move || {
            let state = lock(&for_robot);
            let pose = state.executor.robot_pose();
            ScriptPose {
                x: pose.position.x,
                y: pose.position.y,
                z: pose.position.z,
                gripper: state.executor.gripper(),
            }
        });
        let for_home = state.clone();
        engine.register_fn(
            "home",
            move |context: NativeCallContext| -> Result<(), Box<EvalAltResult>> {
                lock(&for_home).executor.home().map_err(|reason| {
                    Box::new(EvalAltResult::ErrorRuntime(
                        Dynamic::from(format!("home() failed: {reason}")),
                        context.call_position(),
                    ))
                })
            },
        );

        for skill in &self.skills {
            let by_id = SkillFunction {
                skill: skill.clone(),
                state: state.clone(),
            };
            engine.register_raw_fn(
                skill.id.clone(),
                vec![TypeId::of::<ImmutableString>(); skill.params.len()],
                move |context, args| {
                    let ids = args
                        .iter()
                        .map(|a| a.clone_cast::<ImmutableString>().to_string())
                        .collect();
                    by_id.call(ids, context.call_position())
                },
            );
            if skill.params.len() == 1 {
                // `pick_cube(cube)` for a cube from `scene().objects("cube")`.
                let by_object = SkillFunction {
                    skill: skill.clone(),
                    state: state.clone(),
                };
                engine.register_raw_fn(
                    skill.id.clone(),
                    [TypeId::of::<ScriptObject>()],
                    move |context, args| {
                        let id = args[0].clone_cast::<ScriptObject>().id.to_string();
                        by_object.call(vec![id], context.call_position())
                    },
                );
            }
        }
        engine
    }
}

struct RunState<E> {
    executor: E,
    calls: Vec<(SkillCall, Outcome)>,
    output: Vec<String>,
}

impl<E> RunState<E> {
    fn new(executor: E) -> RunState<E> {
        RunState {
            executor,
            calls: Vec::new(),
            output: Vec::new(),
        }
    }
}

fn lock<E>(state: &Mutex<RunState<E>>) -> MutexGuard<'_, RunState<E>> {
    state.lock().unwrap_or_else(|poison| poison.into_inner())
}

#[allow(clippy::panic)]
fn unreachable_state() -> ! {
    // The engine, the only other owner of the state, is dropped before this point.
    panic!("script state still shared after the engine was dropped")
}

struct SkillFunction<E> {
    skill: SkillSignature,
    state: Arc<Mutex<RunState<E>>>,
}

impl<E: Executor> SkillFunction<E> {
    fn call(&self, args: Vec<String>, position: Position) -> Result<Map, Box<EvalAltResult>> {
        let mut state = lock(&self.state);
        let call = SkillCall {
            skill: self.skill.id.clone(),
            args,
            line: position.line().unwrap_or(0),
            step: state.calls.len() + 1,
        };
        let failure = |reason: String| {
            let mut error = Map::new();
            error.insert("skill".into(), call.skill.clone().into());
            error.insert("called".into(), call.display().into());
            error.insert("step".into(), (call.step as i64).into());
            error.insert("line".into(), (call.line as i64).into());
            error.insert("reason".into(), reason.into());
            Box::new(EvalAltResult::ErrorRuntime(error.into(), position))
        };
        let scene = state.executor.scene();
        self.skill.check_call(&call.args, &scene).map_err(failure)?;
        let outcome = state.executor.execute(&call, &scene).map_err(failure)?;
        state.calls.push((call.clone(), outcome.clone()));
        if !outcome.success {
            return Err(failure(outcome.detail));
        }
        let mut result = Map::new();
        result.insert("skill".into(), call.skill.clone().into());
        result.insert("ok".into(), true.into());
        result.insert("detail".into(), outcome.detail.into());
        Ok(result)
    }
}

#[derive(Debug, Clone)]
struct ScriptObject {
    id: ImmutableString,
    kind: ImmutableString,
    x: f64,
    y: f64,
    z: f64,
    yaw_deg: f64,
}

impl ScriptObject {
    fn of(object: &drom_core::SceneObject) -> ScriptObject {
        ScriptObject {
            id: object.id.0.as_str().into(),
            kind: object.kind.as_str().into(),
            x: object.pose.position[0],
            y: object.pose.position[1],
            z: object.pose.position[2],
            yaw_deg: object.pose.yaw_rad.to_degrees(),
        }
    }
}

#[derive(Debug, Clone)]
struct ScriptScene(Arc<Scene>);

#[derive(Debug, Clone)]
struct ScriptPose {
    x: f64,
    y: f64,
    z: f64,
    gripper: f64,
}

/// The standard library's function names; the same for every engine, so listed once.
fn standard_function_names() -> &'static BTreeSet<String> {
    static NAMES: std::sync::OnceLock<BTreeSet<String>> = std::sync::OnceLock::new();
    NAMES.get_or_init(|| {
        Engine::new()
            .gen_fn_signatures(true)
            .into_iter()
            .filter_map(|signature| {
                let name = signature.split('(').next()?.trim();
                let name = name.rsplit(' ').next()?;
                Some(name.to_string())
            })
            .collect()
    })
}

/// Turns rhai's error into one for people, with the line of the innermost cause.
fn describe(script: &str, error: &EvalAltResult, limits: &Limits) -> ScriptError {
    let mut inner = error;
    while let EvalAltResult::ErrorInFunctionCall(_, _, cause, _) = inner {
        inner = cause;
    }
    let line = inner.position().line().or(error.position().line());
    let (kind, message) = match inner {
        EvalAltResult::ErrorTooManyOperations(_) => (
            ErrorKind::Limit,
            format!(
                "stopped after {} operations (an endless loop?); the limit keeps a script from hanging the robot",
                limits.max_operations
            ),
        ),
        EvalAltResult::ErrorStackOverflow(_) => (
            ErrorKind::Limit,
            format!(
                "function calls nested deeper than {} (runaway recursion?)",
                limits.max_call_levels
            ),
        ),
        EvalAltResult::ErrorDataTooLarge(what, _) => {
            (ErrorKind::Limit, format!("{what} over the sandbox limit"))
        }
        EvalAltResult::ErrorRuntime(value, _) => match value.read_lock::<Map>() {
            Some(map) if map.contains_key("reason") => {
                let field = |key: &str| map.get(key).map(|v| v.to_string()).unwrap_or_default();
                (
                    ErrorKind::SkillFailed,
                    format!(
                        "skill {} failed at step {}: {}",
                        field("called"),
                        field("step"),
                        field("reason")
                    ),
                )
            }
            _ => (ErrorKind::Runtime, format!("script error: {value}")),
        },
        EvalAltResult::ErrorFunctionNotFound(signature, _) => (
            ErrorKind::Runtime,
            format!("no function `{signature}` (wrong argument types?)"),
        ),
        other => (ErrorKind::Runtime, other.to_string()),
    };
    ScriptError {
        script: script.to_string(),
        line,
        kind,
        message,
    }
}

/// Levenshtein distance, for "did you mean" hints.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut previous: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut current = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let substitution = previous[j] + usize::from(ca != *cb);
            current[j + 1] = substitution.min(previous[j + 1] + 1).min(current[j] + 1);
        }
        previous = current;
    }
    previous[b.len()]
}
