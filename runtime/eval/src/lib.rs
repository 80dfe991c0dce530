//! DROM evaluation: each harness measures what `drom-session` runs, never a copy of it.
//!
//! - [`kinematic`]: generated trajectories against DMP ground truth at held-out poses.
//! - [`labelled`]: the one reader of labelled JSONL files (single-skill, multi-step and
//!   out-of-scope lines; a task's gold plans, kind and goal).
//! - [`goal`]: task goals (`on(red, blue)`, `in_drawer(red)`, `drawer_closed`) judged on
//!   the simulator's final snapshot: a task succeeds by the world it leaves, not by its
//!   calls passing their own checks.
//! - [`language`]: the router alone: P/R/F1, set sizes, confusion.
//! - [`planner`]: the planner alone, each line in its own scene.
//! - [`sim`]: each simulated skill alone in the simulator, judged by its `success.rhai`.
//! - [`stats`]: tallies, percentiles, plan matching.
//! - [`system`]: the whole route, router then planner, through
//!   [`drom_session::Pipeline::script_for`].
//! - [`tasks`]: long-horizon requests run in the simulator and judged by their goal on
//!   the final world, beside plan accuracy and per-call checks.
//!
//! Harnesses return typed reports; they print nothing and draw nothing.
#![deny(missing_docs)]

mod error;
pub mod goal;
pub mod kinematic;
pub mod labelled;
pub mod language;
pub mod planner;
pub mod sim;
pub mod stats;
pub mod system;
pub mod tasks;

pub use error::EvalError;
pub use goal::{Goal, GoalVerdict, judge};
pub use labelled::{Gold, Labelled, LabelledError};
pub use stats::{Tally, matches_gold, percentile};
pub use system::{SystemOptions, SystemRecord, SystemReport, system};
pub use tasks::{
    TaskCase, TaskRecord, TaskTally, TasksOptions, TasksReport, read_cases, select, tasks,
};
