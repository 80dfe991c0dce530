//! `cargo bench -p drom-language --bench encode` (needs the model: `./run.sh test` installs it).
//!
//! - `language/encode/batch_1_10_words`: one 10-word command, the latency a user feels.
//! - `language/encode/batch_64`: 64 commands in one pass; throughput = 64 / time.
//! - `language/route/17_skills`: the conformal router on one embedding.
#![allow(clippy::expect_used, clippy::panic)] // A benchmark without its model has nothing to measure.

use std::path::PathBuf;

use burn::prelude::Device;
use criterion::{Criterion, criterion_group, criterion_main};
use drom_language::{ConformalOptions, Encoder, default_model_dir, router_for};

fn bench(c: &mut Criterion) {
    let home = std::env::var_os("DROM_HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_default()).join(".cache/drom")
        });
    let encoder =
        Encoder::load(&default_model_dir(&home), &Device::flex()).unwrap_or_else(|e| panic!("{e}"));
    let command = "pick up the small red cube next to the drawer";
    assert_eq!(command.split_whitespace().count(), 10);
    let batch: Vec<String> = (0..64).map(|i| format!("{command} number {i}")).collect();
    let batch: Vec<&str> = batch.iter().map(String::as_str).collect();

    let mut group = c.benchmark_group("language");
    group.bench_function("encode/batch_1_10_words", |b| {
        b.iter(|| encoder.encode(&[command]).expect("encodes"))
    });
    group.sample_size(10);
    group.bench_function("encode/batch_64", |b| {
        b.iter(|| encoder.encode(&batch).expect("encodes"))
    });

    let root = PathBuf::from(
        &*std::env::var("CARGO_MANIFEST_DIR")
            .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_owned()),
    )
    .join("../..");
    let robots = drom_core::robot::load_robots(&root.join("robots"));
    let skills = drom_core::skill::load_skills(&root.join("skills"), &robots);
    let cache = tempfile::tempdir().expect("temp dir");
    let router = router_for(
        &skills.skills,
        &encoder,
        cache.path(),
        &ConformalOptions::default(),
    )
    .expect("calibrates");
    let query = encoder.encode(&[command]).expect("encodes").remove(0);
    group.sample_size(100);
    group.bench_function("route/17_skills", |b| b.iter(|| router.route(&query)));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
