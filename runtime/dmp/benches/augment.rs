//! `cargo bench -p drom-dmp --bench augment`: DMP augmentation of the bundled skills.
//!
//! - `dmp/augment/all_17x300`: every bundled skill, 300 trajectories each, 1 ms
//!   integration step, validated and resampled to 64 waypoints (no file I/O).
//! - `dmp/augment/pick_cube_x300`: one skill.
//! - `dmp/fit/one_demo`: fitting the segment DMPs of one demo.
#![allow(clippy::expect_used, clippy::panic)] // A benchmark without its fixtures has nothing to measure.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use drom_core::robot::load_robots;
use drom_core::skill::load_skills;
use drom_dmp::{AugmentOptions, DemoModel, augment_skill};
use rayon::prelude::*;

fn bench(c: &mut Criterion) {
    let root = Path::new(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..");
    let robots = load_robots(&root.join("robots"));
    let skills = load_skills(&root.join("skills"), &robots);
    assert!(
        skills.errors.is_empty(),
        "bundled skills must load: {:?}",
        skills.errors
    );
    let options = AugmentOptions {
        seed: 7,
        horizon: 64,
    };
    let workspace = |robot: &str| {
        robots
            .get(robot)
            .map(|r| r.workspace)
            .expect("robot of a bundled skill")
    };

    let mut group = c.benchmark_group("dmp");
    group.sample_size(10);
    group.bench_function("augment/all_17x300", |b| {
        b.iter(|| {
            let n: usize = skills
                .skills
                .par_iter()
                .map(|s| {
                    augment_skill(s, &workspace(&s.spec.robot), &options)
                        .map(|r| r.trajectories.len())
                        .unwrap_or(0)
                })
                .sum();
            assert_eq!(n, 17 * 300);
        })
    });
    let pick = skills.get("pick_cube").expect("pick_cube is bundled");
    group.bench_function("augment/pick_cube_x300", |b| {
        b.iter(|| augment_skill(pick, &workspace("panda"), &options).map(|r| r.trajectories.len()))
    });
    group.bench_function("fit/one_demo", |b| {
        b.iter(|| DemoModel::fit(&pick.demos[0], &pick.spec).map(|m| m.gripper_pattern.len()))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
