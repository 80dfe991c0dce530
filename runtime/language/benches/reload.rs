//! `cargo bench -p drom-language --bench reload` (needs the model: `./run.sh test` installs it).
//!
//! - `dev/reload/one_changed_skill`: what `drom dev` does after a save changes one skill of
//!   the 17 — parse every folder, augment the changed one (300 trajectories; the others
//!   come from the cache, and the combined dataset is rewritten), recalibrate the router
//!   (only the changed skill's utterances are embedded again) and swap the result in. The
//!   session runs exactly these library calls; its reload events report the same parts.
#![allow(clippy::expect_used, clippy::panic)] // A benchmark without its model has nothing to measure.

use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

use burn::prelude::Device;
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use drom_core::robot::load_robots;
use drom_core::skill::load_skills;
use drom_dataset::{BuildOptions, Cache, build};
use drom_language::{ConformalOptions, Encoder, Router, default_model_dir, router_for};

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("creates");
    for entry in std::fs::read_dir(from).expect("lists") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).expect("copies");
        }
    }
}

fn rebuild(skills_dir: &Path, robots_dir: &Path, cache: &Cache, encoder: &Encoder) -> Router {
    let robots = load_robots(robots_dir);
    let skills = load_skills(skills_dir, &robots);
    assert!(skills.errors.is_empty(), "{:?}", skills.errors);
    let report = build(
        &skills,
        &robots,
        cache,
        &BuildOptions {
            seed: 7,
            horizon: drom_core::DEFAULT_HORIZON,
            only: Vec::new(),
        },
        &|_| {},
    );
    assert_eq!(report.n_failed(), 0);
    router_for(
        &skills.skills,
        encoder,
        cache.root(),
        &ConformalOptions::default(),
    )
    .expect("calibrates")
}

fn bench(c: &mut Criterion) {
    let home = std::env::var_os("DROM_HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_default()).join(".cache/drom")
        });
    let encoder =
        Encoder::load(&default_model_dir(&home), &Device::flex()).unwrap_or_else(|e| panic!("{e}"));
    let root = PathBuf::from(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..");
    let work = tempfile::tempdir().expect("temp dir");
    let skills_dir = work.path().join("skills");
    copy_dir(&root.join("skills"), &skills_dir);
    let robots_dir = root.join("robots");
    let cache = Cache::new(work.path().join("home"));
    // The session's state before the save: everything augmented and embedded once.
    let current = RwLock::new(Arc::new(rebuild(
        &skills_dir,
        &robots_dir,
        &cache,
        &encoder,
    )));
    let utterances = skills_dir.join("pick_cube/utterances.txt");
    let original = std::fs::read_to_string(&utterances).expect("reads");
    let mut save = 0usize;

    let mut group = c.benchmark_group("dev");
    group.sample_size(10);
    group.bench_function("reload/one_changed_skill", |b| {
        b.iter_batched(
            || {
                save += 1;
                std::fs::write(&utterances, format!("{original}lift cube number {save}\n"))
                    .expect("writes");
            },
            |()| {
                let router = Arc::new(rebuild(&skills_dir, &robots_dir, &cache, &encoder));
                *current.write().expect("not poisoned") = router;
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
