//! Building the cache: augment what changed, reuse what did not, assemble the whole.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use drom_core::hash::hash_bytes;
use drom_core::robot::RobotSet;
use drom_core::skill::{Skill, SkillSet};
use drom_dmp::{AugmentOptions, SkillSamples, augment_skill};
use rayon::prelude::*;
use std::collections::BTreeMap;

use crate::format::{Dataset, EntryManifest, Manifest, ManifestSkill, Rejected, read_dataset};
use drom_core::fs::atomic_write;

use crate::{Cache, DatasetError, GENERATOR_VERSION};

/// What to build.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// Augmentation seed.
    pub seed: u64,
    /// Waypoints per trajectory.
    pub horizon: usize,
    /// Only (re)generate these skills; empty means all. Others are used if cached.
    pub only: Vec<String>,
}

/// Checks augmented trajectories by running them, as the paper validates its augmented
/// data in simulation: only trajectories that pass join the dataset.
pub trait Replay: Sync {
    /// What identifies this check in a cache key, for skills it replays; `None` for a
    /// skill it cannot replay (no simulator), whose entry is then built as without it.
    fn tag(&self, skill: &Skill) -> Option<String>;
    /// One verdict per trajectory of `samples`: `None` to keep it, else the failure
    /// category that rejects it. An `Err` says the replay itself could not run.
    fn replay(&self, skill: &Skill, samples: &SkillSamples) -> Result<Vec<Option<String>>, String>;
}

/// What happened to one skill.
#[derive(Debug)]
pub enum SkillOutcome {
    /// Augmented now.
    Generated,
    /// Its cache entry was current.
    Cached,
    /// Not asked for and not cached.
    Missing,
    /// Augmentation or writing failed.
    Failed(DatasetError),
}

/// One skill's line in the report.
#[derive(Debug)]
pub struct SkillReport {
    /// The skill.
    pub skill: String,
    /// What happened.
    pub outcome: SkillOutcome,
    /// Its entry, when there is one.
    pub manifest: Option<EntryManifest>,
}

/// What happened to the combined dataset.
#[derive(Debug)]
pub enum Combined {
    /// Written anew.
    Written,
    /// Already current.
    Unchanged,
    /// Not written, and why.
    Skipped(String),
    /// Writing failed.
    Failed(DatasetError),
}

/// The outcome of [`build`].
#[derive(Debug)]
pub struct BuildReport {
    /// One line per skill, sorted by id.
    pub skills: Vec<SkillReport>,
    /// The combined dataset.
    pub combined: Combined,
    /// Wall time.
    pub elapsed: Duration,
}

impl BuildReport {
    /// Skills augmented in this run.
    pub fn n_generated(&self) -> usize {
        self.skills
            .iter()
            .filter(|s| matches!(s.outcome, SkillOutcome::Generated))
            .count()
    }

    /// Skills served from the cache.
    pub fn n_cached(&self) -> usize {
        self.skills
            .iter()
            .filter(|s| matches!(s.outcome, SkillOutcome::Cached))
            .count()
    }

    /// Skills that failed.
    pub fn n_failed(&self) -> usize {
        self.skills
            .iter()
            .filter(|s| matches!(s.outcome, SkillOutcome::Failed(_)))
            .count()
    }
}

/// Augments every skill in `skills` whose cache entry is missing or stale (in parallel),
/// then writes the combined dataset if every skill has an entry and it changed.
/// `progress` is called as each skill finishes.
pub fn build(
    skills: &SkillSet,
    robots: &RobotSet,
    cache: &Cache,
    options: &BuildOptions,
    progress: &(dyn Fn(&SkillReport) + Sync),
) -> BuildReport {
    build_with(skills, robots, cache, options, None, progress)
}

/// As [`build`], keeping only the trajectories `replay` passes for the skills it can
/// replay.
pub fn build_with(
    skills: &SkillSet,
    robots: &RobotSet,
    cache: &Cache,
    options: &BuildOptions,
    replay: Option<&dyn Replay>,
    progress: &(dyn Fn(&SkillReport) + Sync),
) -> BuildReport {
    let started = Instant::now();
    let mut reports: Vec<SkillReport> = skills
        .skills
        .par_iter()
        .map(|skill| {
            let report = build_one(skill, robots, cache, options, replay);
            progress(&report);
            report
        })
        .collect();
    reports.sort_by(|a, b| a.skill.cmp(&b.skill));
    let combined = write_combined(&reports, cache, options);
    BuildReport {
        skills: reports,
        combined,
        elapsed: started.elapsed(),
    }
}

fn build_one(
    skill: &Skill,
    robots: &RobotSet,
    cache: &Cache,
    options: &BuildOptions,
    replay: Option<&dyn Replay>,
) -> SkillReport {
    let id = skill.spec.id.0.clone();
    let report = |outcome, manifest| SkillReport {
        skill: id.clone(),
        outcome,
        manifest,
    };
    let Some(robot) = robots.get(&skill.spec.robot) else {
        let problem = format!("robot `{}` is not loaded", skill.spec.robot);
        return report(
            SkillOutcome::Failed(DatasetError::Format {
                path: skill.folder.join("skill.yaml"),
                problem,
            }),
            None,
        );
    };
    let w = robot.workspace;
    let replay = replay.and_then(|r| r.tag(skill).map(|tag| (r, tag)));
    // Without a replay the key is what it always was, so existing entries stay valid.
    let replay_key = replay
        .as_ref()
        .map(|(_, tag)| format!("|{tag}"))
        .unwrap_or_default();
    let key = hash_bytes(
        format!(
            "v{GENERATOR_VERSION}|{}|{:?}|{:?}|{}|{}{replay_key}",
            skill.motion_hash, w.min, w.max, options.seed, options.horizon
        )
        .as_bytes(),
    );
    // Replayed entries live beside unreplayed ones (a dev session builds without the
    // replay), so neither build deletes the other's.
    let stem = entry_stem(&id, replay.is_some());
    let (data_path, json_path) = entry_paths(cache, &stem, &key);
    if let Some(manifest) =
        read_entry_manifest(&json_path).filter(|m| m.key == key && data_path.exists())
    {
        return report(SkillOutcome::Cached, Some(manifest));
    }
    if !options.only.is_empty() && !options.only.contains(&id) {
        return report(SkillOutcome::Missing, None);
    }
    let augment_options = AugmentOptions {
        seed: options.seed,
        horizon: options.horizon,
    };
    let mut samples = match augment_skill(skill, &w, &augment_options) {
        Ok(samples) => samples,
        Err(source) => {
            return report(
                SkillOutcome::Failed(DatasetError::Augment {
                    skill: id.clone(),
                    source,
                }),
                None,
            );
        }
    };
    let replayed = match replay {
        Some((replay, _)) => match replay_filter(replay, skill, &mut samples) {
            Ok(failures) => Some(failures),
            Err(problem) => {
                return report(
                    SkillOutcome::Failed(DatasetError::Replay {
                        skill: id.clone(),
                        problem,
                    }),
                    None,
                );
            }
        },
        None => None,
    };
    let mut manifest = entry_manifest(skill, &robot.id, &key, options, &samples);
    manifest.replay_failures = replayed;
    match write_entry(cache, &stem, &key, &samples, &manifest) {
        Ok(()) => report(SkillOutcome::Generated, Some(manifest)),
        Err(error) => report(SkillOutcome::Failed(error), None),
    }
}

/// Drops the trajectories `replay` fails; returns the failures by category.
fn replay_filter(
    replay: &dyn Replay,
    skill: &Skill,
    samples: &mut SkillSamples,
) -> Result<BTreeMap<String, usize>, String> {
    let started = Instant::now();
    let verdicts = replay.replay(skill, samples)?;
    if verdicts.len() != samples.trajectories.len() {
        return Err(format!(
            "the replay judged {} trajectories of {}",
            verdicts.len(),
            samples.trajectories.len()
        ));
    }
    let mut failures: BTreeMap<String, usize> = BTreeMap::new();
    for verdict in verdicts.iter().flatten() {
        *failures.entry(verdict.clone()).or_default() += 1;
    }
    if failures.values().sum::<usize>() == verdicts.len() {
        return Err(format!(
            "every one of the {} augmented trajectories failed its replay ({failures:?}): check the demos and ranges against the simulator with `drom eval sim --source dmp --skill {}`",
            verdicts.len(),
            skill.spec.id
        ));
    }
    let passed: Vec<bool> = verdicts.iter().map(Option::is_none).collect();
    retain_passed(&mut samples.trajectories, &passed);
    retain_passed(&mut samples.contexts, &passed);
    retain_passed(&mut samples.demo_index, &passed);
    samples.elapsed += started.elapsed();
    Ok(failures)
}

fn retain_passed<T>(items: &mut Vec<T>, passed: &[bool]) {
    let mut verdict = passed.iter();
    items.retain(|_| verdict.next().copied().unwrap_or(false));
}

/// The file-name stem of a skill's entries: `<id>`, or `<id>+replay` when replayed.
fn entry_stem(id: &str, replayed: bool) -> String {
    if replayed {
        format!("{id}+replay")
    } else {
        id.to_string()
    }
}

/// One writer of a data file and its manifest at a time: the pair is written under the
/// folder's lock, so two processes on one `DROM_HOME` never interleave them.
fn lock(dir: &std::path::Path, doing: &str) -> Result<drom_core::fs::FolderLock, DatasetError> {
    Ok(drom_core::fs::FolderLock::acquire(dir, doing, |holder| {
        tracing::warn!(
            "waiting for {holder} to finish writing in {}",
            dir.display()
        );
    })?)
}

fn entry_paths(cache: &Cache, id: &str, key: &str) -> (PathBuf, PathBuf) {
    let stem = format!("{id}-{}", &key[..16]);
    let dir = cache.entries_dir();
    (
        dir.join(format!("{stem}.safetensors")),
        dir.join(format!("{stem}.json")),
    )
}

fn read_entry_manifest(path: &std::path::Path) -> Option<EntryManifest> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

fn entry_manifest(
    skill: &Skill,
    robot: &str,
    key: &str,
    options: &BuildOptions,
    samples: &SkillSamples,
) -> EntryManifest {
    let mut per_demo = vec![0usize; skill.demos.len()];
    for &d in &samples.demo_index {
        per_demo[d] += 1;
    }
    let r = samples.rejections;
    EntryManifest {
        skill: skill.spec.id.0.clone(),
        robot: robot.to_string(),
        key: key.to_string(),
        folder_hash: skill.motion_hash.clone(),
        seed: options.seed,
        horizon: options.horizon,
        generator_version: GENERATOR_VERSION,
        n_trajectories: samples.trajectories.len(),
        per_demo,
        demos: skill.demos.iter().map(|d| d.name.clone()).collect(),
        objects: skill.spec.objects.iter().map(|o| o.name.clone()).collect(),
        rejected: Rejected {
            non_finite: r.non_finite,
            quaternion: r.quaternion,
            workspace: r.workspace,
            gripper: r.gripper,
        },
        elapsed_s: samples.elapsed.as_secs_f64(),
        replay_failures: None,
    }
}

fn write_entry(
    cache: &Cache,
    id: &str,
    key: &str,
    samples: &SkillSamples,
    manifest: &EntryManifest,
) -> Result<(), DatasetError> {
    let n = samples.trajectories.len();
    let n_objects = manifest.objects.len();
    let horizon = manifest.horizon;
    let mut trajectories = Vec::with_capacity(n * horizon * 8);
    for trajectory in &samples.trajectories {
        for waypoint in trajectory.waypoints() {
            trajectories.extend(waypoint.0.iter().map(|&v| v as f32));
        }
    }
    let context = samples
        .contexts
        .iter()
        .flat_map(|objects| objects.iter().flat_map(|o| o.to_array().map(|v| v as f32)))
        .collect();
    let dataset = Dataset {
        n,
        horizon,
        n_objects,
        trajectories,
        context,
        context_mask: vec![1; n * n_objects],
        skill_index: vec![0; n],
        demo_index: samples.demo_index.iter().map(|&d| d as u32).collect(),
    };
    let (data_path, json_path) = entry_paths(cache, id, key);
    let _writer = lock(
        &cache.entries_dir(),
        &format!("writing the dataset of {id}"),
    )?;
    atomic_write(&data_path, &dataset.to_bytes(&data_path)?)?;
    let json = serde_json::to_vec_pretty(manifest).map_err(|e| DatasetError::Format {
        path: json_path.clone(),
        problem: e.to_string(),
    })?;
    atomic_write(&json_path, &json)?;
    remove_stale_entries(cache, id, &data_path, &json_path);
    Ok(())
}

/// Older entries of the same skill (other keys) are dead weight once a new one exists.
fn remove_stale_entries(
    cache: &Cache,
    id: &str,
    keep_data: &std::path::Path,
    keep_json: &std::path::Path,
) {
    let Ok(entries) = std::fs::read_dir(cache.entries_dir()) else {
        return;
    };
    let prefix = format!("{id}-");
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        let is_entry = rest.len() > 17
            && rest.as_bytes()[..16].iter().all(u8::is_ascii_hexdigit)
            && (rest.ends_with(".json") || rest.ends_with(".safetensors"));
        if is_entry && path != keep_data && path != keep_json {
            let _ = std::fs::remove_file(&path);
        }
    }
}

fn write_combined(reports: &[SkillReport], cache: &Cache, options: &BuildOptions) -> Combined {
    let missing: Vec<&str> = reports
        .iter()
        .filter(|r| r.manifest.is_none())
        .map(|r| r.skill.as_str())
        .collect();
    if reports.is_empty() {
        return Combined::Skipped("no valid skills".into());
    }
    if !missing.is_empty() {
        return Combined::Skipped(format!("no dataset yet for {}", missing.join(", ")));
    }
    let max_objects = reports
        .iter()
        .filter_map(|r| r.manifest.as_ref())
        .map(|m| m.objects.len())
        .max()
        .unwrap_or(0);
    let mut skills = Vec::with_capacity(reports.len());
    let mut offset = 0usize;
    let mut set_hash = String::new();
    for (index, report) in reports.iter().enumerate() {
        let Some(entry) = report.manifest.clone() else {
            continue;
        };
        set_hash.push_str(&format!("{}={};", entry.skill, entry.folder_hash));
        let n = entry.n_trajectories;
        skills.push(ManifestSkill {
            index,
            entry,
            offset,
        });
        offset += n;
    }
    let manifest = Manifest {
        format: 1,
        horizon: options.horizon,
        max_objects,
        n_trajectories: offset,
        skill_set_hash: hash_bytes(set_hash.as_bytes()),
        skills,
    };
    let current = std::fs::read_to_string(cache.manifest_path())
        .ok()
        .and_then(|t| serde_json::from_str::<Manifest>(&t).ok());
    if current.as_ref() == Some(&manifest) && cache.dataset_path().exists() {
        return Combined::Unchanged;
    }
    match assemble(&manifest, cache) {
        Ok(()) => Combined::Written,
        Err(error) => Combined::Failed(error),
    }
}

fn assemble(manifest: &Manifest, cache: &Cache) -> Result<(), DatasetError> {
    let n = manifest.n_trajectories;
    let k = manifest.max_objects;
    let h = manifest.horizon;
    let mut all = Dataset {
        n,
        horizon: h,
        n_objects: k,
        trajectories: Vec::with_capacity(n * h * 8),
        context: vec![0.0; n * k * 4],
        context_mask: vec![0; n * k],
        skill_index: Vec::with_capacity(n),
        demo_index: Vec::with_capacity(n),
    };
    for skill in &manifest.skills {
        let stem = entry_stem(&skill.entry.skill, skill.entry.replay_failures.is_some());
        let (data_path, _) = entry_paths(cache, &stem, &skill.entry.key);
        let part = read_dataset(&data_path)?;
        if part.n != skill.entry.n_trajectories || part.horizon != h {
            return Err(DatasetError::Format {
                path: data_path,
                problem: format!(
                    "holds {} rows of {} waypoints, manifest says {} of {h}",
                    part.n, part.horizon, skill.entry.n_trajectories
                ),
            });
        }
        all.trajectories.extend_from_slice(&part.trajectories);
        for row in 0..part.n {
            let dst = skill.offset + row;
            for slot in 0..part.n_objects {
                let src = (row * part.n_objects + slot) * 4;
                all.context[(dst * k + slot) * 4..(dst * k + slot) * 4 + 4]
                    .copy_from_slice(&part.context[src..src + 4]);
                all.context_mask[dst * k + slot] = 1;
            }
        }
        all.skill_index
            .extend(std::iter::repeat_n(skill.index as u32, part.n));
        all.demo_index.extend_from_slice(&part.demo_index);
    }
    let path = cache.dataset_path();
    let _writer = lock(&cache.datasets_dir(), "writing the combined dataset")?;
    atomic_write(&path, &all.to_bytes(&path)?)?;
    let json = serde_json::to_vec_pretty(manifest).map_err(|e| DatasetError::Format {
        path: cache.manifest_path(),
        problem: e.to_string(),
    })?;
    Ok(atomic_write(&cache.manifest_path(), &json)?)
}
