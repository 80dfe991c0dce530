//! The diffusion model at the paper's size (MPD's U-Net, 32 → 256 channels, H = 64):
//! one denoiser forward at batch 10, a full 10-candidate 25-step DDIM sample, and one
//! Adam training step at batch 32 as `drom train` takes it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::optim::AdamConfig;
use burn::prelude::*;
use criterion::{Criterion, criterion_group, criterion_main};
use drom_core::{ObjectPose, Waypoint};
use drom_diffusion::checkpoint::{CHECKPOINT_FORMAT, CheckpointManifest};
use drom_diffusion::model::{OBJECT_FEATURES, timestep_embedding};
use drom_diffusion::normalize::Normalizer;
use drom_diffusion::{
    Conditioning, Config, DiffusionModel, NoiseSchedule, SampleRequest, SkillConditioning,
    SkillMeta, StopReason, TemporalUnet, TrainBatch, TrainingSet, loss_and_gradients,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH_SAMPLE: usize = 10;
const BATCH_TRAIN: usize = 32;

fn conditioning(config: &Config, b: usize, device: &Device) -> Conditioning {
    let m = &config.model;
    Conditioning {
        language: Tensor::<2>::random(
            [b, m.language_dim],
            burn::tensor::Distribution::Normal(0.0, 0.05),
            device,
        ),
        objects: Tensor::<3>::random(
            [b, m.max_objects, OBJECT_FEATURES],
            burn::tensor::Distribution::Uniform(-1.0, 1.0),
            device,
        ),
        object_absent: Tensor::<2, Bool>::from_data(
            TensorData::new(vec![false; b * m.max_objects], [b, m.max_objects]),
            device,
        ),
    }
}

fn bench(c: &mut Criterion) {
    let config = Config::paper();
    let m = &config.model;
    let device = Device::default();
    let model = TemporalUnet::new(m, &device);
    println!("paper-size U-Net: {} parameters", model.parameter_count());

    let mut group = c.benchmark_group("diffusion");
    group.sample_size(10);

    let x = Tensor::<3>::random(
        [BATCH_SAMPLE, m.horizon, m.state_dim],
        burn::tensor::Distribution::Normal(0.0, 1.0),
        &device,
    );
    let t = timestep_embedding(&[50; BATCH_SAMPLE], m.base_channels, &device);
    let cond = conditioning(&config, BATCH_SAMPLE, &device);
    group.bench_function("forward_batch10", |b| {
        b.iter(|| {
            let out = model.forward(x.clone(), t.clone(), &cond);
            out.into_data()
        })
    });

    let manifest = CheckpointManifest {
        format: CHECKPOINT_FORMAT,
        config: config.clone(),
        normalizer: Normalizer {
            waypoint_low: vec![0.2, -0.4, 0.0, -1.0, -1.0, -1.0, -1.0, -1.0],
            waypoint_high: vec![0.8, 0.4, 0.6, 1.0, 1.0, 1.0, 1.0, 1.0],
            object_low: [0.3, -0.3, 0.0],
            object_high: [0.7, 0.3, 0.1],
        },
        skills: vec![SkillMeta {
            id: "pick_cube".into(),
            folder_hash: String::new(),
            objects: vec!["cube".into()],
            gripper_pattern: vec![-1, 1],
            max_step_m: 0.05,
            start_orientation: None,
        }],
        skill_set_hash: String::new(),
        parameters: 0,
        epochs: 0,
        steps: 0,
        stop: StopReason::Epochs,
        final_train_loss: 0.0,
        final_val_loss: None,
        best_loss: 0.0,
        elapsed_s: 0.0,
        served_by: Vec::new(),
        weights_sha256: None,
    };
    let sampler = DiffusionModel::new(model.clone(), manifest, device.clone());
    let embedding = vec![0.05f32; m.language_dim];
    let objects = [ObjectPose {
        position: [0.5, 0.0, 0.02],
        yaw_rad: 0.3,
    }];
    let start = Waypoint([0.4, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0, -1.0]);
    group.bench_function("sample_10x25_ddim", |b| {
        b.iter(|| {
            sampler
                .sample(&SampleRequest {
                    skill: "pick_cube",
                    embedding: &embedding,
                    objects: &objects,
                    start: &start,
                    n: BATCH_SAMPLE,
                    seed: 1,
                })
                .unwrap()
        })
    });

    // The training step `drom train` takes: a batch drawn from a data set (random
    // trajectories here), its loss and gradients (halves in parallel on the CPU), Adam.
    let ad = device.clone().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut uniform =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let k = m.max_objects;
    let set = TrainingSet {
        horizon: m.horizon,
        dim: m.state_dim,
        max_objects: k,
        n: BATCH_TRAIN,
        trajectories: uniform(BATCH_TRAIN * m.horizon * m.state_dim),
        objects: uniform(BATCH_TRAIN * k * OBJECT_FEATURES),
        object_absent: vec![false; BATCH_TRAIN * k],
        skill_index: vec![0; BATCH_TRAIN],
        skills: sampler.manifest.skills.clone(),
        conditioning: vec![SkillConditioning {
            id: "pick_cube".into(),
            description: uniform(m.language_dim),
            utterances: vec![uniform(m.language_dim)],
        }],
        normalizer: sampler.manifest.normalizer.clone(),
        skill_set_hash: String::new(),
    };
    let schedule = NoiseSchedule::new(&config.diffusion);
    let indices: Vec<usize> = (0..BATCH_TRAIN).collect();
    let batch = TrainBatch::draw(&set, &indices, &schedule, &config, &mut rng);
    let mut train_model = Some(TemporalUnet::new(m, &ad));
    let mut optimizer = AdamConfig::new().init();
    group.bench_function("train_step_batch32", |b| {
        b.iter(|| {
            let model = train_model.take().unwrap();
            let (_, grads) = loss_and_gradients(&model, &batch, &config, &ad);
            train_model = Some(optimizer.step(1e-4, model, grads));
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
