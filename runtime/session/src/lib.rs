//! DROM session: everything between files on disk and an answer, with no terminal in it.
//!
//! - [`Home`]: the `DROM_HOME` layout and the seeds commands share ([`DATA_SEED`]).
//! - [`Registry`]: skills and robots loaded once.
//! - [`Language`]: MiniLM and the conformal router loaded once; the planner's guide
//!   (example ranking, scope check) from the same calibration and options.
//! - [`Generation`], [`rebuild`]: what a live session answers on, rebuilt from disk
//!   keeping each broken folder at its last good version; [`FineTune`]: the fine-tune
//!   beside it.
//! - [`Pipeline`]: **the** request pipeline. [`Pipeline::script_for`] routes a request,
//!   runs the router's one call when it can run here and the planner otherwise, and
//!   returns a typed [`Scripted`] (route, deferral, plan, refusal, script).
//! - [`dry_run`], [`run_on_robot`]: a checked script run, typed ([`RunOutcome`]).
//! - [`Served`], [`Generator`], [`diffusion_source`], [`trajectory_source`]: the
//!   diffusion checkpoint as the executor's candidate source and the dry run's
//!   trajectory source (one sampler for both).
//! - [`run_training`]: datasets built where missing, then a fresh, resumed or fine-tuned
//!   run ([`TrainJob`], [`Known`]) and its checkpoint.
//! - [`Session`]: a live session (`drom dev`) over generations, answering requests and
//!   `:commands` with typed [`Answer`]s and reporting rebuilds, script reruns and
//!   fine-tunes as typed [`Event`]s.
//! - [`open_robot`], [`reset_to_scene`], [`SimReplay`]: the simulator as the rest of the
//!   system uses it.
//!
//! `drom ask`, `drom dev`, `drom eval system` and `drom eval tasks` answer through it, so
//! what the evaluations measure is what users run.
//!
//! ```no_run
//! use drom_session::{Home, Language, LazyPlanner, Pipeline, PlannerChoice, PlannerOptions, Registry};
//!
//! let home = Home::from_env();
//! let registry = Registry::load("skills".as_ref(), "robots".as_ref()).unwrap();
//! let language = Language::open(&home, &registry.skills.skills, &Default::default()).unwrap();
//! let planner = LazyPlanner::new(PlannerOptions {
//!     choice: PlannerChoice::Embedded { path: home.llm_file() },
//!     examples: 6,
//!     mode: Default::default(),
//! });
//! let pipeline = Pipeline { registry: &registry, language: &language, planner: &planner };
//! let scene = drom_core::SceneFile::load("scenes/table.yaml".as_ref()).unwrap();
//! let world = registry.world(&scene);
//! let answer = pipeline.script_for("stack the red cube on the blue one", &world).unwrap();
//! println!("{}", answer.script.unwrap_or_default());
//! ```
#![deny(missing_docs)]

mod error;
mod home;
mod language;
mod live;
mod registry;
mod request;
mod run;
mod session;
mod sim;
mod sources;
mod training;

pub use error::{SessionError, guarded};
pub use home::{DATA_SEED, DEFAULT_MODEL, Home, RELEASE_MODEL};
pub use language::{DEFAULT_OBJECTS, Language, SCOPE_ALPHA, named_cubes};
pub use live::{
    FineTune, FineTuneReport, Generation, Progress, Rebuilt, rebuild, untrained_skills,
};
pub use registry::Registry;
pub use request::{
    Deferral, LazyPlanner, Pipeline, PlannerChoice, PlannerOptions, ROUTER_NAME, Refusal, Route,
    Routed, Scripted, now_utc, script_of,
};
pub use run::{
    CallRecord, RobotRun, RobotRunOptions, RunFailed, RunOutcome, dry_run, run_on_robot,
};
pub use session::{
    Answer, Command, Event, EventSink, FineTuneConfig, HELP, ModelNote, Ready, Reload,
    ReloadTimings, RequestAnswer, RobotAttachment, ScriptReport, Session, SessionConfig, SkillRow,
    Status, TrainedEvent, TrainingStart, TrainingStarted,
};
pub use sim::{SimReplay, open_robot, reset_to_scene, start_pose};
pub use sources::{
    GenerateRequest, Generated, Generator, Sampled, Served, Start, diffusion_source, generate,
    trajectory_source,
};
pub use training::{Known, TrainEvents, TrainJob, Trained, run_training};
