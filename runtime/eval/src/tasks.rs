//! `drom eval tasks`: long-horizon requests end to end in the simulator. Each request is
//! routed and planned by [`drom_session::Pipeline::script_for`], its script checked and
//! run on the simulated robot (every call judged by its skill's `success.rhai`), and the
//! task judged by the world it leaves: the line's [`Goal`]s on the final snapshot. The
//! paper's Table `tab:drom_performance`.
//!
//! Three figures per request, reported side by side: `task_success` (the goal holds in
//! the final world: the headline), `plan_correct` (the plan is one of the line's gold
//! plans) and `calls_ok` (every call passed its own check). A wrong plan can run with
//! every call passing; only the first figure says the task was done.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use drom_core::SceneFile;
use drom_core::plan::PlanStep;
use drom_core::skill::{PoseRange, Skill};
use drom_host::executor::CandidateSource;
use drom_host::robot::Robot;
use drom_plugin_sdk::Driver;
use drom_session::{CallRecord, Pipeline, Route};
use serde::Serialize;

use crate::EvalError;
use crate::goal::{Goal, GoalVerdict, judge};
use crate::labelled::{Gold, Labelled};
use crate::stats::matches_gold;

/// A labelled multi-step line in its own scene.
#[derive(Debug, Clone)]
pub struct TaskCase {
    /// The request.
    pub text: String,
    /// The base scene with only the cubes the line's `scene.cubes` lists.
    pub scene: SceneFile,
    /// The valid plans; `None` out of scope.
    pub gold: Option<Vec<Vec<PlanStep>>>,
    /// The kind the line declares; `other` when it declares none, `ood` out of scope.
    pub task: String,
    /// What the final world must show; empty when the line gives no goal.
    pub goal: Vec<Goal>,
}

/// `base` with only the cubes a line's `scene.cubes` lists (all of them when it lists
/// none).
pub fn line_scene(record: &serde_json::Value, base: &SceneFile) -> Result<SceneFile, String> {
    let mut scene = base.clone();
    if let Some(cubes) = record["scene"]["cubes"].as_array() {
        let wanted: Vec<&str> = cubes.iter().filter_map(|c| c.as_str()).collect();
        if let Some(id) = wanted
            .iter()
            .find(|id| base.scene.find(id).is_none_or(|o| o.kind != "cube"))
        {
            return Err(format!("cube `{id}` is not in the base scene"));
        }
        scene
            .scene
            .objects
            .retain(|o| o.kind != "cube" || wanted.contains(&o.id.0.as_str()));
    }
    Ok(scene)
}

/// Lines of a planner file (`{"text", "scene": {"cubes"}, "plans", "task", "goal"}` or
/// `{"text", "ood": true}`), each in `base` with only the cubes it lists.
pub fn read_cases(path: &Path, base: &SceneFile) -> Result<Vec<TaskCase>, EvalError> {
    let mut cases = Vec::new();
    for Labelled {
        line,
        text,
        gold,
        record,
    } in crate::labelled::read(path)?
    {
        let problem = |problem: String| EvalError::Line {
            path: path.to_path_buf(),
            line,
            problem,
        };
        let scene = line_scene(&record, base).map_err(problem)?;
        let (gold, task, goal) = match gold {
            Gold::Ood => (None, "ood".to_string(), Vec::new()),
            Gold::Plans { plans, task, goal } => (
                Some(plans),
                task.unwrap_or_else(|| "other".to_string()),
                goal,
            ),
            Gold::Skill { .. } => {
                return Err(problem(
                    "a single-skill line; planner files give `plans` or `\"ood\": true`"
                        .to_string(),
                ));
            }
        };
        cases.push(TaskCase {
            text,
            scene,
            gold,
            task,
            goal,
        });
    }
    Ok(cases)
}

/// The cases of the kinds in `kinds`; with none named, every case whose line gives a goal
/// (the kinds the data file can judge on the final world).
pub fn select(cases: Vec<TaskCase>, kinds: &[String]) -> Vec<TaskCase> {
    cases
        .into_iter()
        .filter(|case| {
            if kinds.is_empty() {
                !case.goal.is_empty()
            } else {
                kinds.contains(&case.task)
            }
        })
        .collect()
}

/// How [`tasks`] lays out and runs each request.
#[derive(Debug, Clone)]
pub struct TasksOptions {
    /// Seed of the object placements.
    pub placement_seed: u64,
    /// Keep the drawer at the scene file's pose instead of drawing it from its range.
    pub fixed_drawer: bool,
    /// The simulated robot's id (scripts start at its home pose).
    pub robot: String,
    /// Simulated seconds the world settles after a run before it is judged.
    pub settle_s: f64,
}

/// One request.
#[derive(Debug, Clone, Serialize)]
pub struct TaskRecord {
    /// The request.
    pub text: String,
    /// The kind its line declares.
    pub task_kind: String,
    /// Where the pipeline sent it, and why.
    pub route: Route,
    /// The calls planned; `None` for a refusal.
    pub plan: Option<Vec<PlanStep>>,
    /// The plan is one of the line's gold plans.
    pub plan_correct: bool,
    /// Every call as it ran.
    pub calls: Vec<CallRecord>,
    /// The script ran and every call passed its skill's own check.
    pub calls_ok: bool,
    /// The line's goal holds in the final world; `None` when the line gives no goal.
    pub task_success: Option<bool>,
    /// The goals that do not hold, and what the world shows instead.
    pub unmet: Vec<String>,
    /// The first thing that went wrong: a refusal, a script error, a failed call.
    pub failure: Option<String>,
    /// Where every object started, `[x, y, z, yaw_deg]`.
    pub objects: BTreeMap<String, [f64; 4]>,
}

/// Per task kind.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TaskTally {
    /// Requests.
    pub n: usize,
    /// Requests with a goal, judged on the final world.
    pub checked: usize,
    /// Of those, the requests whose goal holds; `None` when no line of the kind gives a
    /// goal: the kind has no final-state check.
    pub task_success: Option<usize>,
    /// Requests planned as one of their gold plans.
    pub plan_correct: usize,
    /// Requests whose script ran with every call passing its own check.
    pub calls_ok: usize,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct TasksReport {
    /// Per task kind.
    pub per_task: BTreeMap<String, TaskTally>,
    /// Every request, in order.
    pub records: Vec<TaskRecord>,
}

/// Runs every case on `robot`, candidates from `source`; `progress` hears of each.
pub fn tasks(
    pipeline: &Pipeline<'_>,
    robot: Robot,
    source: CandidateSource,
    cases: &[TaskCase],
    options: &TasksOptions,
    progress: &mut dyn FnMut(&TaskRecord),
) -> Result<TasksReport, EvalError> {
    let registry = pipeline.registry;
    let skills = &registry.skills.skills;
    let host = registry.script_host(Some(&options.robot));
    let opening = opening_skills(skills);
    let (mut robot, mut source) = (robot, source);
    let mut per_task: BTreeMap<String, TaskTally> = BTreeMap::new();
    let mut records = Vec::with_capacity(cases.len());
    for (index, case) in cases.iter().enumerate() {
        let scene = layout(case, skills, &opening, options, index)?;
        let world = registry.world(&scene);
        let scripted = pipeline.script_for(&case.text, &world)?;
        let plan_correct = matches_gold(&case.gold, &scripted.plan);
        let mut calls = Vec::new();
        let mut ran = false;
        let failure = match &scripted.script {
            None => Some(scripted.refusal.as_ref().map_or_else(
                || "no plan".to_string(),
                |r| format!("refused: {}", r.reason),
            )),
            Some(script) => match host.check("task.rhai", script, &scene.scene) {
                Err(failed) => Some(failed.to_string()),
                Ok(checked) => {
                    let run = drom_session::run_on_robot(
                        &host,
                        &checked,
                        skills.clone(),
                        robot,
                        source,
                        drom_session::RobotRunOptions {
                            scene: Some(scene.clone()),
                            frames: None,
                            observer: None,
                        },
                    )
                    .map_err(|failed| failed.error)?;
                    ran = true;
                    (robot, source) = (run.robot, run.source);
                    calls = run.outcome.calls;
                    run.outcome.error.or_else(|| {
                        calls
                            .iter()
                            .find(|c| !c.success)
                            .map(|c| format!("{}: {}", c.call, c.detail))
                    })
                }
            },
        };
        let calls_ok = ran && failure.is_none();
        let verdict = if case.goal.is_empty() {
            None
        } else if ran {
            let snapshot = robot
                .driver
                .query(&serde_json::json!({"wait_s": options.settle_s}))
                .map_err(|e| EvalError::Robot(format!("the simulator's final state: {e}")))?;
            Some(judge(&case.goal, &snapshot))
        } else {
            // Nothing ran: the world is the scene as laid out, where the task is undone.
            Some(GoalVerdict {
                success: false,
                unmet: vec!["nothing ran".to_string()],
            })
        };
        let tally = per_task.entry(case.task.clone()).or_default();
        tally.n += 1;
        tally.plan_correct += usize::from(plan_correct);
        tally.calls_ok += usize::from(calls_ok);
        if let Some(verdict) = &verdict {
            tally.checked += 1;
            *tally.task_success.get_or_insert(0) += usize::from(verdict.success);
        }
        let record = TaskRecord {
            text: case.text.clone(),
            task_kind: case.task.clone(),
            route: scripted.route,
            plan: scripted.plan,
            plan_correct,
            calls,
            calls_ok,
            task_success: verdict.as_ref().map(|v| v.success),
            unmet: verdict.map(|v| v.unmet).unwrap_or_default(),
            failure,
            objects: scene
                .scene
                .objects
                .iter()
                .map(|o| {
                    let p = o.pose.position;
                    (
                        o.id.0.clone(),
                        [p[0], p[1], p[2], o.pose.yaw_rad.to_degrees()],
                    )
                })
                .collect(),
        };
        progress(&record);
        records.push(record);
    }
    Ok(TasksReport { per_task, records })
}

/// Skills whose effects open the drawer: a plan that calls one needs room in front of it.
fn opening_skills(skills: &[Skill]) -> BTreeSet<String> {
    skills
        .iter()
        .filter(|s| {
            s.spec
                .effects
                .iter()
                .any(|e| !e.negated && e.predicate == "drawer_open")
        })
        .map(|s| s.spec.id.0.clone())
        .collect()
}

/// The case's scene with its named cubes scattered and, unless fixed, its drawer drawn;
/// a drawer drawn where the cubes cannot fit in front of it is drawn again.
fn layout(
    case: &TaskCase,
    skills: &[Skill],
    opening: &BTreeSet<String>,
    options: &TasksOptions,
    index: usize,
) -> Result<SceneFile, EvalError> {
    let mut scene = case.scene.clone();
    let gold = case.gold.as_deref().unwrap_or_default();
    let mut named: BTreeSet<String> = gold
        .iter()
        .flatten()
        .filter_map(|step| step.object.clone())
        .collect();
    if gold.is_empty() {
        named = scene.scene.objects.iter().map(|o| o.id.0.clone()).collect();
    }
    let opens_drawer = gold
        .iter()
        .flatten()
        .any(|step| opening.contains(&step.action));
    let placement_seed = options.placement_seed * 1_000_003 + index as u64;
    let mut placed = Err("no layout tried".to_string());
    for attempt in 0..50u64 {
        if !options.fixed_drawer {
            place_drawer(&mut scene, skills, placement_seed + attempt * 7_777);
        }
        placed = scatter_cubes(&mut scene, skills, placement_seed, &named, opens_drawer);
        if placed.is_ok() || options.fixed_drawer {
            break;
        }
    }
    placed.map_err(|problem| EvalError::Layout {
        text: case.text.clone(),
        problem,
    })?;
    Ok(scene)
}

/// How far `open_drawer` pulls the drawer towards the robot (its demos pull 0.22 m).
const DRAWER_OPEN_TRAVEL_M: f64 = 0.22;
/// Cube centres stay this far towards the robot from the open drawer's handle: a hand
/// gripping a cube reaches 10.4 cm from it at the handle's height (the palm's 20 × 6 cm
/// turned any way), the bar is 1 cm thick, and 1.5 cm is left for the model's error. At
/// 8 cm the palm's corner met the open handle when the cube stood at the limit turned
/// about 50° (2 of 30 requests: the cube pushed 5 cm away).
const DRAWER_CLEARANCE_M: f64 = 0.13;
/// Cubes no plan names wait in a row on the robot's left, beyond every skill's range.
const PARKING_Y_M: f64 = 0.45;
/// Neighbouring cubes at least this far apart leave room for the open fingers (8 cm).
const CUBE_SPACING_M: f64 = 0.09;

/// Places the cubes `named` at random, 9 cm or more apart, where every skill that acts
/// on a cube was trained to find one ([`shared_range`]; x 0.30–0.50 m, y ±0.10 m when no
/// skill says), in front of the drawer's sweep when a plan opens it; parks the scene's
/// other cubes in a row on the robot's left, so they neither crowd the named ones nor
/// stand in a skill's way.
pub fn scatter_cubes(
    scene: &mut SceneFile,
    skills: &[Skill],
    seed: u64,
    named: &BTreeSet<String>,
    opens_drawer: bool,
) -> Result<(), String> {
    let range = shared_range(skills, "cube");
    let (x, y) = range.map_or(([0.30, 0.50], [-0.10, 0.10]), |r| (r.x, r.y));
    place_cubes(scene, x, y, seed, named, opens_drawer)
}

/// Where objects of `kind` may lie for every skill that acts on one: the intersection of
/// the augmentation ranges of every slot of that kind; `None` when no skill gives one or
/// they do not overlap.
pub fn shared_range(skills: &[Skill], kind: &str) -> Option<PoseRange> {
    let mut shared: Option<PoseRange> = None;
    for skill in skills {
        for (slot, range) in skill
            .spec
            .objects
            .iter()
            .zip(&skill.spec.augmentation.ranges)
        {
            let Some(range) = range.as_ref().filter(|_| slot.kind == kind) else {
                continue;
            };
            shared = Some(match shared {
                None => *range,
                Some(mut s) => {
                    let meet = |a: &mut [f64; 2], b: [f64; 2]| {
                        a[0] = a[0].max(b[0]);
                        a[1] = a[1].min(b[1]);
                    };
                    meet(&mut s.x, range.x);
                    meet(&mut s.y, range.y);
                    meet(&mut s.z, range.z);
                    meet(&mut s.yaw_rad, range.yaw_rad);
                    s
                }
            });
        }
    }
    shared.filter(|r| r.x[0] <= r.x[1] && r.y[0] <= r.y[1] && r.yaw_rad[0] <= r.yaw_rad[1])
}

/// Places the cubes `named` in `x` × `y`, as [`scatter_cubes`] says.
pub fn place_cubes(
    scene: &mut SceneFile,
    x: [f64; 2],
    y: [f64; 2],
    seed: u64,
    named: &BTreeSet<String>,
    opens_drawer: bool,
) -> Result<(), String> {
    use rand::{Rng, SeedableRng};
    // In the drawer's frame (x towards the robot) a cube must lie beyond the open handle
    // and the clearance, whatever the drawer's yaw.
    let drawer = scene
        .scene
        .of_kind("drawer")
        .next()
        .filter(|_| opens_drawer)
        .map(|d| d.pose);
    let clear_of_drawer = |spot: [f64; 2]| {
        drawer.is_none_or(|d| {
            let (dx, dy) = (spot[0] - d.position[0], spot[1] - d.position[1]);
            dx * d.yaw_rad.cos() + dy * d.yaw_rad.sin() >= DRAWER_OPEN_TRAVEL_M + DRAWER_CLEARANCE_M
        })
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let named_count = scene
        .scene
        .objects
        .iter()
        .filter(|o| o.kind == "cube" && named.contains(&o.id.0))
        .count();
    // Whole layouts are drawn until one fits: cube by cube, an early cube in the middle
    // can leave no room for the last.
    let spots = (0..200)
        .find_map(|_| {
            let mut placed: Vec<[f64; 2]> = Vec::with_capacity(named_count);
            for _ in 0..named_count {
                let spot = (0..200).find_map(|_| {
                    let candidate = [rng.random_range(x[0]..x[1]), rng.random_range(y[0]..y[1])];
                    (clear_of_drawer(candidate)
                        && placed.iter().all(|p| {
                            (p[0] - candidate[0]).hypot(p[1] - candidate[1]) >= CUBE_SPACING_M
                        }))
                    .then_some(candidate)
                })?;
                placed.push(spot);
            }
            Some(placed)
        })
        .ok_or_else(|| {
            format!(
                "no room for {named_count} cubes {:.0} cm apart in x {:.2}..{:.2}, y {:.2}..{:.2}{}",
                CUBE_SPACING_M * 1e2,
                x[0],
                x[1],
                y[0],
                y[1],
                if drawer.is_some() {
                    format!(
                        ", {:.0} cm in front of the open drawer's handle",
                        DRAWER_CLEARANCE_M * 1e2
                    )
                } else {
                    String::new()
                }
            )
        })?;
    let mut spots = spots.into_iter();
    let mut parked = 0usize;
    for object in scene.scene.objects.iter_mut().filter(|o| o.kind == "cube") {
        let spot = if named.contains(&object.id.0) {
            spots.next()
        } else {
            None
        };
        match spot {
            Some(spot) => {
                object.pose.position = [spot[0], spot[1], 0.0];
                object.pose.yaw_rad = rng.random_range(0.0..std::f64::consts::FRAC_PI_2);
            }
            None => {
                object.pose.position = [0.20 + CUBE_SPACING_M * parked as f64, PARKING_Y_M, 0.0];
                object.pose.yaw_rad = 0.0;
                parked += 1;
            }
        }
    }
    Ok(())
}

/// Moves the scene's drawer to a pose drawn from the drawer skills' shared range
/// ([`shared_range`], its height kept), so requests do not all meet it at one pose;
/// without a drawer or that range nothing changes.
pub fn place_drawer(scene: &mut SceneFile, skills: &[Skill], seed: u64) {
    use rand::{Rng, SeedableRng};
    let Some(range) = shared_range(skills, "drawer") else {
        return;
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x00d7_a3e5);
    let mut draw = |interval: [f64; 2]| {
        if interval[1] > interval[0] {
            rng.random_range(interval[0]..interval[1])
        } else {
            interval[0]
        }
    };
    let (x, y, yaw) = (draw(range.x), draw(range.y), draw(range.yaw_rad));
    for object in scene
        .scene
        .objects
        .iter_mut()
        .filter(|o| o.kind == "drawer")
    {
        object.pose.position[0] = x;
        object.pose.position[1] = y;
        object.pose.yaw_rad = yaw;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn root() -> std::path::PathBuf {
        std::path::Path::new(
            &*std::env::var("CARGO_MANIFEST_DIR")
                .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
        )
        .join("../..")
    }

    fn table() -> SceneFile {
        SceneFile::load(&root().join("scenes/table.yaml")).unwrap()
    }

    fn skills() -> Vec<Skill> {
        let robots = drom_core::robot::load_robots(&root().join("robots"));
        drom_core::skill::load_skills(&root().join("skills"), &robots).skills
    }

    #[test]
    fn the_bundled_skills_share_where_cubes_and_the_drawer_lie() {
        let skills = skills();
        let cube = shared_range(&skills, "cube").unwrap();
        assert_eq!((cube.x, cube.y), ([0.30, 0.5], [-0.1, 0.1]));
        let drawer = shared_range(&skills, "drawer").unwrap();
        assert_eq!((drawer.x, drawer.y), ([0.64, 0.76], [-0.12, 0.12]));
        assert!(shared_range(&skills, "dragon").is_none());
    }

    #[test]
    fn named_cubes_are_spread_in_range_and_out_of_the_open_drawers_way() {
        let named: BTreeSet<String> = ["red", "blue", "green"].map(String::from).into();
        for seed in 0..20 {
            let mut scene = table();
            place_cubes(&mut scene, [0.30, 0.50], [-0.10, 0.10], seed, &named, true).unwrap();
            let cubes: Vec<_> = scene.scene.of_kind("cube").collect();
            let placed: Vec<_> = cubes.iter().filter(|c| named.contains(&c.id.0)).collect();
            assert_eq!(placed.len(), 3);
            for cube in &placed {
                let [x, y, _] = cube.pose.position;
                // The drawer's handle comes to x 0.48 when open; 13 cm clearance.
                assert!(
                    (0.30..=0.35 + 1e-9).contains(&x) && (-0.10..=0.10).contains(&y),
                    "{x} {y}"
                );
            }
            for (i, a) in placed.iter().enumerate() {
                for b in &placed[i + 1..] {
                    let (pa, pb) = (a.pose.position, b.pose.position);
                    assert!((pa[0] - pb[0]).hypot(pa[1] - pb[1]) >= CUBE_SPACING_M);
                }
            }
            for cube in cubes.iter().filter(|c| !named.contains(&c.id.0)) {
                assert_eq!(
                    cube.pose.position[1], PARKING_Y_M,
                    "{} is parked",
                    cube.id.0
                );
            }
        }
    }

    #[test]
    fn a_turned_drawer_keeps_the_cubes_in_front_of_its_open_handle_in_its_own_frame() {
        let named: BTreeSet<String> = ["red", "blue"].map(String::from).into();
        let mut fitted = 0;
        for seed in 0..20 {
            let mut scene = table();
            for object in scene
                .scene
                .objects
                .iter_mut()
                .filter(|o| o.kind == "drawer")
            {
                object.pose.position = [0.76, 0.10, 0.12];
                object.pose.yaw_rad = 160f64.to_radians();
            }
            if place_cubes(&mut scene, [0.30, 0.50], [-0.10, 0.10], seed, &named, true).is_err() {
                continue;
            }
            fitted += 1;
            let drawer = scene.scene.of_kind("drawer").next().unwrap().pose;
            for id in &named {
                let p = scene.scene.find(id).unwrap().pose.position;
                let (dx, dy) = (p[0] - drawer.position[0], p[1] - drawer.position[1]);
                let ahead = dx * drawer.yaw_rad.cos() + dy * drawer.yaw_rad.sin();
                assert!(ahead >= 0.35 - 1e-9, "{id} only {ahead:.3} m in front");
            }
        }
        assert!(
            fitted > 10,
            "two cubes fitted in front in {fitted} of 20 layouts"
        );
    }

    #[test]
    fn without_the_drawer_the_whole_range_is_used_and_overcrowding_is_an_error() {
        let named: BTreeSet<String> = ["red", "blue"].map(String::from).into();
        let reach = (0..40)
            .map(|seed| {
                let mut scene = table();
                place_cubes(&mut scene, [0.30, 0.50], [-0.10, 0.10], seed, &named, false).unwrap();
                scene.scene.find("red").unwrap().pose.position[0]
            })
            .fold(0.0, f64::max);
        assert!(reach > 0.42, "red never placed beyond x {reach}");
        let all: BTreeSet<String> = table()
            .scene
            .objects
            .iter()
            .map(|o| o.id.0.clone())
            .collect();
        let mut scene = table();
        let error =
            place_cubes(&mut scene, [0.30, 0.34], [-0.02, 0.02], 0, &all, false).unwrap_err();
        assert!(error.contains("no room for 7 cubes"), "{error}");
    }
}
