//! `drom eval sim`: each simulated skill run alone at object poses drawn from its ranges,
//! through the full executor (candidates → feasibility → safety envelope → driver), judged
//! by its `success.rhai`. The layout of the paper's Table `tab:results_sim`.

use std::collections::BTreeMap;
use std::process::ExitCode;

use anyhow::Context;
use drom_core::robot::RobotSpec;
use drom_core::skill::{PoseRange, Skill};
use drom_core::{Trajectory, Waypoint};
use drom_diffusion::{DiffusionModel, RankLimits, SampleOptions, rank};
use drom_dmp::{AugmentOptions, augment_skill};
use drom_host::plugin::SearchPath;
use drom_host::robot::Robot;
use drom_host::rollout::{SimSkill, first_feasible};
use drom_host::timing::TimingOptions;
use drom_language::Encoder;
use drom_plugin_sdk::Driver;
use drom_script::{FailureCategory, Verdict};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use crate::Cli;
use crate::diffusion::{ModelArgs, ready};
use crate::load::{load, print_errors};

/// Where trajectories come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    /// The diffusion model: 10 candidates ranked, the first feasible one executed (the system).
    Diffusion,
    /// The DMP rollout the augmentation would add to the dataset: replaying these is the
    /// paper's validation of augmented data.
    Dmp,
}

#[derive(clap::Args)]
pub struct EvalSimArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Skills to evaluate (default: every skill with a `simulation:` section).
    #[arg(long = "skill")]
    only: Vec<String>,
    /// Rollouts per skill and seed.
    #[arg(long, default_value_t = 50)]
    rollouts: usize,
    /// Seeds; the table reports mean ± std over them.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Widen every object range by this fraction of its width (0.2: 20% wider).
    #[arg(long, default_value_t = 0.0)]
    expand: f64,
    /// Trajectory source.
    #[arg(long, value_enum, default_value = "diffusion")]
    source: Source,
    /// Candidates sampled per rollout (diffusion).
    #[arg(long, default_value_t = 10)]
    candidates: usize,
    /// Draws of candidates per rollout while none is feasible (diffusion), as the
    /// executor does.
    #[arg(long, default_value_t = drom_host::executor::DEFAULT_DRAWS)]
    draws: usize,
    /// Sampling temperature for every skill (default: each skill's `sampling.temperature`).
    #[arg(long)]
    temperature: Option<f64>,
}

/// Opens the simulated robot a skill runs on, with a hint when the plugin is not built.
pub fn open_robot(spec: &RobotSpec) -> anyhow::Result<Robot> {
    Robot::open(spec, &SearchPath::from_env()).with_context(|| {
        "the robot's plugins must be built next to `drom` (`cargo build --release -p drom-plugin-mujoco`) or found on DROM_PLUGIN_PATH".to_string()
    })
}

fn widen(range: &mut PoseRange, fraction: f64) {
    let grow = |interval: &mut [f64; 2]| {
        let half = 0.5 * fraction * (interval[1] - interval[0]);
        interval[0] -= half;
        interval[1] += half;
    };
    grow(&mut range.x);
    grow(&mut range.y);
    grow(&mut range.z);
    grow(&mut range.yaw_rad);
}

/// Rollout conditions: object poses, start and the DMP trajectory, from the augmentation
/// with an evaluation seed (never the dataset's).
/// Heights come from the simulator (`resting_z`), not the skill's z ranges.
fn conditions(
    skill: &Skill,
    robot: &RobotSpec,
    rollouts: usize,
    seed: u64,
    expand: f64,
    resting_z: &BTreeMap<String, f64>,
) -> anyhow::Result<(Vec<Trajectory>, Vec<Vec<drom_core::ObjectPose>>)> {
    let mut skill = skill.clone();
    skill.spec.augmentation.count = rollouts;
    let kinds: Vec<String> = skill.spec.objects.iter().map(|o| o.kind.clone()).collect();
    let settle = |range: &mut PoseRange, kind: &str| {
        if let Some(&z) = resting_z.get(kind) {
            range.z = [z, z];
        }
    };
    for (range, kind) in skill.spec.augmentation.ranges.iter_mut().zip(&kinds) {
        if let Some(range) = range {
            widen(range, expand);
            settle(range, kind);
        }
    }
    for demo in &mut skill.demos {
        for (range, kind) in demo.ranges.iter_mut().zip(&kinds) {
            widen(range, expand);
            settle(range, kind);
        }
    }
    let options = AugmentOptions {
        seed: 0x5e_0000 + seed,
        horizon: drom_core::DEFAULT_HORIZON,
    };
    let samples = augment_skill(&skill, &robot.workspace, &options)
        .with_context(|| format!("{}: drawing rollout conditions", skill.spec.id))?;
    Ok((samples.trajectories, samples.contexts))
}

/// The diffusion model as a script executor's candidate source: each call's objects from
/// the perceived scene, 10 candidates from the current pose, ranked best first.
pub fn diffusion_source(
    ready: crate::diffusion::Ready,
    n: usize,
) -> drom_host::executor::CandidateSource {
    let robots = ready.loaded.robots;
    let skills = ready.loaded.skills.skills;
    let mut generator = Generator {
        model: ready.model,
        encoder: ready.encoder,
        embeddings: BTreeMap::new(),
        temperature: None,
    };
    // Every call of a run draws its own noise (a run of many requests would otherwise
    // repeat one failure for every request that starts the same way), and the same
    // sequence of calls draws the same noise.
    let mut calls = 0u64;
    Box::new(move |call, scene, start| {
        let seed = calls;
        calls += 1;
        let skill = skills
            .iter()
            .find(|s| s.spec.id.0 == call.skill)
            .ok_or_else(|| format!("no skill `{}`", call.skill))?;
        let robot = robots
            .get(&skill.spec.robot)
            .ok_or_else(|| format!("robot `{}` is not loaded", skill.spec.robot))?;
        let objects: Vec<_> = drom_script::slot_objects(&skill.spec, &call.args, scene)?
            .into_iter()
            .map(|object| object.pose)
            .collect();
        let sampled = generator
            .candidates(skill, robot, &objects, start, n, seed)
            .map_err(|e| format!("{e:#}"))?;
        if sampled.accepted.is_empty() {
            return Err(sampled.none_accepted());
        }
        Ok(sampled.accepted)
    })
}

/// How one end-to-end task went.
pub struct Prepared {
    /// Every step ran and passed its check.
    pub success: bool,
    /// The calls as run.
    pub steps: Vec<String>,
    /// The first failure.
    pub failure: Option<String>,
}

impl Prepared {
    pub fn failed(why: &str) -> Prepared {
        Prepared {
            success: false,
            steps: Vec::new(),
            failure: Some(why.to_string()),
        }
    }
}

/// Puts a simulator in the state a scene file describes: the scene with a drawer if the
/// file has one, the file's objects the simulator knows at their poses. Returns the ids
/// it could not place.
pub fn reset_to_scene(
    robot: &mut Robot,
    scene: &drom_core::SceneFile,
) -> anyhow::Result<Vec<String>> {
    let name = if scene.scene.of_kind("drawer").next().is_some() {
        "drawer"
    } else {
        "cubes"
    };
    let inventory = drom_host::rollout::Inventory::of(robot, name).map_err(anyhow::Error::msg)?;
    let known: Vec<&String> = inventory.objects.values().flatten().collect();
    let mut skipped = Vec::new();
    let mut objects = Vec::new();
    for object in &scene.scene.objects {
        if !known.contains(&&object.id.0) {
            skipped.push(object.id.0.clone());
            continue;
        }
        let p = object.pose.position;
        objects.push(drom_plugin_sdk::ObjectState {
            id: object.id.0.clone(),
            kind: object.kind.clone(),
            pose: [p[0], p[1], p[2], object.pose.yaw_rad.to_degrees()],
        });
    }
    robot
        .driver
        .reset(&drom_plugin_sdk::ResetRequest::new(name, objects, 0))
        .map_err(|e| anyhow::anyhow!("simulator reset: {e}"))?;
    Ok(skipped)
}

/// A call's sampled candidates after ranking.
struct Sampled {
    /// Best first.
    accepted: Vec<Vec<Waypoint>>,
    /// Why each of the others was refused.
    rejected: Vec<String>,
}

impl Sampled {
    /// Why none can be run: every candidate refused by ranking.
    fn none_accepted(&self) -> String {
        format!(
            "ranking refused all {} sampled candidates: {}",
            self.rejected.len(),
            self.rejected.join("; ")
        )
    }
}

struct Generator {
    model: DiffusionModel,
    encoder: std::sync::Arc<Encoder>,
    embeddings: BTreeMap<String, Vec<f32>>,
    /// Overrides every skill's `sampling.temperature`.
    temperature: Option<f64>,
}

impl Generator {
    /// Candidates best first: accepted by rank order of consensus, then the rest.
    fn candidates(
        &mut self,
        skill: &Skill,
        robot: &RobotSpec,
        objects: &[drom_core::ObjectPose],
        start: &Waypoint,
        n: usize,
        seed: u64,
    ) -> anyhow::Result<Sampled> {
        let id = skill.spec.id.0.clone();
        if !self.embeddings.contains_key(&id) {
            let embedding = self
                .encoder
                .encode(&[skill.spec.description.as_str()])?
                .pop()
                .context("no embedding")?;
            self.embeddings.insert(id.clone(), embedding);
        }
        let meta = self.model.skill(&id)?;
        let limits = RankLimits::for_skill(meta, robot.workspace);
        let options = SampleOptions {
            ddim_steps: None,
            temperature: self.temperature.unwrap_or(skill.spec.sampling.temperature),
        };
        let sampled = self.model.sample_with(
            &id,
            &self.embeddings[&id],
            objects,
            start,
            n,
            seed,
            &options,
        )?;
        let ranked = rank(sampled, &limits);
        let mut accepted: Vec<_> = ranked
            .candidates
            .iter()
            .filter(|c| c.rejection.is_none())
            .collect();
        accepted.sort_by(|a, b| {
            a.score
                .unwrap_or(f64::MAX)
                .total_cmp(&b.score.unwrap_or(f64::MAX))
        });
        let rejected = ranked
            .candidates
            .iter()
            .filter_map(|c| c.rejection.as_ref())
            .map(|r| r.to_string())
            .collect();
        Ok(Sampled {
            accepted: accepted.into_iter().map(|c| c.waypoints.clone()).collect(),
            rejected,
        })
    }
}

pub fn eval_sim(cli: &Cli, args: &EvalSimArgs) -> anyhow::Result<ExitCode> {
    let (loaded, mut generator) = match args.source {
        Source::Diffusion => {
            let ready = ready(cli, &args.model)?;
            let generator = Generator {
                model: ready.model,
                encoder: ready.encoder,
                embeddings: BTreeMap::new(),
                temperature: args.temperature,
            };
            (ready.loaded, Some(generator))
        }
        Source::Dmp => {
            let loaded = load(cli)?;
            if !cli.json {
                print_errors(&loaded);
            }
            (loaded, None)
        }
    };
    let skills: Vec<&Skill> = loaded
        .skills
        .skills
        .iter()
        .filter(|s| s.spec.simulation.is_some())
        .filter(|s| args.only.is_empty() || args.only.contains(&s.spec.id.0))
        .collect();
    for wanted in &args.only {
        if !skills.iter().any(|s| &s.spec.id.0 == wanted) {
            anyhow::bail!(
                "no simulated skill `{wanted}` (skills with a `simulation:` section in skill.yaml)"
            );
        }
    }
    if skills.is_empty() {
        anyhow::bail!("no skill has a `simulation:` section");
    }
    let mut robots: BTreeMap<String, Robot> = BTreeMap::new();
    let total = skills.len() as u64 * args.seeds * args.rollouts as u64;
    let bar = if cli.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} rollouts [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
        )?
        .progress_chars("=> "),
    );
    let timing = TimingOptions::default();
    let mut table = Vec::new();
    for skill in &skills {
        let sim = SimSkill::new(skill)?;
        let spec = loaded.robots.get(&skill.spec.robot).with_context(|| {
            format!("{}: robot `{}` not loaded", skill.spec.id, skill.spec.robot)
        })?;
        if !robots.contains_key(&spec.id) {
            robots.insert(spec.id.clone(), open_robot(spec)?);
        }
        let robot = robots.get_mut(&spec.id).context("robot just opened")?;
        let resting_z = sim.resting_z(robot)?;
        let mut rates = Vec::new();
        let mut categories: BTreeMap<FailureCategory, usize> = BTreeMap::new();
        for seed in 0..args.seeds {
            let (trajectories, contexts) =
                conditions(skill, spec, args.rollouts, seed, args.expand, &resting_z)?;
            let mut successes = 0;
            for (index, (dmp, objects)) in trajectories.iter().zip(&contexts).enumerate() {
                bar.set_message(skill.spec.id.0.clone());
                let first = *dmp.first();
                let start_pose = start_pose(&first);
                let (ids, before) = match sim.reset(
                    robot,
                    objects,
                    start_pose,
                    first.gripper(),
                    seed,
                ) {
                    Ok(setup) => setup,
                    Err(error) => {
                        // A start or pose the simulator cannot set up: no motion is tried.
                        *categories
                            .entry(FailureCategory::UnfeasibleTrajectory)
                            .or_default() += 1;
                        if cli.json {
                            println!(
                                "{}",
                                json!({"skill": skill.spec.id.0, "seed": seed, "rollout": index, "success": false, "category": FailureCategory::UnfeasibleTrajectory.name(), "detail": error.to_string()})
                            );
                        }
                        bar.inc(1);
                        continue;
                    }
                };
                let joints = robot.driver.state().map(|s| s.joints).unwrap_or_default();
                let draws = match args.source {
                    Source::Diffusion => args.draws.max(1),
                    Source::Dmp => 1,
                };
                let mut refusals = Vec::new();
                let mut chosen = None;
                for draw in 0..draws {
                    let sampled = match (&mut generator, args.source) {
                        (Some(generator), Source::Diffusion) => generator.candidates(
                            skill,
                            spec,
                            objects,
                            &first,
                            args.candidates,
                            seed * 100_003 + index as u64 + draw as u64 * 7_919_000,
                        )?,
                        _ => Sampled {
                            accepted: vec![dmp.waypoints().to_vec()],
                            rejected: Vec::new(),
                        },
                    };
                    let candidates = &sampled.accepted;
                    match first_feasible(
                        robot,
                        candidates.iter().map(Vec::as_slice),
                        &joints,
                        &timing,
                    ) {
                        Ok((trajectory, _)) => {
                            chosen = Some(trajectory);
                            break;
                        }
                        Err(reasons) => refusals.push(if candidates.is_empty() {
                            sampled.none_accepted()
                        } else {
                            reasons
                        }),
                    }
                }
                let outcome = match chosen {
                    Some(trajectory) => sim.run(robot, ids, &before, &trajectory)?,
                    None => drom_host::rollout::RolloutOutcome {
                        verdict: Verdict::Failure {
                            category: FailureCategory::UnfeasibleTrajectory,
                            detail: refusals.join("; "),
                        },
                        report: None,
                        ids,
                    },
                };
                let (category, detail) = match &outcome.verdict {
                    Verdict::Success => {
                        successes += 1;
                        (None, String::new())
                    }
                    Verdict::Failure { category, detail } => {
                        *categories.entry(*category).or_default() += 1;
                        (Some(category.name()), detail.clone())
                    }
                };
                if cli.json {
                    println!(
                        "{}",
                        json!({
                            "skill": skill.spec.id.0, "seed": seed, "rollout": index,
                            "source": format!("{:?}", args.source).to_lowercase(),
                            "expand": args.expand,
                            "objects": objects.iter().map(|o| [o.position[0], o.position[1], o.position[2], o.yaw_rad.to_degrees()]).collect::<Vec<_>>(),
                            "start": start_pose,
                            "success": outcome.success(), "category": category, "detail": detail,
                            "max_tracking_error_mm": outcome.report.as_ref().map(|r| r.max_tracking_error_m * 1e3),
                        })
                    );
                }
                bar.inc(1);
            }
            rates.push(100.0 * successes as f64 / trajectories.len().max(1) as f64);
        }
        table.push((skill.spec.id.0.clone(), rates, categories));
    }
    bar.finish_and_clear();
    if !cli.json {
        print_table(args, &table);
    }
    Ok(ExitCode::SUCCESS)
}

type Row = (String, Vec<f64>, BTreeMap<FailureCategory, usize>);

fn print_table(args: &EvalSimArgs, table: &[Row]) {
    println!(
        "source {:?}, {} rollouts × {} seeds per skill, ranges widened {:.0}%",
        args.source,
        args.rollouts,
        args.seeds,
        100.0 * args.expand
    );
    print!("{:<16} {:>16}", "skill", "success %");
    for category in FailureCategory::ALL {
        print!(" {:>12}", short(category));
    }
    println!();
    for (skill, rates, categories) in table {
        let n = rates.len().max(1) as f64;
        let mean = rates.iter().sum::<f64>() / n;
        let std = (rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        print!("{skill:<16} {:>16}", format!("{mean:.1} ± {std:.1}"));
        for category in FailureCategory::ALL {
            print!(" {:>12}", categories.get(&category).copied().unwrap_or(0));
        }
        println!();
    }
}

fn short(category: FailureCategory) -> &'static str {
    match category {
        FailureCategory::FailedGrasp => "grasp",
        FailureCategory::PlacementFailure => "placement",
        FailureCategory::Collision => "collision",
        FailureCategory::UnfeasibleTrajectory => "unfeasible",
        FailureCategory::GoalNotReached => "goal",
    }
}

/// Bumped when what the replay checks changes, so entries it validated are rebuilt.
const REPLAY_VERSION: u32 = 2;

/// The paper's validation of augmented data in simulation, for `drom augment` and
/// `drom train`: every trajectory of a skill with a `simulation:` section is checked by
/// the executor's feasibility (IK over the URDF from the simulator's start configuration,
/// joint limits and speeds) and then run in the simulator and judged by `success.rhai`.
///
/// The simulator sets objects only at the heights they rest at (cubes on the table, the
/// drawer at its cabinet's), while augmentation also varies heights. A trajectory drawn at
/// another height is checked for feasibility as drawn, then run shifted vertically with
/// its objects to the simulator's heights: contact depends on the path relative to the
/// objects. Where even that shifted path is out of reach, or its objects would need
/// different shifts, feasibility alone decides.
pub struct SimReplay<'a> {
    pub robots: &'a drom_core::robot::RobotSet,
}

impl drom_dataset::Replay for SimReplay<'_> {
    fn tag(&self, skill: &Skill) -> Option<String> {
        skill.spec.simulation.as_ref()?;
        self.robots.get(&skill.spec.robot)?;
        Some(format!("sim-replay-v{REPLAY_VERSION}"))
    }

    /// The trajectories' two halves run at once, each in a simulator of its own: one
    /// skill's 300 replays took 275 s on one core. Each replay resets the simulator with
    /// its own index as the seed, so the verdicts do not depend on the cut.
    fn replay(
        &self,
        skill: &Skill,
        samples: &drom_dmp::SkillSamples,
    ) -> Result<Vec<Option<String>>, String> {
        let n = samples.trajectories.len();
        let at = n.div_ceil(2);
        let (first, second) = rayon::join(
            || self.replay_range(skill, samples, 0..at),
            || self.replay_range(skill, samples, at..n),
        );
        let mut verdicts = first?;
        verdicts.extend(second?);
        Ok(verdicts)
    }
}

impl SimReplay<'_> {
    /// [`drom_dataset::Replay::replay`] for the trajectories at `range`, in one simulator.
    fn replay_range(
        &self,
        skill: &Skill,
        samples: &drom_dmp::SkillSamples,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<Option<String>>, String> {
        if range.is_empty() {
            return Ok(Vec::new());
        }
        let spec = self
            .robots
            .get(&skill.spec.robot)
            .ok_or_else(|| format!("robot `{}` is not loaded", skill.spec.robot))?;
        let mut robot = open_robot(spec).map_err(|e| format!("{e:#}"))?;
        let sim = SimSkill::new(skill).map_err(|e| e.to_string())?;
        let resting_z = sim.resting_z(&mut robot).map_err(|e| e.to_string())?;
        let kinds: Vec<&str> = skill.spec.objects.iter().map(|o| o.kind.as_str()).collect();
        let timing = TimingOptions::default();
        let unfeasible = || Some(FailureCategory::UnfeasibleTrajectory.name().to_string());
        let mut verdicts = Vec::with_capacity(range.len());
        for (index, (trajectory, objects)) in samples
            .trajectories
            .iter()
            .zip(&samples.contexts)
            .enumerate()
            .skip(range.start)
            .take(range.len())
        {
            let seed = index as u64;
            // One vertical shift must bring every resting object to its simulated height.
            let shifts: Vec<f64> = objects
                .iter()
                .zip(&kinds)
                .filter_map(|(o, kind)| resting_z.get(*kind).map(|z| z - o.position[2]))
                .collect();
            let shift = shifts.first().copied().unwrap_or(0.0);
            let common_shift = shifts.iter().all(|s| (s - shift).abs() < 1e-3);
            let settled: Vec<drom_core::ObjectPose> = objects
                .iter()
                .map(|o| drom_core::ObjectPose {
                    position: [o.position[0], o.position[1], o.position[2] + shift],
                    yaw_rad: o.yaw_rad,
                })
                .collect();
            let drawn = trajectory.waypoints();
            let Some(as_drawn) = self.set_up(&sim, &mut robot, &settled, drawn, &timing, seed)
            else {
                verdicts.push(unfeasible());
                continue;
            };
            let run = if shift.abs() < 1e-9 {
                Some(as_drawn)
            } else if common_shift {
                let shifted: Vec<Waypoint> = drawn
                    .iter()
                    .map(|w| {
                        let mut w = *w;
                        w.0[2] += shift;
                        w
                    })
                    .collect();
                self.set_up(&sim, &mut robot, &settled, &shifted, &timing, seed)
            } else {
                None
            };
            // Feasible as drawn; where the shifted copy cannot be set up, that decides.
            let Some((ids, before, timed)) = run else {
                verdicts.push(None);
                continue;
            };
            let outcome = sim
                .run(&mut robot, ids, &before, &timed)
                .map_err(|e| e.to_string())?;
            verdicts.push(match outcome.verdict {
                Verdict::Success => None,
                Verdict::Failure { category, .. } => Some(category.name().to_string()),
            });
        }
        Ok(verdicts)
    }

    /// Resets the simulator to `waypoints`' first pose with `objects` and times them
    /// from the arm's configuration there: `None` when either is not possible.
    #[allow(clippy::type_complexity)]
    fn set_up(
        &self,
        sim: &SimSkill,
        robot: &mut Robot,
        objects: &[drom_core::ObjectPose],
        waypoints: &[Waypoint],
        timing: &TimingOptions,
        seed: u64,
    ) -> Option<(
        BTreeMap<String, String>,
        serde_json::Value,
        drom_plugin_sdk::TimedTrajectory,
    )> {
        let first = waypoints.first()?;
        let (ids, before) = sim
            .reset(robot, objects, start_pose(first), first.gripper(), seed)
            .ok()?;
        let joints = robot.driver.state().map(|s| s.joints).unwrap_or_default();
        let (timed, _) = first_feasible(robot, [waypoints], &joints, timing).ok()?;
        Some((ids, before, timed))
    }
}

/// A waypoint's pose as the simulator's reset takes it, `[x, y, z, qx, qy, qz, qw]`.
fn start_pose(waypoint: &Waypoint) -> [f64; 7] {
    std::array::from_fn(|i| waypoint.0[i])
}
