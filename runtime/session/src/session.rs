//! A live session (`drom dev`): requests answered on a snapshot of the current
//! [`Generation`] while skills, scripts and robots change on disk, a rebuild on every
//! change keeping broken folders at their last good version, and a fine-tune of the
//! checkpoint in the background when a skill it does not know appears.
//!
//! Everything here returns typed, serialisable answers and events; the terminal, the
//! file watcher and the debounce are the caller's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant, SystemTime};

use drom_core::SceneFile;
use drom_diffusion::EpochRecord;
use drom_host::executor::{CandidateSource, Observer};
use drom_host::robot::Robot;
use drom_host::supervisor::Stopper;
use drom_language::{ConformalOptions, Encoder};
use drom_script::{Script, ScriptHost};
use serde::Serialize;

use crate::{
    CallRecord, DATA_SEED, FineTune, FineTuneReport, Generation, Home, Known, LazyPlanner,
    Pipeline, PlannerOptions, Progress, RobotRunOptions, Scripted, SessionError, TrainEvents,
    TrainJob, Trained, rebuild, untrained_skills,
};

/// Where a session's files are, and how it fine-tunes.
pub struct SessionConfig {
    /// The skill folders.
    pub skills_dir: PathBuf,
    /// The robot folders.
    pub robots_dir: PathBuf,
    /// The task scripts; a changed one is checked and dry-run again.
    pub scripts_dir: PathBuf,
    /// The scene requests are answered in.
    pub scene: SceneFile,
    /// Caches, models and the checkpoint fine-tunes replace.
    pub home: Home,
    /// The router's calibration.
    pub router: ConformalOptions,
    /// The planner, loaded on the first request that needs it.
    pub planner: PlannerOptions,
    /// Fine-tunes started by `:train` or by a new skill.
    pub fine_tune: FineTuneConfig,
}

/// How a session fine-tunes its checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct FineTuneConfig {
    /// Wall-time budget of one fine-tune.
    pub budget: Duration,
    /// Peak learning rate (`None`: the checkpoint's own).
    pub learning_rate: Option<f64>,
    /// Start one by itself when a rebuild brings a skill the checkpoint does not know.
    pub automatic: bool,
    /// Build missing datasets with the simulator replay.
    pub replay: bool,
}

/// Where the events a session produces on its own (a fine-tune's end) go, and what it
/// asks of the caller that the library does not do (drawing the loss curve).
pub trait EventSink: Send + Sync {
    /// An event that no call returned.
    fn event(&self, event: &Event);
    /// Draws the loss curve of a fine-tune into `dir` before its checkpoint is swapped in.
    fn loss_curve(&self, _dir: &Path, _history: &[EpochRecord]) -> Result<(), String> {
        Ok(())
    }
    /// A line of a fine-tune's progress for people (datasets built, networks kept).
    fn note(&self, _text: &str) {}
}

/// What a session says without being asked.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// The first generation is loaded.
    Ready(Ready),
    /// A rebuild, after a change on disk or `:reload`.
    Reload(Reload),
    /// A changed script, checked and dry-run again.
    Script(ScriptReport),
    /// A fine-tune ended and its checkpoint is swapped in.
    Trained(TrainedEvent),
    /// A fine-tune failed; the checkpoint is unchanged.
    TrainingFailed {
        /// The skills it was learning.
        skills: Vec<String>,
        /// What went wrong.
        error: String,
    },
}

/// The first generation.
#[derive(Debug, Clone, Serialize)]
pub struct Ready {
    /// Its version (1).
    pub version: u64,
    /// Skills served.
    pub skills: usize,
    /// Folders that do not load.
    pub errors: Vec<String>,
    /// Time to load it.
    pub elapsed_ms: f64,
    /// The folders watched for changes ([`Session::watched`], or none).
    pub watching: Vec<PathBuf>,
}

/// What a rebuild did.
#[derive(Debug, Clone, Serialize)]
pub struct Reload {
    /// `watch` (a change on disk) or `command` (`:reload`).
    pub trigger: String,
    /// The version served after it.
    pub version: u64,
    /// Changed paths that caused it.
    pub paths: usize,
    /// Why nothing was swapped in, when the rebuild failed (the last generation serves on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failed: Option<String>,
    /// Skills new since the last version.
    pub added: Vec<String>,
    /// Skills gone.
    pub removed: Vec<String>,
    /// Skills whose folder changed.
    pub changed: Vec<String>,
    /// Skills whose dataset was built anew.
    pub augmented: Vec<String>,
    /// Skills served at their last good version, with what is wrong now.
    pub kept: BTreeMap<String, String>,
    /// Folders that do not load.
    pub errors: Vec<String>,
    /// Time of each part, in milliseconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timings_ms: Option<ReloadTimings>,
    /// The fine-tune it started, or why none could start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainingStart>,
}

/// Time of each part of a rebuild, in milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct ReloadTimings {
    /// Parsing the folders.
    pub parse: f64,
    /// Augmenting new or changed skills.
    pub augment: f64,
    /// Calibrating the router.
    pub calibrate: f64,
    /// Swapping the generation in.
    pub swap: f64,
}

/// A fine-tune started, or why it could not be.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum TrainingStart {
    /// It runs in the background.
    Started(TrainingStarted),
    /// It did not start.
    NotStarted {
        /// Why.
        error: String,
    },
}

/// A fine-tune running in the background.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingStarted {
    /// `reload` or `command`.
    pub trigger: String,
    /// The skills it learns.
    pub skills: Vec<String>,
    /// Its wall-time budget.
    pub budget_s: f64,
}

/// A fine-tune that ended with its checkpoint in place.
#[derive(Debug, Clone, Serialize)]
pub struct TrainedEvent {
    /// The skills learned.
    pub skills: Vec<String>,
    /// The checkpoint now served.
    pub model: PathBuf,
    /// Optimiser steps.
    pub steps: usize,
    /// Wall time.
    pub elapsed_s: f64,
    /// Last validation loss.
    pub val_loss: Option<f64>,
    /// Best loss seen.
    pub best_loss: f64,
}

/// A script checked against the current skills and dry-run.
#[derive(Debug, Clone, Serialize)]
pub struct ScriptReport {
    /// Its path.
    pub script: String,
    /// The generation it ran on.
    pub version: u64,
    /// It passed its checks and every call succeeded.
    pub ok: bool,
    /// Why not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The script lines the error points at.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lines: Vec<usize>,
    /// The calls made.
    pub calls: Vec<CallRecord>,
    /// What it printed.
    pub output: Vec<String>,
}

/// A line typed into a session, answered.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum Answer {
    /// A request in plain words.
    Request(Box<RequestAnswer>),
    /// A `:command`.
    Command(Command),
    /// Either failed before an answer could be made.
    Failed {
        /// The line.
        input: String,
        /// The generation current when it arrived.
        version: u64,
        /// Always false.
        ok: bool,
        /// What went wrong.
        error: String,
    },
}

/// A request, routed, scripted, checked and run (dry, or on the attached robot).
#[derive(Debug, Clone, Serialize)]
pub struct RequestAnswer {
    /// The generation it was answered on.
    pub version: u64,
    /// Route, plan and script, as `drom ask` gives them.
    #[serde(flatten)]
    pub scripted: Scripted,
    /// The script passed its checks and every call succeeded.
    pub ok: bool,
    /// The robot it ran on; `None` for a dry run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
    /// The calls made.
    pub calls: Vec<CallRecord>,
    /// What the script printed.
    pub output: Vec<String>,
    /// Why it stopped, when it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Skills it calls that the checkpoint does not know.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelNote>,
    /// Wall time of the whole answer.
    pub elapsed_ms: f64,
}

/// What a request should know about the model: skills it calls that the checkpoint was
/// not trained on as they are now.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "status")]
pub enum ModelNote {
    /// A fine-tune under way learns them.
    #[serde(rename = "being learned")]
    BeingLearned {
        /// Those skills.
        skills: Vec<String>,
        /// Seconds until its checkpoint is swapped in.
        eta_s: f64,
    },
    /// Nothing learns them.
    #[serde(rename = "untrained")]
    Untrained {
        /// Those skills.
        skills: Vec<String>,
        /// What to do.
        hint: String,
    },
}

/// A `:command`, answered.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "command", rename_all = "snake_case")]
pub enum Command {
    /// `:help`.
    Help {
        /// The commands.
        text: &'static str,
    },
    /// `:skills`.
    Skills {
        /// The generation.
        version: u64,
        /// Every skill served.
        skills: Vec<SkillRow>,
    },
    /// `:status`.
    Status(Box<Status>),
    /// `:run SCRIPT`.
    Run(ScriptReport),
    /// `:train`.
    Train(TrainingStarted),
    /// `:stop`.
    Stop {
        /// Whether a robot is attached.
        robot: bool,
        /// Whether a request was running on it.
        running: bool,
    },
}

/// One skill as `:skills` lists it.
#[derive(Debug, Clone, Serialize)]
pub struct SkillRow {
    /// Its id.
    pub id: String,
    /// Its robot.
    pub robot: String,
    /// Its description.
    pub description: String,
    /// The router can choose it.
    pub routable: bool,
    /// The planner can call it in this scene.
    pub plannable: bool,
    /// Why it serves its last good version, when it does.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kept: Option<String>,
}

/// `:status`.
#[derive(Debug, Clone, Serialize)]
pub struct Status {
    /// The generation.
    pub version: u64,
    /// Skills served.
    pub skills: usize,
    /// Robots loaded.
    pub robots: Vec<String>,
    /// Folders that do not load.
    pub errors: Vec<String>,
    /// Skills at their last good version.
    pub kept: BTreeMap<String, String>,
    /// The planner, once loaded.
    pub planner: Option<String>,
    /// The checkpoint served and fine-tuned.
    pub model: PathBuf,
    /// Skills it was not trained on as they are now (`None`: no checkpoint).
    pub untrained: Option<Vec<String>>,
    /// The fine-tune running or last run.
    pub training: Option<FineTuneReport>,
    /// The last rebuild.
    pub last_reload: Option<Reload>,
}

/// The commands of a session, for `:help`.
pub const HELP: &str = "\
Type a request in plain words: it is routed (one skill, or the planner), compiled to a
script, checked and dry-run. Commands:
  :skills        the skills being served (routable, plannable, kept at a last good version)
  :status        version, folders with errors, the planner, skills the model is not trained
                 on, the training under way
  :reload        rebuild from disk now (the watcher does this on every save)
  :run SCRIPT    check and dry-run a rhai script
  :stop          stop the robot's motion and the rest of its request (Ctrl-C does too);
                 typed while a request runs, it is answered at once
  :train         fine-tune the checkpoint on the skills it does not know, in the background
                 (a new skill starts this by itself unless --no-train); requests calling
                 them say \"being learned\" with the time left until the checkpoint is swapped
  :help          this text
  :quit          end the session";

/// A live session. Share it in an [`Arc`]: requests, rebuilds and the fine-tune run on
/// threads of their own.
pub struct Session {
    config: SessionConfig,
    encoder: Arc<Encoder>,
    current: RwLock<Arc<Generation>>,
    planner: LazyPlanner,
    last_reload: Mutex<Option<Reload>>,
    /// Serialises rebuilds: a `:reload` and a file event never rebuild at once.
    rebuilding: Mutex<()>,
    /// The fine-tune running or last run, shared with its thread.
    training: Arc<Mutex<Option<FineTune>>>,
    sink: Arc<dyn EventSink>,
    robot: Option<Mutex<Attached>>,
    /// Stops the attached robot's motion; outside the lock a running request holds.
    stopper: Option<Stopper>,
}

/// A robot a session drives, with the model its candidates come from.
struct Attached {
    id: String,
    /// `None` while an executor holds it, or after a failure took it.
    robot: Option<Robot>,
    /// The candidate source, with the checkpoint manifest's modification time and the
    /// generation it was loaded for: a swapped checkpoint or a reloaded skill is picked up
    /// on the next request.
    source: Option<(CandidateSource, SystemTime, u64)>,
    /// Where every request's run is recorded, when one was asked for.
    recorder: Option<Box<dyn Observer>>,
}

/// A robot for a session to run every request on.
pub struct RobotAttachment {
    /// Its id in the robots folder.
    pub id: String,
    /// Told the world of every run (a rerun recording or viewer).
    pub recorder: Option<Box<dyn Observer>>,
}

fn ms(d: Duration) -> f64 {
    (d.as_secs_f64() * 1e4).round() / 10.0
}

fn lock<T>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(|poison| poison.into_inner())
}

impl Session {
    /// Loads the first generation (augmenting what is missing, calibrating the router) and
    /// opens the robot, when one is attached.
    pub fn start(
        config: SessionConfig,
        encoder: Arc<Encoder>,
        robot: Option<RobotAttachment>,
        sink: Arc<dyn EventSink>,
    ) -> Result<(Arc<Session>, Ready), SessionError> {
        let started = Instant::now();
        let first = rebuild(
            None,
            &config.skills_dir,
            &config.robots_dir,
            &encoder,
            &config.router,
            &config.home,
        )?;
        let mut stopper = None;
        let robot = match robot {
            Some(attachment) => {
                let spec = first
                    .generation
                    .registry
                    .robots
                    .get(&attachment.id)
                    .ok_or_else(|| {
                        SessionError::Robot(format!(
                            "no robot `{}` in {}",
                            attachment.id,
                            config.robots_dir.display()
                        ))
                    })?;
                let opened = crate::open_robot(spec)?;
                stopper = Some(opened.stopper());
                Some(Mutex::new(Attached {
                    robot: Some(opened),
                    id: attachment.id,
                    source: None,
                    recorder: attachment.recorder,
                }))
            }
            None => None,
        };
        let generation = first.generation;
        let ready = Ready {
            version: generation.version,
            skills: generation.registry.skills.skills.len(),
            errors: generation.errors.clone(),
            elapsed_ms: ms(started.elapsed()),
            watching: Vec::new(),
        };
        let planner = LazyPlanner::new(config.planner.clone());
        let session = Session {
            config,
            encoder,
            current: RwLock::new(Arc::new(generation)),
            planner,
            last_reload: Mutex::new(None),
            rebuilding: Mutex::new(()),
            training: Arc::new(Mutex::new(None)),
            sink,
            robot,
            stopper,
        };
        Ok((Arc::new(session), ready))
    }

    /// Stops the attached robot's motion in progress and the rest of its request; the next
    /// request moves again. `false` when no robot is attached.
    pub fn stop_motion(&self, why: &str) -> bool {
        match &self.stopper {
            Some(stopper) => {
                stopper.request(why);
                true
            }
            None => false,
        }
    }

    /// What stops the attached robot (for a Ctrl-C handler), when one is attached.
    pub fn stopper(&self) -> Option<Stopper> {
        self.stopper.clone()
    }

    /// The folders a watcher should watch: skills, scripts and robots, those that exist.
    pub fn watched(&self) -> Vec<PathBuf> {
        [
            &self.config.skills_dir,
            &self.config.scripts_dir,
            &self.config.robots_dir,
        ]
        .into_iter()
        .filter(|d| d.is_dir())
        .cloned()
        .collect()
    }

    /// The generation requests are answered on now.
    pub fn snapshot(&self) -> Arc<Generation> {
        self.current
            .read()
            .unwrap_or_else(|poison| poison.into_inner())
            .clone()
    }

    /// The checkpoint served: this home's own, else the release one.
    /// The checkpoint served: this session's own fine-tunes when its skills are a subset
    /// ([`crate::live::fine_tune_dir`]) and one exists, else this home's.
    fn model_dir(&self) -> PathBuf {
        let own = crate::live::subset_model_dir(&self.config.home, &self.config.skills_dir);
        if own.join("manifest.json").is_file() {
            own
        } else {
            self.config.home.served_model_dir()
        }
    }

    /// Where a fine-tune of `registry`'s skills is written, judged against the skills
    /// the home's checkpoint `home_model` knows.
    fn fine_tune_dir(&self, registry: &crate::Registry, home_model: &Path) -> PathBuf {
        let known: Vec<String> = drom_diffusion::checkpoint::read_manifest(home_model)
            .map(|m| m.skills.iter().map(|s| s.id.clone()).collect())
            .unwrap_or_default();
        let session: Vec<String> = registry
            .skills
            .skills
            .iter()
            .map(|s| s.spec.id.0.clone())
            .collect();
        crate::live::fine_tune_dir(&self.config.home, &self.config.skills_dir, &known, &session)
    }

    /// Acts once on a burst of changed paths: one rebuild when anything under skills/ or
    /// robots/ changed, then a check and dry run of each changed `.rhai` script.
    pub fn on_changes(&self, paths: &[PathBuf]) -> Vec<Event> {
        let (rebuild, scripts) = self.classify_paths(paths);
        let mut events = Vec::new();
        if !rebuild.is_empty() {
            events.push(Event::Reload(self.reload("watch", rebuild.len())));
        }
        for script in scripts {
            let generation = self.snapshot();
            let report = crate::error::guarded(|| Ok(self.run_script(&generation, &script)))
                .unwrap_or_else(|panicked| ScriptReport {
                    script: script.display().to_string(),
                    version: generation.version,
                    ok: false,
                    error: Some(panicked.to_string()),
                    lines: Vec::new(),
                    calls: Vec::new(),
                    output: Vec::new(),
                });
            events.push(Event::Script(report));
        }
        events
    }

    /// Paths under skills/ or robots/ (a rebuild's cause) and changed `.rhai` scripts.
    fn classify_paths(&self, paths: &[PathBuf]) -> (Vec<PathBuf>, Vec<PathBuf>) {
        let absolute = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let skills = absolute(&self.config.skills_dir);
        let robots = absolute(&self.config.robots_dir);
        let scripts = absolute(&self.config.scripts_dir);
        let mut rebuild = Vec::new();
        let mut changed_scripts = Vec::new();
        for path in paths {
            // A deleted file cannot be canonicalised: its folder still can.
            let full = match (path.parent(), path.file_name()) {
                (Some(parent), Some(name)) if !path.exists() => absolute(parent).join(name),
                _ => absolute(path),
            };
            if full.starts_with(&skills) || full.starts_with(&robots) {
                rebuild.push(path.clone());
            } else if full.starts_with(&scripts)
                && full.extension().is_some_and(|e| e == "rhai")
                && full.is_file()
            {
                changed_scripts.push(path.clone());
            }
        }
        (rebuild, changed_scripts)
    }

    /// Rebuilds from disk and swaps the result in; a rebuild that fails swaps nothing.
    /// `trigger` says why (`watch`, `command`), `paths` how many changes caused it.
    pub fn reload(&self, trigger: &str, paths: usize) -> Reload {
        let _serial = lock(&self.rebuilding);
        let previous = self.snapshot();
        let result = crate::error::guarded(|| {
            rebuild(
                Some(&previous),
                &self.config.skills_dir,
                &self.config.robots_dir,
                &self.encoder,
                &self.config.router,
                &self.config.home,
            )
        });
        let reload = match result {
            Ok(rebuilt) => {
                let swap_started = Instant::now();
                let generation = Arc::new(rebuilt.generation);
                *self
                    .current
                    .write()
                    .unwrap_or_else(|poison| poison.into_inner()) = generation.clone();
                let swap = swap_started.elapsed();
                let touched = |s: &String| rebuilt.added.contains(s) || rebuilt.changed.contains(s);
                let learn_new = self.config.fine_tune.automatic
                    && untrained_skills(&generation.registry, &self.model_dir())
                        .is_some_and(|untrained| untrained.iter().any(touched));
                let training =
                    learn_new.then(|| match self.start_training(generation.clone(), "reload") {
                        Ok(started) => TrainingStart::Started(started),
                        Err(error) => TrainingStart::NotStarted {
                            error: error.to_string(),
                        },
                    });
                Reload {
                    trigger: trigger.to_string(),
                    version: generation.version,
                    paths,
                    failed: None,
                    added: rebuilt.added,
                    removed: rebuilt.removed,
                    changed: rebuilt.changed,
                    augmented: rebuilt.augmented,
                    kept: generation.kept.clone(),
                    errors: generation.errors.clone(),
                    timings_ms: Some(ReloadTimings {
                        parse: ms(rebuilt.parse),
                        augment: ms(rebuilt.augment),
                        calibrate: ms(rebuilt.calibrate),
                        swap: ms(swap),
                    }),
                    training,
                }
            }
            // Nothing is swapped: the last generation keeps serving.
            Err(error) => Reload {
                trigger: trigger.to_string(),
                version: previous.version,
                paths,
                failed: Some(error.to_string()),
                added: Vec::new(),
                removed: Vec::new(),
                changed: Vec::new(),
                augmented: Vec::new(),
                kept: previous.kept.clone(),
                errors: previous.errors.clone(),
                timings_ms: None,
                training: None,
            },
        };
        *lock(&self.last_reload) = Some(reload.clone());
        reload
    }

    /// A request or a `:command`, on the generation current when it arrives.
    pub fn answer(&self, line: &str) -> Answer {
        let generation = self.snapshot();
        let result = crate::error::guarded(|| match line.strip_prefix(':') {
            Some(command) => self.command(&generation, command).map(Answer::Command),
            None => self
                .request(&generation, line)
                .map(|a| Answer::Request(Box::new(a))),
        });
        result.unwrap_or_else(|error| Answer::Failed {
            input: line.to_string(),
            version: generation.version,
            ok: false,
            error: error.to_string(),
        })
    }

    fn command(&self, generation: &Generation, command: &str) -> Result<Command, SessionError> {
        let (name, rest) = command
            .split_once(char::is_whitespace)
            .map_or((command, ""), |(n, r)| (n, r.trim()));
        match name {
            "help" => Ok(Command::Help { text: HELP }),
            "skills" => {
                let world = generation.registry.world(&self.config.scene);
                let skills = generation
                    .registry
                    .skills
                    .skills
                    .iter()
                    .map(|s| {
                        let id = &s.spec.id.0;
                        SkillRow {
                            id: id.clone(),
                            robot: s.spec.robot.clone(),
                            description: s.spec.description.clone(),
                            routable: generation
                                .language
                                .router
                                .skills
                                .iter()
                                .any(|r| &r.id == id),
                            plannable: world.skill(id).is_some(),
                            kept: generation.kept.get(id).cloned(),
                        }
                    })
                    .collect();
                Ok(Command::Skills {
                    version: generation.version,
                    skills,
                })
            }
            "status" => Ok(Command::Status(Box::new(Status {
                version: generation.version,
                skills: generation.registry.skills.skills.len(),
                robots: generation
                    .registry
                    .robots
                    .robots
                    .iter()
                    .map(|r| r.id.clone())
                    .collect(),
                errors: generation.errors.clone(),
                kept: generation.kept.clone(),
                planner: self.planner.describe(),
                model: self.model_dir(),
                untrained: untrained_skills(&generation.registry, &self.model_dir()),
                training: lock(&self.training).as_ref().map(FineTune::report),
                last_reload: lock(&self.last_reload).clone(),
            }))),
            "run" if rest.is_empty() => Err(SessionError::Io(":run needs a script path".into())),
            "run" => Ok(Command::Run(self.run_script(generation, Path::new(rest)))),
            "stop" => {
                let running = self
                    .robot
                    .as_ref()
                    .is_some_and(|attached| attached.try_lock().is_err());
                Ok(Command::Stop {
                    robot: self.stop_motion(":stop"),
                    running,
                })
            }
            "train" => Ok(Command::Train(
                self.start_training(self.snapshot(), "command")?,
            )),
            _ => Err(SessionError::Io(format!(
                "unknown command `:{name}` (:help lists them)"
            ))),
        }
    }

    fn run_script(&self, generation: &Generation, path: &Path) -> ScriptReport {
        let name = path.display().to_string();
        match std::fs::read_to_string(path) {
            Ok(source) => self.check_and_dry_run(generation, &name, &source).0,
            Err(e) => ScriptReport {
                script: name.clone(),
                version: generation.version,
                ok: false,
                error: Some(format!("cannot read {name}: {e}")),
                lines: Vec::new(),
                calls: Vec::new(),
                output: Vec::new(),
            },
        }
    }

    /// The report of checking and dry-running a script, and the host with the checked
    /// script when both passed (for a run on the robot).
    fn check_and_dry_run(
        &self,
        generation: &Generation,
        name: &str,
        source: &str,
    ) -> (ScriptReport, Option<(ScriptHost, Script)>) {
        let host = generation.registry.script_host(None);
        let mut report = ScriptReport {
            script: name.to_string(),
            version: generation.version,
            ok: false,
            error: None,
            lines: Vec::new(),
            calls: Vec::new(),
            output: Vec::new(),
        };
        let script = match host.check(name, source, &self.config.scene.scene) {
            Ok(script) => script,
            Err(failed) => {
                report.error = Some(failed.to_string());
                report.lines = failed.0.iter().filter_map(|e| e.line).collect();
                return (report, None);
            }
        };
        let outcome = crate::dry_run(
            &host,
            &script,
            &self.config.scene.scene,
            generation.registry.home_pose(None),
            None,
        );
        report.ok = outcome.ok;
        report.lines = outcome.line.into_iter().collect();
        report.error = outcome.error;
        report.calls = outcome.calls;
        report.output = outcome.output;
        let checked = report.ok.then_some((host, script));
        (report, checked)
    }

    fn request(&self, generation: &Generation, text: &str) -> Result<RequestAnswer, SessionError> {
        let started = Instant::now();
        let pipeline = Pipeline {
            registry: &generation.registry,
            language: &generation.language,
            planner: &self.planner,
        };
        let world = generation.registry.world(&self.config.scene);
        let scripted = pipeline.script_for(text, &world)?;
        let mut answer = RequestAnswer {
            version: generation.version,
            ok: false,
            robot: None,
            calls: Vec::new(),
            output: Vec::new(),
            error: None,
            model: None,
            elapsed_ms: 0.0,
            scripted,
        };
        let Some(script) = answer.scripted.script.clone() else {
            answer.elapsed_ms = ms(started.elapsed());
            return Ok(answer);
        };
        let (report, checked) = self.check_and_dry_run(generation, "request", &script);
        answer.ok = report.ok;
        answer.calls = report.calls;
        answer.output = report.output;
        answer.error = report.error;
        let called: Vec<String> = answer
            .calls
            .iter()
            .map(|c| {
                c.call
                    .split('(')
                    .next()
                    .unwrap_or(&c.call)
                    .trim()
                    .to_string()
            })
            .collect();
        answer.model = self.model_note(generation, &called);
        // A skill the model does not know yet gets "being learned", not a bad trajectory.
        if let Some(attached) = &self.robot
            && answer.model.is_none()
            && let Some((host, checked)) = checked
        {
            let mut attached = lock(attached);
            let outcome = self.run_on_robot(generation, &mut attached, &host, &checked)?;
            answer.robot = Some(attached.id.clone());
            answer.ok = outcome.ok;
            answer.calls = outcome.calls;
            answer.error = outcome.error;
        }
        answer.elapsed_ms = ms(started.elapsed());
        Ok(answer)
    }

    /// Skills among `called` the checkpoint does not know, being learned or not.
    fn model_note(&self, generation: &Generation, called: &[String]) -> Option<ModelNote> {
        let untrained = untrained_skills(&generation.registry, &self.model_dir())?;
        let mut missing: Vec<String> = called
            .iter()
            .filter(|s| untrained.contains(s))
            .cloned()
            .collect();
        missing.dedup();
        if missing.is_empty() {
            return None;
        }
        let training = lock(&self.training).clone();
        Some(match training.filter(|t| !t.finished) {
            Some(t) if missing.iter().all(|m| t.skills.contains(m)) => ModelNote::BeingLearned {
                skills: missing,
                eta_s: t.eta_s(),
            },
            _ => ModelNote::Untrained {
                skills: missing,
                hint: ":train fine-tunes the checkpoint on them".into(),
            },
        })
    }

    /// Runs a checked request script on the attached robot, the simulator reset to the
    /// session's scene first, every call judged by its skill's `success.rhai` there.
    fn run_on_robot(
        &self,
        generation: &Generation,
        attached: &mut Attached,
        host: &ScriptHost,
        checked: &Script,
    ) -> Result<crate::RunOutcome, SessionError> {
        let needs_model = |e: &dyn std::fmt::Display| {
            SessionError::Model(format!(
                "running on a robot needs a trained diffusion model (`drom train`): {e}"
            ))
        };
        let model_dir = self.model_dir();
        let stamp = std::fs::metadata(model_dir.join("manifest.json"))
            .and_then(|m| m.modified())
            .map_err(|e| needs_model(&e))?;
        let source = match attached.source.take() {
            Some((source, loaded_at, version))
                if loaded_at == stamp && version == generation.version =>
            {
                source
            }
            _ => {
                // The generation's skills and robots, as requests see them (a folder that
                // broke serves its last good version here too).
                let loaded = generation.registry.loaded();
                crate::Served::load(
                    loaded,
                    &model_dir,
                    &burn::prelude::Device::flex(),
                    self.encoder.clone(),
                )
                .map_err(|e| needs_model(&e))?
                .candidate_source(10)
            }
        };
        // A stop asked for during an earlier request ends with it.
        if let Some(stopper) = &self.stopper {
            stopper.clear();
        }
        let robot = attached.robot.take().ok_or_else(|| {
            SessionError::Robot(format!(
                "robot `{}` was lost by an earlier request",
                attached.id
            ))
        })?;
        let run = match crate::run_on_robot(
            host,
            checked,
            generation.registry.skills.skills.clone(),
            robot,
            source,
            RobotRunOptions {
                scene: Some(self.config.scene.clone()),
                frames: None,
                observer: attached.recorder.take(),
            },
        ) {
            Ok(run) => run,
            Err(failed) => {
                let failed = *failed;
                attached.recorder = failed.observer;
                if let Some((robot, source)) = failed.kept {
                    attached.robot = Some(robot);
                    attached.source = Some((source, stamp, generation.version));
                }
                return Err(failed.error);
            }
        };
        attached.recorder = run.observer;
        attached.robot = Some(run.robot);
        attached.source = Some((run.source, stamp, generation.version));
        Ok(run.outcome)
    }

    /// Starts fine-tuning the checkpoint on the skills it does not know, in a thread of
    /// its own, on the new skills' data with every other skill's (a replay of what the
    /// model knew), from the current weights. Its end goes to the sink as an event.
    pub fn start_training(
        &self,
        generation: Arc<Generation>,
        trigger: &str,
    ) -> Result<TrainingStarted, SessionError> {
        let from = self.model_dir();
        let untrained = untrained_skills(&generation.registry, &from).ok_or_else(|| {
            SessionError::Training(format!(
                "no checkpoint in {} to learn from: train one with `drom train` first",
                from.display()
            ))
        })?;
        // The result is this home's own checkpoint (or, for a subset of the skills, this
        // skills folder's own), whichever one it starts from.
        let model = self.fine_tune_dir(&generation.registry, &self.config.home.served_model_dir());
        let mut slot = lock(&self.training);
        if let Some(running) = slot.as_ref().filter(|t| !t.finished) {
            return Err(SessionError::Training(format!(
                "already learning {} (about {:.0} s left)",
                running.skills.join(", "),
                running.eta_s()
            )));
        }
        let fine_tune = self.config.fine_tune.clone();
        *slot = Some(FineTune::new(untrained.clone(), fine_tune.budget));
        drop(slot);
        let state = self.training.clone();
        let sink = self.sink.clone();
        let home = self.config.home.clone();
        let skills = untrained.clone();
        std::thread::Builder::new()
            .name("drom-dev-train".into())
            .spawn(move || {
                // The fine-tune is published into `model` as a new generation, in one
                // switch; the checkpoint it replaces stays as `<model>.previous`.
                let job = TrainJob {
                    dir: model.clone(),
                    device: burn::prelude::Device::flex(),
                    config: None,
                    epochs: None,
                    time_budget: Some(fine_tune.budget),
                    resume: false,
                    seed: None,
                    data_seed: DATA_SEED,
                    replay: fine_tune.replay,
                    init_from: Some(from),
                    learning_rate: fine_tune.learning_rate,
                    ema_decay: None,
                    known: Known::Served,
                    // Minutes at most: the session saves the fine-tune once, at its end.
                    checkpoint_every: None,
                };
                let note = |text: &str| sink.note(text);
                let events = TrainEvents {
                    augmented: &|_| {},
                    note: &note,
                };
                let result = crate::run_training(
                    &home,
                    &generation.registry,
                    &job,
                    &mut Progress(state.clone()),
                    &events,
                )
                .and_then(|trained: Trained| {
                    sink.loss_curve(&model, &trained.history)
                        .map_err(SessionError::Io)?;
                    Ok(trained)
                });
                if let Some(training) = lock(&state).as_mut() {
                    training.finished = true;
                }
                sink.event(&match result {
                    Ok(trained) => Event::Trained(TrainedEvent {
                        skills,
                        model,
                        steps: trained.manifest.steps,
                        elapsed_s: trained.manifest.elapsed_s,
                        val_loss: trained.manifest.final_val_loss,
                        best_loss: trained.best_loss,
                    }),
                    Err(error) => Event::TrainingFailed {
                        skills,
                        error: error.to_string(),
                    },
                });
            })
            .map_err(|e| {
                SessionError::Training(format!("cannot start the training thread: {e}"))
            })?;
        Ok(TrainingStarted {
            trigger: trigger.to_string(),
            skills: untrained,
            budget_s: fine_tune.budget.as_secs_f64(),
        })
    }
}
