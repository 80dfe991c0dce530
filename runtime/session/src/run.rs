//! Running a checked script: as a dry run that records the calls (with trajectories
//! when a model is served), or on a robot through the executor, every call judged by its
//! skill's check where the robot is a simulator.

use std::path::PathBuf;

use drom_core::skill::Skill;
use drom_core::{Pose, Scene, SceneFile};
use drom_host::executor::{CandidateSource, Observer, RobotExecutor};
use drom_host::robot::Robot;
use drom_plugin_sdk::Driver;
use drom_script::{DryRun, Script, ScriptHost, TrajectorySource};
use serde::Serialize;

use crate::SessionError;

/// One call of a script as it ran.
#[derive(Debug, Clone, Serialize)]
pub struct CallRecord {
    /// Its 1-based place among the script's calls.
    pub step: usize,
    /// The script line that made it.
    pub line: usize,
    /// `pick_cube("red")`.
    pub call: String,
    /// It succeeded (on a simulator: its skill's `success.rhai` passed).
    pub success: bool,
    /// What the run or the check said.
    pub detail: String,
}

/// What a checked script's run did.
#[derive(Debug, Clone, Serialize)]
pub struct RunOutcome {
    /// Every call ran and succeeded.
    pub ok: bool,
    /// Why the run stopped, when it did.
    pub error: Option<String>,
    /// The script line it stopped at, where known.
    pub line: Option<usize>,
    /// Every call made, in order.
    pub calls: Vec<CallRecord>,
    /// What the script printed.
    pub output: Vec<String>,
}

impl RunOutcome {
    /// The first call that failed, as `call: detail`.
    pub fn first_failure(&self) -> Option<String> {
        self.calls
            .iter()
            .find(|c| !c.success)
            .map(|c| format!("{}: {}", c.call, c.detail))
    }
}

/// Dry-runs `script` in `scene` from `home`: nothing moves; with `trajectories`, each
/// call is given one.
pub fn dry_run(
    host: &ScriptHost,
    script: &Script,
    scene: &Scene,
    home: Pose,
    trajectories: Option<TrajectorySource>,
) -> RunOutcome {
    let mut dry_run = DryRun::new(scene.clone(), home);
    if let Some(source) = trajectories {
        dry_run = dry_run.with_trajectories(source);
    }
    let (_, result) = host.run(script, dry_run);
    match result {
        Ok(report) => RunOutcome {
            ok: true,
            error: None,
            line: None,
            calls: report
                .calls
                .iter()
                .map(|(call, outcome)| CallRecord {
                    step: call.step,
                    line: call.line,
                    call: call.display(),
                    success: outcome.success,
                    detail: outcome.detail.clone(),
                })
                .collect(),
            output: report.output,
        },
        Err(error) => RunOutcome {
            ok: false,
            line: error.line,
            error: Some(error.to_string()),
            calls: Vec::new(),
            output: Vec::new(),
        },
    }
}

/// A robot run's outcome, with the robot, the candidate source and the observer handed
/// back for the next run.
pub struct RobotRun {
    /// What the run did.
    pub outcome: RunOutcome,
    /// The robot.
    pub robot: Robot,
    /// The candidate source.
    pub source: CandidateSource,
    /// The observer, if one watched.
    pub observer: Option<Box<dyn Observer>>,
    /// Objects of the scene the simulator could not place (it has no such object).
    pub skipped: Vec<String>,
}

/// How [`run_on_robot`] runs a script.
pub struct RobotRunOptions {
    /// Reset a simulator to this scene first (a real robot is left as it is).
    pub scene: Option<SceneFile>,
    /// Where the executor writes PNG frames, when it should.
    pub frames: Option<PathBuf>,
    /// Told the world before the first call and after every call.
    pub observer: Option<Box<dyn Observer>>,
}

/// Why a robot run did not happen, with the robot and source when they are still usable.
pub struct RunFailed {
    /// What went wrong.
    pub error: SessionError,
    /// The robot and the candidate source, unless the failure took them.
    pub kept: Option<(Robot, CandidateSource)>,
    /// The observer, unless the failure took it.
    pub observer: Option<Box<dyn Observer>>,
}

/// Runs a checked `script` on `robot`: the source proposes candidates, the host checks
/// and drives; on a simulator every call is judged by its skill's `success.rhai`. A
/// simulator that cannot be reset gives the robot back with the error; a robot that
/// does not start is lost with it.
pub fn run_on_robot(
    host: &ScriptHost,
    script: &Script,
    skills: Vec<Skill>,
    mut robot: Robot,
    source: CandidateSource,
    options: RobotRunOptions,
) -> Result<RobotRun, Box<RunFailed>> {
    let mut skipped = Vec::new();
    if let Some(scene) = &options.scene
        && robot.driver.describe().is_ok_and(|d| d.simulated)
    {
        match crate::reset_to_scene(&mut robot, scene) {
            Ok(left_out) => skipped = left_out,
            Err(error) => {
                return Err(Box::new(RunFailed {
                    error,
                    kept: Some((robot, source)),
                    observer: options.observer,
                }));
            }
        }
    }
    let mut executor = RobotExecutor::new(robot, skills, source).map_err(|e| {
        Box::new(RunFailed {
            error: SessionError::Robot(format!("the robot did not start: {e}")),
            kept: None,
            observer: None,
        })
    })?;
    if let Some(frames) = options.frames {
        executor = executor.with_frames(frames);
    }
    if let Some(observer) = options.observer {
        executor = executor.with_observer(observer);
    }
    let (mut executor, result) = host.run(script, executor);
    let observer = executor.take_observer();
    let calls = executor
        .log
        .iter()
        .map(|e| CallRecord {
            step: e.call.step,
            line: e.call.line,
            call: e.call.display(),
            success: e.outcome.success,
            detail: e.outcome.detail.clone(),
        })
        .collect();
    let (robot, source) = executor.into_parts();
    let (ok, error, line) = match result {
        Ok(_) => (true, None, None),
        Err(error) => (false, Some(error.to_string()), error.line),
    };
    Ok(RobotRun {
        outcome: RunOutcome {
            ok,
            error,
            line,
            calls,
            output: Vec::new(),
        },
        robot,
        source,
        observer,
        skipped,
    })
}
