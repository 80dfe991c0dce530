//! A live session's state: the generation of skills, robots and router that requests
//! are answered on, rebuilt from disk on every change keeping each broken folder at its
//! last good version, and the fine-tune that runs beside it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use drom_core::robot::load_robots;
use drom_core::skill::load_skills;
use drom_dataset::{BuildOptions, Cache, SkillOutcome, build};
use drom_language::{ConformalOptions, Encoder};
use serde::Serialize;

use crate::{DATA_SEED, Home, Language, Registry, SessionError};

/// Everything a request is answered with, rebuilt as a whole on every change.
pub struct Generation {
    /// 1 for the first load, one more for every rebuild.
    pub version: u64,
    /// Skills and robots, broken folders at their last good version.
    pub registry: Registry,
    /// The router calibrated on `registry`'s skills.
    pub language: Language,
    /// Skills served at their last good version, with what is wrong with the folder now.
    pub kept: BTreeMap<String, String>,
    /// Every folder that does not load now, as `path:line: field: what`.
    pub errors: Vec<String>,
}

/// What a rebuild changed, and how long each part took.
pub struct Rebuilt {
    /// The new generation.
    pub generation: Generation,
    /// Skills new since the previous generation.
    pub added: Vec<String>,
    /// Skills gone since.
    pub removed: Vec<String>,
    /// Skills whose folder changed since.
    pub changed: Vec<String>,
    /// Skills whose dataset was built anew.
    pub augmented: Vec<String>,
    /// Time to parse the folders.
    pub parse: Duration,
    /// Time to augment.
    pub augment: Duration,
    /// Time to calibrate the router.
    pub calibrate: Duration,
}

/// Loads everything from disk; with a `previous` generation, a folder that no longer loads
/// keeps its last good skill, and only new or changed skills are augmented.
pub fn rebuild(
    previous: Option<&Generation>,
    skills_dir: &Path,
    robots_dir: &Path,
    encoder: &Arc<Encoder>,
    options: &ConformalOptions,
    home: &Home,
) -> Result<Rebuilt, SessionError> {
    if !skills_dir.is_dir() {
        return Err(SessionError::NoSkillsFolder(skills_dir.to_path_buf()));
    }
    let parse_started = Instant::now();
    let mut robots = load_robots(robots_dir);
    let mut errors: Vec<String> = robots.errors.iter().map(ToString::to_string).collect();
    if let Some(previous) = previous {
        // A robot.yaml that broke keeps its last good description, like a skill.
        for old in &previous.registry.robots.robots {
            if robots.get(&old.id).is_none()
                && robots_dir.join(&old.id).join("robot.yaml").is_file()
            {
                robots.robots.push(old.clone());
            }
        }
    }
    let mut skills = load_skills(skills_dir, &robots);
    let mut kept = BTreeMap::new();
    for failed in &skills.errors {
        errors.push(failed.error.to_string());
    }
    if let Some(previous) = previous {
        let broken: Vec<(PathBuf, String)> = skills
            .errors
            .iter()
            .map(|f| (f.folder.clone(), f.error.to_string()))
            .collect();
        for (folder, error) in broken {
            if let Some(old) = previous
                .registry
                .skills
                .skills
                .iter()
                .find(|s| s.folder == folder)
                && skills.get(&old.spec.id.0).is_none()
            {
                kept.insert(old.spec.id.0.clone(), error);
                skills.skills.push(old.clone());
            }
        }
        skills.skills.sort_by(|a, b| a.spec.id.cmp(&b.spec.id));
    }
    let parse = parse_started.elapsed();

    let old: BTreeMap<&str, &str> = previous
        .map(|p| {
            p.registry
                .skills
                .skills
                .iter()
                .map(|s| (s.spec.id.0.as_str(), s.content_hash.as_str()))
                .collect()
        })
        .unwrap_or_default();
    let new: BTreeMap<&str, &str> = skills
        .skills
        .iter()
        .map(|s| (s.spec.id.0.as_str(), s.content_hash.as_str()))
        .collect();
    let added: Vec<String> = if previous.is_some() {
        new.keys()
            .filter(|id| !old.contains_key(*id))
            .map(|id| id.to_string())
            .collect()
    } else {
        Vec::new()
    };
    let removed: Vec<String> = old
        .keys()
        .filter(|id| !new.contains_key(*id))
        .map(|id| id.to_string())
        .collect();
    let changed: Vec<String> = new
        .iter()
        .filter(|(id, hash)| old.get(*id).is_some_and(|h| h != *hash))
        .map(|(id, _)| id.to_string())
        .collect();

    let augment_started = Instant::now();
    let mut augmented = Vec::new();
    if previous.is_none() || !added.is_empty() || !changed.is_empty() || !removed.is_empty() {
        let report = build(
            &skills,
            &robots,
            &Cache::new(home.path()),
            &BuildOptions {
                seed: DATA_SEED,
                horizon: drom_core::DEFAULT_HORIZON,
                only: Vec::new(),
            },
            &|_| {},
        );
        for skill in report.skills {
            match skill.outcome {
                SkillOutcome::Generated => augmented.push(skill.skill),
                SkillOutcome::Failed(error) => errors.push(format!("{}: {error}", skill.skill)),
                SkillOutcome::Cached | SkillOutcome::Missing => {}
            }
        }
    }
    let augment = augment_started.elapsed();

    let calibrate_started = Instant::now();
    let language = Language::calibrate(encoder.clone(), home, &skills.skills, options)?;
    let calibrate = calibrate_started.elapsed();
    Ok(Rebuilt {
        generation: Generation {
            version: previous.map_or(1, |p| p.version + 1),
            registry: Registry { robots, skills },
            language,
            kept,
            errors,
        },
        added,
        removed,
        changed,
        augmented,
        parse,
        augment,
        calibrate,
    })
}

/// A fine-tune of the checkpoint running beside the session, as requests see it.
#[derive(Clone, Debug)]
pub struct FineTune {
    /// The skills it learns: those the checkpoint does not know as they are now.
    pub skills: Vec<String>,
    /// When it started.
    pub started: Instant,
    /// Its wall-time budget.
    pub budget: Duration,
    /// Steps it plans (0 until it starts).
    pub planned_steps: usize,
    /// Steps done.
    pub step: usize,
    /// A moving average of the loss (NaN before the first step).
    pub loss: f32,
    /// It has ended, trained or failed.
    pub finished: bool,
}

/// How a fine-tune stands, as `:status` and answers report it.
#[derive(Debug, Clone, Serialize)]
pub struct FineTuneReport {
    /// The skills it learns.
    pub skills: Vec<String>,
    /// Steps done.
    pub step: usize,
    /// Steps planned.
    pub planned_steps: usize,
    /// The loss average; `None` before the first step.
    pub loss: Option<f32>,
    /// Seconds since it started.
    pub elapsed_s: f64,
    /// Seconds left.
    pub eta_s: f64,
    /// It has ended.
    pub finished: bool,
}

impl FineTune {
    /// A fine-tune of `skills` starting now with `budget`.
    pub fn new(skills: Vec<String>, budget: Duration) -> FineTune {
        FineTune {
            skills,
            started: Instant::now(),
            budget,
            planned_steps: 0,
            step: 0,
            loss: f32::NAN,
            finished: false,
        }
    }

    /// Seconds left: the budget's rest, or the steps' if they run out sooner.
    pub fn eta_s(&self) -> f64 {
        let elapsed = self.started.elapsed().as_secs_f64();
        let by_budget = (self.budget.as_secs_f64() - elapsed).max(0.0);
        if self.step == 0 || self.planned_steps == 0 {
            return by_budget;
        }
        let by_steps =
            elapsed / self.step as f64 * self.planned_steps.saturating_sub(self.step) as f64;
        by_budget.min(by_steps)
    }

    /// How it stands now.
    pub fn report(&self) -> FineTuneReport {
        FineTuneReport {
            skills: self.skills.clone(),
            step: self.step,
            planned_steps: self.planned_steps,
            loss: self.loss.is_finite().then_some(self.loss),
            elapsed_s: self.started.elapsed().as_secs_f64(),
            eta_s: self.eta_s(),
            finished: self.finished,
        }
    }
}

/// Feeds a training run's progress into a shared [`FineTune`].
pub struct Progress(pub Arc<Mutex<Option<FineTune>>>);

impl Progress {
    fn update(&self, change: impl FnOnce(&mut FineTune)) {
        if let Some(training) = self
            .0
            .lock()
            .unwrap_or_else(|poison| poison.into_inner())
            .as_mut()
        {
            change(training);
        }
    }
}

impl drom_diffusion::TrainObserver for Progress {
    fn on_start(&mut self, planned_steps: usize, _parameters: usize) {
        self.update(|t| t.planned_steps = planned_steps);
    }

    fn on_step(&mut self, step: usize, loss: f32, _learning_rate: f64) {
        self.update(|t| {
            t.step = step;
            t.loss = if t.loss.is_finite() {
                0.98 * t.loss + 0.02 * loss
            } else {
                loss
            };
        });
    }
}

/// Where a dev session's fine-tunes go: this home's `default`, unless the session's skills
/// (`session`) lack some that the checkpoint it starts from knows (`known`): a session on
/// a subset of the skills would otherwise fine-tune `default` down to that subset. Then a
/// checkpoint of that skills folder's own, `dev-<hash of its path>`, which the session
/// also serves once it exists.
pub fn fine_tune_dir(
    home: &Home,
    skills_dir: &Path,
    known: &[String],
    session: &[String],
) -> PathBuf {
    if known.iter().all(|id| session.contains(id)) {
        return home.default_model_dir();
    }
    subset_model_dir(home, skills_dir)
}

/// The checkpoint of a skills folder's own: `dev-<hash of its path>`.
pub fn subset_model_dir(home: &Home, skills_dir: &Path) -> PathBuf {
    let folder = std::fs::canonicalize(skills_dir).unwrap_or_else(|_| skills_dir.to_path_buf());
    let key = drom_core::hash::hash_bytes(folder.to_string_lossy().as_bytes());
    home.model_dir(&format!("dev-{}", &key[..12]))
}

/// Skills the checkpoint in `model` was not trained on as they are now (new or changed
/// since); `None` without a checkpoint.
pub fn untrained_skills(registry: &Registry, model: &Path) -> Option<Vec<String>> {
    let manifest = drom_diffusion::checkpoint::read_manifest(model).ok()?;
    Some(
        registry
            .skills
            .skills
            .iter()
            .filter(|s| {
                !manifest
                    .skills
                    .iter()
                    .any(|m| m.id == s.spec.id.0 && m.folder_hash == s.motion_hash)
            })
            .map(|s| s.spec.id.0.clone())
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_session_on_a_subset_of_the_skills_fine_tunes_its_own_checkpoint() {
        let root = tempfile::tempdir().unwrap();
        let home = Home::at(root.path());
        let ids = |names: &[&str]| -> Vec<String> { names.iter().map(|s| s.to_string()).collect() };
        let all = ids(&["pick_cube", "stack_cube", "button"]);
        let folder = root.path().join("skills");
        // Every skill the checkpoint knows is here (and a new one): `default` learns it.
        let more = ids(&["pick_cube", "stack_cube", "button", "wave"]);
        assert_eq!(
            fine_tune_dir(&home, &folder, &all, &more),
            home.default_model_dir()
        );
        // A subset would drop what it lacks from `default`: its own checkpoint instead.
        let subset = ids(&["pick_cube"]);
        let own = fine_tune_dir(&home, &folder, &all, &subset);
        assert_ne!(own, home.default_model_dir());
        assert!(
            own.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("dev-")
        );
        assert_eq!(
            own,
            fine_tune_dir(&home, &folder, &all, &subset),
            "keyed by the folder"
        );
        let elsewhere = fine_tune_dir(&home, &root.path().join("other"), &all, &subset);
        assert_ne!(own, elsewhere);
    }
}
