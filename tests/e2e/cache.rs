//! The dataset cache: what changed is rebuilt, nothing else; the combined dataset.

use drom_core::robot::load_robots;
use drom_core::skill::load_skills;
use drom_dataset::{BuildOptions, BuildReport, Cache, Combined, SkillOutcome, build, read_dataset};

use crate::{copy_skills, root};

fn run(skills_dir: &std::path::Path, cache: &Cache, seed: u64) -> BuildReport {
    let robots = load_robots(&root().join("robots"));
    let skills = load_skills(skills_dir, &robots);
    build(
        &skills,
        &robots,
        cache,
        &BuildOptions {
            seed,
            horizon: 64,
            only: vec![],
        },
        &|_| {},
    )
}

fn outcome(report: &BuildReport, skill: &str) -> &'static str {
    match report
        .skills
        .iter()
        .find(|s| s.skill == skill)
        .map(|s| &s.outcome)
    {
        Some(SkillOutcome::Generated) => "generated",
        Some(SkillOutcome::Cached) => "cached",
        Some(SkillOutcome::Missing) => "missing",
        Some(SkillOutcome::Failed(_)) => "failed",
        None => "absent",
    }
}

#[test]
fn a_changed_skill_invalidates_only_its_own_entry() {
    let skills = tempfile::tempdir().unwrap();
    let home = tempfile::tempdir().unwrap();
    copy_skills(skills.path(), &["pick_cube", "stack_cube"]);
    let cache = Cache::new(home.path());

    let first = run(skills.path(), &cache, 7);
    assert_eq!((first.n_generated(), first.n_cached()), (2, 0));
    assert!(matches!(first.combined, Combined::Written));
    let dataset = read_dataset(&cache.dataset_path()).unwrap();
    assert_eq!(
        (dataset.n, dataset.horizon, dataset.n_objects),
        (600, 64, 1)
    );
    assert_eq!(dataset.skill_index.iter().filter(|&&i| i == 0).count(), 300);
    assert!(dataset.context_mask.iter().all(|&m| m == 1));
    let bytes = std::fs::read(cache.dataset_path()).unwrap();

    let second = run(skills.path(), &cache, 7);
    assert_eq!((second.n_generated(), second.n_cached()), (0, 2));
    assert!(matches!(second.combined, Combined::Unchanged));

    // Wording is not motion: new utterances leave every entry and the dataset as they are.
    let utterances = skills.path().join("stack_cube/utterances.txt");
    let text = std::fs::read_to_string(&utterances).unwrap();
    std::fs::write(
        &utterances,
        format!("{text}set it down on top of that cube\n"),
    )
    .unwrap();
    let worded = run(skills.path(), &cache, 7);
    assert_eq!((worded.n_generated(), worded.n_cached()), (0, 2));
    assert!(matches!(worded.combined, Combined::Unchanged));

    // Nor are comments and what only the planner reads (`requires`, `effects`, `planner`).
    let yaml = skills.path().join("stack_cube/skill.yaml");
    let text = std::fs::read_to_string(&yaml).unwrap();
    let planner_only =
        format!("{text}# reviewed\n").replacen("effects: [", "effects: [stacked, ", 1);
    assert_ne!(planner_only, format!("{text}# reviewed\n"));
    std::fs::write(&yaml, planner_only).unwrap();
    let annotated = run(skills.path(), &cache, 7);
    assert_eq!((annotated.n_generated(), annotated.n_cached()), (0, 2));
    assert!(matches!(annotated.combined, Combined::Unchanged));
    assert_eq!(std::fs::read(cache.dataset_path()).unwrap(), bytes);

    // An edit of what trajectories are made from (DMP, augmentation, ranges) makes that
    // skill's entry anew.
    assert!(text.contains("alpha_y: 25.0"));
    std::fs::write(&yaml, text.replacen("alpha_y: 25.0", "alpha_y: 24.0", 1)).unwrap();
    let third = run(skills.path(), &cache, 7);
    assert_eq!(outcome(&third, "stack_cube"), "generated");
    assert_eq!(outcome(&third, "pick_cube"), "cached");
    assert!(matches!(third.combined, Combined::Written));
    assert_ne!(std::fs::read(cache.dataset_path()).unwrap(), bytes);
    let stack_entries = std::fs::read_dir(cache.entries_dir())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with("stack_cube-")
        })
        .count();
    assert_eq!(
        stack_entries, 2,
        "the stale entry is removed: one .safetensors and one .json remain"
    );
}

#[test]
fn same_seed_same_bytes_in_two_caches() {
    let skills = tempfile::tempdir().unwrap();
    copy_skills(skills.path(), &["grab_handle"]);
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    run(skills.path(), &Cache::new(a.path()), 5);
    run(skills.path(), &Cache::new(b.path()), 5);
    run(skills.path(), &Cache::new(c.path()), 6);
    let read =
        |dir: &tempfile::TempDir| std::fs::read(Cache::new(dir.path()).dataset_path()).unwrap();
    assert_eq!(read(&a), read(&b));
    assert_ne!(read(&a), read(&c));
}

#[test]
fn a_broken_skill_does_not_stop_the_others_from_augmenting() {
    let skills = tempfile::tempdir().unwrap();
    let home = tempfile::tempdir().unwrap();
    copy_skills(skills.path(), &["pick_cube", "stir"]);
    let demo = skills.path().join("stir/demos/demo_0.csv");
    let text = std::fs::read_to_string(&demo).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut cells: Vec<String> = lines[5].split(',').map(str::to_owned).collect();
    cells[1] = "NaN".into();
    lines[5] = cells.join(",");
    std::fs::write(&demo, lines.join("\n")).unwrap();

    let robots = load_robots(&root().join("robots"));
    let set = load_skills(skills.path(), &robots);
    assert_eq!(set.skills.len(), 1);
    let error = set.errors[0].error.to_string();
    assert!(
        error.contains("demo_0.csv:6") && error.contains("`px`"),
        "{error}"
    );
    let report = build(
        &set,
        &robots,
        &Cache::new(home.path()),
        &BuildOptions {
            seed: 7,
            horizon: 64,
            only: vec![],
        },
        &|_| {},
    );
    assert_eq!(outcome(&report, "pick_cube"), "generated");
    assert!(matches!(report.combined, Combined::Written));
}

/// Rejects every other trajectory of the skills it covers, as a simulator replay would
/// reject those that fail.
struct EveryOther {
    covers: &'static str,
    reject_all: bool,
}

impl drom_dataset::Replay for EveryOther {
    fn tag(&self, skill: &drom_core::skill::Skill) -> Option<String> {
        (skill.spec.id.0 == self.covers).then(|| "every-other-v1".to_string())
    }

    fn replay(
        &self,
        _skill: &drom_core::skill::Skill,
        samples: &drom_dmp::SkillSamples,
    ) -> Result<Vec<Option<String>>, String> {
        Ok((0..samples.trajectories.len())
            .map(|i| (self.reject_all || i % 2 == 1).then(|| "collision".to_string()))
            .collect())
    }
}

fn run_replayed(skills_dir: &std::path::Path, cache: &Cache, replay: &EveryOther) -> BuildReport {
    let robots = load_robots(&root().join("robots"));
    let skills = load_skills(skills_dir, &robots);
    drom_dataset::build_with(
        &skills,
        &robots,
        cache,
        &BuildOptions {
            seed: 7,
            horizon: 64,
            only: vec![],
        },
        Some(replay),
        &|_| {},
    )
}

#[test]
fn a_replay_keeps_only_the_trajectories_it_passes_and_counts_the_others() {
    let skills = tempfile::tempdir().unwrap();
    let home = tempfile::tempdir().unwrap();
    copy_skills(skills.path(), &["pick_cube", "stack_cube"]);
    let cache = Cache::new(home.path());
    let plain = run(skills.path(), &cache, 7);
    assert_eq!(plain.n_generated(), 2);
    let plain_stack = read_dataset(&cache.dataset_path()).unwrap();

    let replay = EveryOther {
        covers: "stack_cube",
        reject_all: false,
    };
    let replayed = run_replayed(skills.path(), &cache, &replay);
    // Only the covered skill is rebuilt; the other's entry serves both kinds of build.
    assert_eq!(outcome(&replayed, "stack_cube"), "generated");
    assert_eq!(outcome(&replayed, "pick_cube"), "cached");
    let entry = replayed
        .skills
        .iter()
        .find(|s| s.skill == "stack_cube")
        .and_then(|s| s.manifest.clone())
        .unwrap();
    assert_eq!(entry.n_trajectories, 150);
    assert_eq!(
        entry.replay_failures,
        Some([("collision".to_string(), 150)].into_iter().collect())
    );
    let dataset = read_dataset(&cache.dataset_path()).unwrap();
    assert_eq!(dataset.n, 450);
    // The kept rows are the even ones of the unreplayed entry, in order.
    let row = 64 * 8;
    let stack_index = 1;
    let plain_rows: Vec<&[f32]> = plain_stack
        .trajectories
        .chunks(row)
        .zip(&plain_stack.skill_index)
        .filter(|(_, i)| **i == stack_index)
        .map(|(r, _)| r)
        .collect();
    let kept_rows: Vec<&[f32]> = dataset
        .trajectories
        .chunks(row)
        .zip(&dataset.skill_index)
        .filter(|(_, i)| **i == stack_index)
        .map(|(r, _)| r)
        .collect();
    assert_eq!(kept_rows.len(), 150);
    for (k, kept) in kept_rows.iter().enumerate() {
        assert_eq!(*kept, plain_rows[2 * k], "row {k}");
    }

    // Both kinds of entry stay in the cache: switching back needs no rebuild.
    let again = run(skills.path(), &cache, 7);
    assert_eq!((again.n_generated(), again.n_cached()), (0, 2));
    assert_eq!(read_dataset(&cache.dataset_path()).unwrap().n, 600);
}

#[test]
fn a_replay_that_rejects_everything_fails_that_skill_with_its_reasons() {
    let skills = tempfile::tempdir().unwrap();
    let home = tempfile::tempdir().unwrap();
    copy_skills(skills.path(), &["pick_cube", "stack_cube"]);
    let cache = Cache::new(home.path());
    let replay = EveryOther {
        covers: "pick_cube",
        reject_all: true,
    };
    let report = run_replayed(skills.path(), &cache, &replay);
    assert_eq!(outcome(&report, "stack_cube"), "generated");
    let failed = report
        .skills
        .iter()
        .find(|s| s.skill == "pick_cube")
        .unwrap();
    let SkillOutcome::Failed(error) = &failed.outcome else {
        panic!("pick_cube should fail, got {:?}", failed.outcome);
    };
    let text = error.to_string();
    assert!(
        text.contains("pick_cube") && text.contains("collision"),
        "{text}"
    );
    assert!(matches!(report.combined, Combined::Skipped(_)));
}
