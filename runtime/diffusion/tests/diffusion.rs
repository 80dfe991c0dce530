//! Tiny-config tests of the diffusion model: shapes, schedule, overfitting, DDIM
//! determinism, inpainting, checkpoints, skill-set checks, the NaN guard and ranking.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use burn::prelude::*;
use drom_core::robot::Aabb;
use drom_core::{ObjectPose, Waypoint};
use drom_dataset::Dataset;
use drom_diffusion::checkpoint::{self, CheckpointManifest};
use drom_diffusion::normalize::Normalizer;
use drom_diffusion::train::Quiet;
use drom_diffusion::{
    Conditioning, Config, DiffusionError, DiffusionModel, Keep, LrSchedule, NoiseSchedule,
    RankLimits, Rejection, SampleRequest, ScheduleKind, SkillConditioning, SkillSource,
    TemporalUnet, TrainOptions, TrainingSet, rank, train,
};

const H: usize = 16;

/// Straight reaches from a start to 5 cm above an object, gripper closing halfway.
fn synthetic_dataset(n: usize) -> Dataset {
    synthetic_dataset_hovering(n, 0.05)
}

/// [`synthetic_dataset`] with the second skill's goal `hover_m` above the first's.
fn synthetic_dataset_hovering(n: usize, hover_m: f32) -> Dataset {
    let mut trajectories = Vec::new();
    let mut context = Vec::new();
    let mut context_mask = Vec::new();
    let mut skill_index = Vec::new();
    for i in 0..n {
        let skill = i % 2;
        let object = [0.4 + 0.05 * i as f32, -0.1 + 0.07 * i as f32, 0.02];
        let start = [0.3, 0.0, 0.4];
        let goal = [
            object[0],
            object[1],
            object[2] + 0.05 + hover_m * skill as f32,
        ];
        for k in 0..H {
            let s = k as f32 / (H - 1) as f32;
            for d in 0..3 {
                trajectories.push(start[d] + s * (goal[d] - start[d]));
            }
            trajectories.extend([1.0, 0.0, 0.0, 0.0]);
            trajectories.push(if k < H / 2 { -1.0 } else { 1.0 });
        }
        context.extend([object[0], object[1], object[2], 0.3 * i as f32]);
        context.extend([0.5, 0.2, 0.02, 0.0]);
        context_mask.extend([1u8, skill as u8]);
        skill_index.push(skill as u32);
    }
    Dataset {
        n,
        horizon: H,
        n_objects: 2,
        trajectories,
        context,
        context_mask,
        skill_index,
        demo_index: vec![0; n],
    }
}

fn embedding(seed: u32) -> Vec<f32> {
    (0..16)
        .map(|i| ((i as u32 * 7 + seed * 13) % 11) as f32 / 11.0 - 0.5)
        .collect()
}

fn training_set(n: usize) -> TrainingSet {
    training_set_of(&synthetic_dataset(n), None)
}

/// The two skills' training set on `dataset`, normalised by `normalizer` when given.
fn training_set_of(dataset: &Dataset, normalizer: Option<Normalizer>) -> TrainingSet {
    let sources = vec![
        SkillSource {
            id: "reach".into(),
            folder_hash: "a".into(),
            objects: vec!["cube".into()],
        },
        SkillSource {
            id: "hover".into(),
            folder_hash: "b".into(),
            objects: vec!["cube".into(), "target".into()],
        },
    ];
    let conditioning = vec![
        SkillConditioning {
            id: "reach".into(),
            description: embedding(1),
            utterances: vec![embedding(2)],
        },
        SkillConditioning {
            id: "hover".into(),
            description: embedding(3),
            utterances: vec![embedding(4)],
        },
    ];
    match normalizer {
        Some(n) => {
            TrainingSet::from_parts_normalized(dataset, sources, conditioning, "hash".into(), n)
        }
        None => TrainingSet::from_parts(dataset, sources, conditioning, "hash".into()),
    }
    .unwrap()
}

fn device() -> Device {
    Device::default()
}

fn manifest_for(set: &TrainingSet, config: &Config) -> CheckpointManifest {
    CheckpointManifest {
        format: checkpoint::CHECKPOINT_FORMAT,
        config: config.clone(),
        normalizer: set.normalizer.clone(),
        skills: set.skills.clone(),
        skill_set_hash: set.skill_set_hash.clone(),
        parameters: 0,
        epochs: 0,
        steps: 0,
        stop: drom_diffusion::StopReason::Epochs,
        final_train_loss: 0.0,
        final_val_loss: None,
        best_loss: 0.0,
        elapsed_s: 0.0,
        served_by: Vec::new(),
        weights_sha256: None,
    }
}

fn start() -> Waypoint {
    Waypoint([0.3, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0, -1.0])
}

fn untrained_model() -> (DiffusionModel, TrainingSet) {
    let set = training_set(4);
    let config = Config::tiny();
    let model = TemporalUnet::new(&config.model, &device());
    (
        DiffusionModel::new(model, manifest_for(&set, &config), device()),
        set,
    )
}

#[test]
fn denoiser_keeps_the_trajectory_shape() {
    let config = Config::tiny();
    let device = device();
    let model = TemporalUnet::new(&config.model, &device);
    let b = 3;
    let x = Tensor::<3>::random(
        [b, H, 8],
        burn::tensor::Distribution::Normal(0.0, 1.0),
        &device,
    );
    let cond = Conditioning {
        language: Tensor::<2>::zeros([b, 16], &device),
        objects: Tensor::<3>::zeros([b, 2, 5], &device),
        object_absent: Tensor::<2, Bool>::from_data(
            TensorData::new(vec![false, true, false, false, true, true], [b, 2]),
            &device,
        ),
    };
    let t =
        drom_diffusion::model::timestep_embedding(&[0, 5, 19], config.model.base_channels, &device);
    let out = model.forward(x, t, &cond);
    assert_eq!(out.dims(), [b, H, 8]);
    let values = out.into_data().try_to_vec::<f32>().unwrap();
    assert!(values.iter().all(|v| v.is_finite()));
    assert!(model.parameter_count() > 1000);
}

#[test]
fn alpha_bar_decreases_monotonically() {
    for schedule in [
        ScheduleKind::Exponential {
            beta_start: 1e-4,
            beta_end: 1.0,
        },
        ScheduleKind::Cosine { s: 0.008 },
    ] {
        let config = drom_diffusion::DiffusionConfig {
            steps: 100,
            schedule,
            ddim_steps: 25,
            prediction: drom_diffusion::Prediction::V,
        };
        let s = NoiseSchedule::new(&config);
        assert_eq!(s.alphas_cumprod.len(), 100);
        assert!(
            s.alphas_cumprod.windows(2).all(|w| w[1] < w[0]),
            "{:?}",
            config.schedule
        );
        assert!(s.alphas_cumprod[0] > 0.99 && *s.alphas_cumprod.last().unwrap() < 0.05);
        assert!(*s.alphas_cumprod.last().unwrap() > 0.0);
        let ts = s.ddim_timesteps(25);
        assert_eq!((ts.len(), ts[0], ts[24]), (25, 99, 0));
    }
}

/// Stops the run after `after` steps, as Ctrl-C does.
struct StopAfter {
    after: usize,
    steps: usize,
}

impl drom_diffusion::TrainObserver for StopAfter {
    fn on_step(&mut self, step: usize, _loss: f32, _learning_rate: f64) {
        self.steps = step;
    }
    fn should_stop(&self) -> bool {
        self.steps >= self.after
    }
}

#[test]
fn an_interrupted_run_stops_at_the_step_and_returns_what_it_learned() {
    let set = training_set(4);
    let mut config = Config::tiny();
    config.train.epochs = 50;
    config.train.batch_size = 1;
    let options = || TrainOptions {
        device: device(),
        time_budget: None,
        resume: None,
        init: None,
        keep: None,
        learn_only: None,
    };
    let mut observer = StopAfter { after: 6, steps: 0 };
    let outcome = train(&set, &config, options(), &mut observer).unwrap();
    assert_eq!(outcome.stop, drom_diffusion::StopReason::Interrupted);
    let last = outcome.history.last().unwrap();
    assert_eq!(last.step, 6, "it stops at the step it was asked at");
    assert!(
        outcome.history.len() < 50,
        "{} epochs",
        outcome.history.len()
    );
    assert!(
        !outcome.optimizer.is_empty(),
        "the optimiser state is there to resume from"
    );
}

#[test]
fn training_overfits_four_trajectories() {
    let set = training_set(4);
    let mut config = Config::tiny();
    // The cosine schedule: MPD's exponential one spends most steps at tiny noise, where
    // ε is hard to predict, so its loss plateaus higher (while x̂₀ is still accurate).
    config.diffusion.schedule = ScheduleKind::Cosine { s: 0.008 };
    config.train.epochs = 1500;
    config.train.learning_rate = 2e-3;
    config.train.lr_schedule = LrSchedule::Constant;
    let options = TrainOptions {
        device: device(),
        time_budget: None,
        resume: None,
        init: None,
        keep: None,
        learn_only: None,
    };
    let outcome = train(&set, &config, options, &mut Quiet).unwrap();
    let losses: Vec<f64> = outcome.history.iter().map(|r| r.train_loss).collect();
    let first: f64 = losses[..10].iter().sum::<f64>() / 10.0;
    let last: f64 = losses[losses.len() - 20..].iter().sum::<f64>() / 20.0;
    assert!(
        last * 10.0 < first,
        "loss fell only from {first:.4} to {last:.4}"
    );
    // A low loss is not enough: DDIM from pure noise must land where the data goes. With
    // v-prediction every candidate ends within 3.5 cm of the goal here; an ε-model trained
    // the same way misses by up to 17 cm (its errors grow by 1/√ᾱ at the noisy end).
    let model = DiffusionModel::new(outcome.model, manifest_for(&set, &config), device());
    let objects = [ObjectPose {
        position: [0.4, -0.1, 0.02],
        yaw_rad: 0.0,
    }];
    for candidate in model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &start(),
            n: 4,
            seed: 3,
        })
        .unwrap()
    {
        let goal = candidate.last().unwrap().0;
        let error =
            ((goal[0] - 0.4).powi(2) + (goal[1] + 0.1).powi(2) + (goal[2] - 0.07).powi(2)).sqrt();
        assert!(
            error < 0.05,
            "goal {:?} is {error:.3} m from the data's",
            &goal[..3]
        );
    }
}

#[test]
fn ddim_with_the_same_seed_gives_the_same_trajectories() {
    let (model, _) = untrained_model();
    let objects = [ObjectPose {
        position: [0.45, 0.0, 0.02],
        yaw_rad: 0.2,
    }];
    let a = model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &start(),
            n: 3,
            seed: 7,
        })
        .unwrap();
    let b = model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &start(),
            n: 3,
            seed: 7,
        })
        .unwrap();
    let c = model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &start(),
            n: 3,
            seed: 8,
        })
        .unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!((a.len(), a[0].len()), (3, H));
}

#[test]
fn temperature_scales_the_starting_noise() {
    use drom_diffusion::SampleOptions;
    let (model, _) = untrained_model();
    let objects = [ObjectPose {
        position: [0.45, 0.0, 0.02],
        yaw_rad: 0.2,
    }];
    let with = |temperature: f64| {
        let options = SampleOptions {
            ddim_steps: None,
            temperature,
        };
        model.sample_with(
            &SampleRequest {
                skill: "reach",
                embedding: &embedding(1),
                objects: &objects,
                start: &start(),
                n: 3,
                seed: 7,
            },
            &options,
        )
    };
    let plain = model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &start(),
            n: 3,
            seed: 7,
        })
        .unwrap();
    assert_eq!(with(1.0).unwrap(), plain, "temperature 1 is plain sampling");
    let cold = with(0.0).unwrap();
    assert!(
        cold.windows(2).all(|w| w[0] == w[1]),
        "no noise, one trajectory"
    );
    assert_ne!(with(0.5).unwrap(), plain);
    for bad in [-0.1, f64::NAN] {
        let error = with(bad).unwrap_err().to_string();
        assert!(error.contains("temperature"), "{error}");
    }
}

#[test]
fn inpainting_keeps_the_first_waypoint() {
    let (model, _) = untrained_model();
    let objects = [ObjectPose {
        position: [0.45, 0.0, 0.02],
        yaw_rad: 0.2,
    }];
    let start = Waypoint([0.35, -0.05, 0.42, 0.9238795, 0.0, 0.3826834, 0.0, -1.0]);
    for candidate in model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &start,
            n: 4,
            seed: 1,
        })
        .unwrap()
    {
        for (got, want) in candidate[0].0.iter().zip(start.0) {
            assert!(
                (got - want).abs() < 1e-5,
                "{:?} vs {:?}",
                candidate[0],
                start
            );
        }
    }
}

#[test]
fn a_start_of_either_quaternion_sign_gives_the_same_candidates() {
    let (model, set) = untrained_model();
    // Every synthetic start holds (1, 0, 0, 0): the sign the model learned.
    let learned = set.skills[0].start_orientation.unwrap();
    assert!((learned[0] - 1.0).abs() < 1e-6, "{learned:?}");
    let objects = [ObjectPose {
        position: [0.45, 0.0, 0.02],
        yaw_rad: 0.2,
    }];
    let start = Waypoint([0.35, -0.05, 0.42, 0.9238795, 0.0, 0.3826834, 0.0, -1.0]);
    let mut flipped = start;
    flipped.0[3..7].iter_mut().for_each(|v| *v = -*v);
    let a = model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &start,
            n: 3,
            seed: 7,
        })
        .unwrap();
    let b = model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(1),
            objects: &objects,
            start: &flipped,
            n: 3,
            seed: 7,
        })
        .unwrap();
    assert_eq!(a, b);
}

#[test]
fn sampling_rejects_bad_requests() {
    let (model, _) = untrained_model();
    let one = [ObjectPose {
        position: [0.45, 0.0, 0.02],
        yaw_rad: 0.0,
    }];
    let err = model
        .sample(&SampleRequest {
            skill: "hover",
            embedding: &embedding(1),
            objects: &one,
            start: &start(),
            n: 2,
            seed: 0,
        })
        .unwrap_err();
    assert!(err.to_string().contains("acts on 2 object(s)"), "{err}");
    let err = model
        .sample(&SampleRequest {
            skill: "fly",
            embedding: &embedding(1),
            objects: &one,
            start: &start(),
            n: 2,
            seed: 0,
        })
        .unwrap_err();
    assert!(matches!(err, DiffusionError::UnknownSkill { .. }), "{err}");
    assert!(err.to_string().contains("reach, hover"));
    let err = model
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &[0.0; 3],
            objects: &one,
            start: &start(),
            n: 2,
            seed: 0,
        })
        .unwrap_err();
    assert!(err.to_string().contains("expects 16"), "{err}");
}

#[test]
fn a_weight_average_is_sampled_and_resume_continues_the_raw_weights() {
    let set = training_set(4);
    let mut config = Config::tiny();
    config.train.epochs = 3;
    config.train.ema_decay = Some(0.9);
    let options = |resume| TrainOptions {
        device: device(),
        time_budget: None,
        resume,
        init: None,
        keep: None,
        learn_only: None,
    };
    let outcome = train(&set, &config, options(None), &mut Quiet).unwrap();
    let raw = outcome
        .training
        .clone()
        .expect("the raw weights beside the average");
    let manifest = manifest_for(&set, &config);
    let objects = [ObjectPose {
        position: [0.5, 0.1, 0.02],
        yaw_rad: 0.0,
    }];
    let samples = |model: TemporalUnet| {
        DiffusionModel::new(model, manifest.clone(), device())
            .sample(&SampleRequest {
                skill: "reach",
                embedding: &embedding(2),
                objects: &objects,
                start: &start(),
                n: 2,
                seed: 3,
            })
            .unwrap()
    };
    assert_ne!(samples(outcome.model.clone()), samples(raw.clone()));

    let dir = tempfile::tempdir().unwrap();
    let save = |model: &TemporalUnet, training: Option<&TemporalUnet>| {
        checkpoint::save(
            dir.path(),
            model,
            training,
            &outcome.optimizer,
            &outcome.history,
            &manifest,
        )
        .unwrap()
    };
    save(&outcome.model, Some(&raw));
    let (sampled, _) = checkpoint::load(dir.path(), &device()).unwrap();
    assert_eq!(samples(sampled), samples(outcome.model.clone()));
    let (state, _) = checkpoint::load_resume(dir.path(), &device()).unwrap();
    assert_eq!(samples(state.model.clone()), samples(raw.clone()));
    let average = state.average.clone().expect("the average resumes too");
    assert_eq!(samples(average), samples(outcome.model.clone()));

    config.train.epochs = 4;
    let resumed = train(&set, &config, options(Some(state)), &mut Quiet).unwrap();
    assert_eq!(resumed.history.len(), 4);
    assert!(resumed.training.is_some());

    // A later save without an average leaves no stale raw weights to resume from.
    save(&outcome.model, None);
    let (state, _) = checkpoint::load_resume(dir.path(), &device()).unwrap();
    assert!(state.average.is_none());
    assert_eq!(samples(state.model), samples(outcome.model.clone()));
}

#[test]
fn checkpoint_round_trip_gives_identical_outputs() {
    let set = training_set(4);
    let mut config = Config::tiny();
    config.train.epochs = 3;
    let options = TrainOptions {
        device: device(),
        time_budget: None,
        resume: None,
        init: None,
        keep: None,
        learn_only: None,
    };
    let outcome = train(&set, &config, options, &mut Quiet).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let manifest = manifest_for(&set, &config);
    assert!(
        outcome.training.is_none(),
        "no average, no separate weights"
    );
    checkpoint::save(
        dir.path(),
        &outcome.model,
        None,
        &outcome.optimizer,
        &outcome.history,
        &manifest,
    )
    .unwrap();
    let (loaded, loaded_manifest) = checkpoint::load(dir.path(), &device()).unwrap();
    let weights = std::fs::read(dir.path().join("model.safetensors")).unwrap();
    assert_eq!(
        loaded_manifest.weights_sha256.as_deref(),
        Some(drom_core::hash::hash_bytes(&weights).as_str())
    );
    assert_eq!(
        CheckpointManifest {
            weights_sha256: None,
            ..loaded_manifest.clone()
        },
        manifest
    );
    // One flipped byte and the weights are refused, naming the file.
    let mut damaged = weights.clone();
    let last = damaged.len() - 1;
    damaged[last] ^= 1;
    let damaged_dir = tempfile::tempdir().unwrap();
    for file in ["manifest.json", "loss.csv", "optimizer.bin"] {
        std::fs::copy(dir.path().join(file), damaged_dir.path().join(file)).unwrap();
    }
    std::fs::write(damaged_dir.path().join("model.safetensors"), &damaged).unwrap();
    let err = checkpoint::load(damaged_dir.path(), &device())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("SHA-256"),
        "{err}"
    );
    let objects = [ObjectPose {
        position: [0.5, 0.1, 0.02],
        yaw_rad: 0.0,
    }];
    let original = DiffusionModel::new(outcome.model, manifest.clone(), device());
    let reloaded = DiffusionModel::new(loaded, loaded_manifest, device());
    let a = original
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(2),
            objects: &objects,
            start: &start(),
            n: 2,
            seed: 3,
        })
        .unwrap();
    let b = reloaded
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(2),
            objects: &objects,
            start: &start(),
            n: 2,
            seed: 3,
        })
        .unwrap();
    assert_eq!(a, b);

    // Resuming continues the history where it stopped.
    let (mut state, _) = checkpoint::load_resume(dir.path(), &device()).unwrap();
    assert_eq!(state.history.len(), 3);
    state.history.iter_mut().for_each(|r| r.elapsed_s += 1000.0);
    config.train.epochs = 5;
    let options = TrainOptions {
        device: device(),
        time_budget: None,
        resume: Some(state),
        init: None,
        keep: None,
        learn_only: None,
    };
    let resumed = train(&set, &config, options, &mut Quiet).unwrap();
    let epochs: Vec<usize> = resumed.history.iter().map(|r| r.epoch).collect();
    assert_eq!(epochs, vec![0, 1, 2, 3, 4]);
    // The resumed epochs continue the earlier run's clock (here 1000 s in).
    assert!(
        resumed.history[3..].iter().all(|r| r.elapsed_s >= 1000.0),
        "{:?}",
        resumed.history
    );

    // Fine-tuning starts from the given weights with a history of its own: at a learning
    // rate too small to move a weight, it gives back exactly the checkpoint's samples.
    let (weights, _) = checkpoint::load(dir.path(), &device()).unwrap();
    config.train.epochs = 1;
    config.train.learning_rate = 1e-30;
    let options = TrainOptions {
        device: device(),
        time_budget: None,
        resume: None,
        init: Some(weights),
        keep: None,
        learn_only: None,
    };
    let tuned = train(&set, &config, options, &mut Quiet).unwrap();
    assert_eq!(tuned.history.len(), 1);
    let tuned = DiffusionModel::new(tuned.model, manifest.clone(), device());
    let c = tuned
        .sample(&SampleRequest {
            skill: "reach",
            embedding: &embedding(2),
            objects: &objects,
            start: &start(),
            n: 2,
            seed: 3,
        })
        .unwrap();
    assert_eq!(a, c);
}

/// How many taps a format-2 convolution weight `[taps·C_in, C_out]` named `name` has, if
/// it is one (the U-Net's other 2-D weights are its linear layers').
fn convolution_taps(name: &str, kernel: usize) -> Option<usize> {
    if name.ends_with("final_conv.weight") || name.ends_with(".residual.weight") {
        Some(1)
    } else if name.ends_with(".down.weight") {
        Some(3)
    } else if name.ends_with(".conv.weight") {
        Some(kernel)
    } else {
        None
    }
}

/// Rewrites a format-2 checkpoint as format 1 wrote it: burn's convolution layouts,
/// `[C_out, C_in, k]` and, for the upsampling ones, `[C_in, C_out, k]`.
fn make_format_1(dir: &std::path::Path, kernel: usize) {
    let path = dir.join("model.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let tensors = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut legacy: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (name, view) in tensors.tensors() {
        let values: Vec<f32> = view
            .data()
            .chunks(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let shape = view.shape().to_vec();
        let burn_layout = if let &[k, c_in, c_out] = shape.as_slice() {
            Some(
                Tensor::<3>::from_data(
                    TensorData::new(values.clone(), [k, c_in, c_out]),
                    &device(),
                )
                .permute([1, 2, 0]),
            )
        } else {
            convolution_taps(&name, kernel).map(|taps| {
                let (rows, c_out) = (shape[0], shape[1]);
                Tensor::<3>::from_data(
                    TensorData::new(values.clone(), [taps, rows / taps, c_out]),
                    &device(),
                )
                .permute([2, 1, 0])
            })
        };
        let (shape, values) = match burn_layout {
            Some(t) => (
                t.dims().to_vec(),
                t.into_data().try_to_vec::<f32>().unwrap(),
            ),
            None => (shape, values),
        };
        let data = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        legacy.push((name, shape, data));
    }
    let views = legacy.iter().map(|(name, shape, data)| {
        let view = safetensors::tensor::TensorView::new(
            safetensors::tensor::Dtype::F32,
            shape.clone(),
            data,
        );
        (name.clone(), view.unwrap())
    });
    std::fs::write(&path, safetensors::tensor::serialize(views, None).unwrap()).unwrap();
    let manifest_path = dir.join("manifest.json");
    let mut manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&manifest_path).unwrap()).unwrap();
    manifest["format"] = serde_json::json!(1);
    // Format-1 checkpoints predate the weights' hash.
    manifest.as_object_mut().unwrap().remove("weights_sha256");
    std::fs::write(&manifest_path, serde_json::to_vec(&manifest).unwrap()).unwrap();
}

#[test]
fn a_format_1_checkpoint_loads_as_it_was_and_says_it_cannot_be_resumed() {
    let set = training_set(4);
    let config = Config::tiny();
    device().seed(11);
    let network = TemporalUnet::new(&config.model, &device());
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(
        dir.path(),
        &network,
        None,
        &[],
        &[],
        &manifest_for(&set, &config),
    )
    .unwrap();
    make_format_1(dir.path(), config.model.kernel_size);

    let (loaded, manifest) = checkpoint::load(dir.path(), &device()).unwrap();
    assert_eq!(manifest.format, 1);
    let objects = [0.1, 0.2, 0.3, 0.0, 1.0, -0.2, 0.1, 0.0, 0.6, 0.8];
    assert_eq!(
        denoiser_outputs(&loaded, &embedding(3), objects, [false, true]),
        denoiser_outputs(&network, &embedding(3), objects, [false, true])
    );
    let err = checkpoint::load_resume(dir.path(), &device())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("--init-from"), "{err}");

    // A format this build does not know is named, with what to do.
    let manifest_path = dir.path().join("manifest.json");
    let text = std::fs::read_to_string(&manifest_path).unwrap();
    std::fs::write(
        &manifest_path,
        text.replace("\"format\":1", "\"format\":99"),
    )
    .unwrap();
    let err = checkpoint::load(dir.path(), &device())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("manifest.json") && err.contains("format 99") && err.contains("retrain"),
        "{err}"
    );
}

/// The denoiser's outputs for one skill's conditioning on fixed noisy inputs.
fn denoiser_outputs(
    model: &TemporalUnet,
    language: &[f32],
    objects: [f32; 10],
    absent: [bool; 2],
) -> Vec<f32> {
    let (b, device) = (6, device());
    let noisy: Vec<f32> = (0..b * H * 8)
        .map(|i| ((i * 37 % 101) as f32 / 101.0 - 0.5) * 2.0)
        .collect();
    let cond = Conditioning {
        language: Tensor::<2>::from_data(TensorData::new(language.repeat(b), [b, 16]), &device),
        objects: Tensor::<3>::from_data(TensorData::new(objects.repeat(b), [b, 2, 5]), &device),
        object_absent: Tensor::<2, Bool>::from_data(
            TensorData::new(absent.repeat(b), [b, 2]),
            &device,
        ),
    };
    let steps: Vec<usize> = (0..b).map(|i| i * 3).collect();
    let t = drom_diffusion::model::timestep_embedding(
        &steps,
        Config::tiny().model.base_channels,
        &device,
    );
    let x = Tensor::<3>::from_data(TensorData::new(noisy, [b, H, 8]), &device);
    model
        .forward(x, t, &cond)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap()
}

fn mean_gap(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
}

#[test]
fn a_fine_tune_holds_a_kept_skill_nearer_where_it_was() {
    let mut config = Config::tiny();
    config.train.lr_schedule = LrSchedule::Constant;
    config.train.learning_rate = 3e-3;
    config.train.epochs = 150;
    let options = |init: Option<TemporalUnet>, keep: Option<Keep>| TrainOptions {
        device: device(),
        time_budget: None,
        resume: None,
        init,
        keep,
        learn_only: None,
    };
    let before = training_set(8);
    let base = train(&before, &config, options(None, None), &mut Quiet)
        .unwrap()
        .model;
    // "hover" changes: it now ends 20 cm above "reach" instead of 5. Normalisation stays
    // the base's, as `--init-from` keeps it.
    let after = training_set_of(
        &synthetic_dataset_hovering(8, 0.20),
        Some(before.normalizer.clone()),
    );
    config.train.epochs = 60;
    config.train.learning_rate = 1e-3;
    let plain = train(
        &after,
        &config,
        options(Some(base.clone()), None),
        &mut Quiet,
    )
    .unwrap()
    .model;
    let keep = Keep {
        kept: vec![true, false],
        fresh_share: 0.5,
    };
    let kept = train(
        &after,
        &config,
        options(Some(base.clone()), Some(keep)),
        &mut Quiet,
    )
    .unwrap()
    .model;

    let object = |x: f32| [x, 0.1, 0.02, 0.3f32.sin(), 0.3f32.cos()];
    let both = |a: [f32; 5], b: [f32; 5]| -> [f32; 10] {
        let mut out = [0.0; 10];
        out[..5].copy_from_slice(&a);
        out[5..].copy_from_slice(&b);
        out
    };
    let reach = |m: &TemporalUnet| {
        denoiser_outputs(m, &embedding(2), both(object(0.5), [0.0; 5]), [false, true])
    };
    let hover = |m: &TemporalUnet| {
        denoiser_outputs(
            m,
            &embedding(4),
            both(object(0.5), object(0.6)),
            [false, false],
        )
    };
    let (reach_plain, reach_kept) = (
        mean_gap(&reach(&base), &reach(&plain)),
        mean_gap(&reach(&base), &reach(&kept)),
    );
    let (hover_plain, hover_kept) = (
        mean_gap(&hover(&base), &hover(&plain)),
        mean_gap(&hover(&base), &hover(&kept)),
    );
    // The tiny model barely tells its two skills apart, so what moves one moves both;
    // distilling the kept one still holds it nearer: 0.54 of plain fine-tuning's move run
    // alone, 0.71 among the other tests (the CPU backend's parallel sums round in a
    // different order under load, and Adam makes steps of the differences).
    assert!(
        reach_kept < 0.85 * reach_plain,
        "the kept skill's output moved {reach_kept}, with plain fine-tuning {reach_plain}"
    );
    assert!(hover_plain > 0.0 && hover_kept > 0.0);
}

#[test]
fn keeping_skills_needs_starting_weights() {
    let set = training_set(4);
    let options = TrainOptions {
        device: device(),
        time_budget: None,
        resume: None,
        init: None,
        keep: Some(Keep {
            kept: vec![true, false],
            fresh_share: 0.25,
        }),
        learn_only: None,
    };
    match train(&set, &Config::tiny(), options, &mut Quiet) {
        Err(err) => assert!(err.to_string().contains("weights"), "{err}"),
        Ok(_) => panic!("kept skills without starting weights trained"),
    }
}

#[test]
fn a_checkpoint_for_other_skills_is_refused() {
    let set = training_set(4);
    let manifest = manifest_for(&set, &Config::tiny());
    let dir = std::path::Path::new("models/diffusion/default");
    let registry = vec![
        ("reach".to_string(), "a".to_string()),
        ("stack".to_string(), "c".to_string()),
    ];
    let err = checkpoint::check_skill_set(&manifest, dir, &registry).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("not in the model: stack") && text.contains("not in the registry: hover"),
        "{text}"
    );
    assert!(text.contains("drom train"), "{text}");
    let registry = vec![
        ("reach".to_string(), "changed".to_string()),
        ("hover".to_string(), "b".to_string()),
    ];
    let diff = checkpoint::check_skill_set(&manifest, dir, &registry).unwrap();
    assert_eq!(diff.changed, vec!["reach".to_string()]);
}

#[test]
fn a_missing_checkpoint_says_how_to_make_one() {
    let dir = tempfile::tempdir().unwrap();
    let err = checkpoint::load(dir.path(), &device()).unwrap_err();
    assert!(err.to_string().contains("drom train"), "{err}");
}

#[test]
fn a_diverging_run_stops_with_an_error() {
    let set = training_set(4);
    let mut config = Config::tiny();
    config.train.epochs = 50;
    config.train.learning_rate = 1e30;
    config.train.grad_clip = None;
    let options = TrainOptions {
        device: device(),
        time_budget: None,
        resume: None,
        init: None,
        keep: None,
        learn_only: None,
    };
    match train(&set, &config, options, &mut Quiet) {
        Err(DiffusionError::NonFiniteLoss { .. }) => {}
        Err(other) => panic!("expected a non-finite loss error, got {other}"),
        Ok(_) => panic!("a learning rate of 1e30 trained without diverging"),
    }
}

#[test]
fn a_nan_in_the_data_is_refused_before_training() {
    let mut dataset = synthetic_dataset(4);
    dataset.trajectories[10] = f32::NAN;
    let set = training_set(4);
    let sources = set.skills.iter().map(|s| SkillSource {
        id: s.id.clone(),
        folder_hash: s.folder_hash.clone(),
        objects: s.objects.clone(),
    });
    let err = TrainingSet::from_parts(
        &dataset,
        sources.collect(),
        set.conditioning.clone(),
        "h".into(),
    );
    assert!(err.err().unwrap().to_string().contains("non-finite"));
}

fn line(from: [f64; 3], to: [f64; 3], n: usize, close_at: usize) -> Vec<Waypoint> {
    (0..n)
        .map(|k| {
            let s = k as f64 / (n - 1) as f64;
            let p: Vec<f64> = (0..3).map(|d| from[d] + s * (to[d] - from[d])).collect();
            Waypoint([
                p[0],
                p[1],
                p[2],
                0.0,
                0.0,
                0.0,
                1.0,
                if k < close_at { -1.0 } else { 1.0 },
            ])
        })
        .collect()
}

#[test]
fn ranking_rejects_unsafe_candidates_and_picks_the_consensus() {
    let limits = RankLimits {
        workspace: Aabb {
            min: [0.0, -0.5, 0.0],
            max: [0.8, 0.5, 0.8],
        },
        max_step_m: 0.05,
        gripper_pattern: vec![-1, 1],
    };
    let candidates = vec![
        line([0.3, 0.0, 0.4], [0.5, 0.0, 0.1], 16, 8),
        line([0.3, 0.0, 0.4], [0.9, 0.0, 0.1], 16, 8), // leaves the box
        line([0.3, 0.0, 0.4], [0.51, 0.0, 0.1], 16, 8),
        line([0.3, 0.0, 0.4], [0.5, 0.0, 0.1], 16, 16), // never closes
        line([0.3, 0.0, 0.4], [0.3, 0.0, 0.4], 16, 8)
            .into_iter()
            .enumerate()
            .map(|(i, mut w)| {
                if i == 9 {
                    w.0[1] = 0.2;
                }
                w
            })
            .collect(), // jumps
        line([0.3, 0.0, 0.4], [0.6, 0.1, 0.1], 16, 8),  // accepted outlier
    ];
    let ranked = rank(candidates, &limits);
    let reasons: Vec<Option<&Rejection>> = ranked
        .candidates
        .iter()
        .map(|c| c.rejection.as_ref())
        .collect();
    assert!(matches!(reasons[1], Some(Rejection::Workspace { .. })));
    assert!(matches!(reasons[3], Some(Rejection::Gripper { .. })));
    assert!(
        matches!(reasons[4], Some(Rejection::Jump { waypoint: 9, .. })),
        "{:?}",
        reasons[4]
    );
    assert_eq!(ranked.accepted(), 3);
    assert_eq!(ranked.sampled(), 6);
    // The two that agree are averaged; the accepted outlier is not.
    let best = ranked.best_candidate().unwrap();
    assert_eq!(best.mean_of, Some(2), "{:?}", ranked.best);
    let goal = best.waypoints.last().unwrap().0;
    assert!((goal[0] - 0.505).abs() < 1e-9, "{goal:?}");
    assert_eq!(best.waypoints[0], ranked.candidates[0].waypoints[0]);
    assert_eq!(
        drom_core::gripper_pattern(best.waypoints.iter().map(|w| w.gripper())),
        vec![-1, 1]
    );
}

#[test]
fn the_learning_rate_warms_up_then_decays_to_its_floor() {
    let train = drom_diffusion::TrainConfig::fast();
    let (warmup, floor) = match train.lr_schedule {
        LrSchedule::WarmupCosine {
            warmup_steps,
            min_factor,
        } => (warmup_steps, min_factor),
        LrSchedule::Constant => panic!("the fast schedule warms up"),
    };
    assert!(train.lr_at(0, 0.0) < train.learning_rate / 10.0);
    assert!((train.lr_at(warmup, 0.0) - train.learning_rate).abs() < 1e-12);
    assert!((train.lr_at(10 * warmup, 1.0) - train.learning_rate * floor).abs() < 1e-12);
    assert!(train.lr_at(10 * warmup, 0.5) < train.learning_rate);
    assert_eq!(drom_diffusion::TrainConfig::paper().lr_at(123, 0.7), 1e-5);
}

#[test]
fn a_config_file_with_an_unknown_key_or_bad_sizes_is_refused() {
    let mut text = serde_yaml::to_string(&Config::tiny()).unwrap();
    assert_eq!(Config::from_yaml(&text).unwrap(), Config::tiny());
    text = text.replace("kernel_size: 3", "kernel_size: 4");
    assert!(
        Config::from_yaml(&text)
            .unwrap_err()
            .to_string()
            .contains("kernel_size")
    );
    let unknown = serde_yaml::to_string(&Config::tiny())
        .unwrap()
        .replace("horizon:", "horizn:");
    assert!(Config::from_yaml(&unknown).is_err());
    let mut averaged = Config::tiny();
    averaged.train.ema_decay = Some(1.5);
    let err = Config::from_yaml(&serde_yaml::to_string(&averaged).unwrap())
        .unwrap_err()
        .to_string();
    assert!(err.contains("train.ema_decay 1.5"), "{err}");
}

fn reach_and_hover(model: &DiffusionModel) -> (Vec<Vec<Waypoint>>, Vec<Vec<Waypoint>>) {
    let cube = ObjectPose {
        position: [0.5, 0.1, 0.02],
        yaw_rad: 0.3,
    };
    let target = ObjectPose {
        position: [0.6, -0.1, 0.02],
        yaw_rad: 0.0,
    };
    (
        model
            .sample(&SampleRequest {
                skill: "reach",
                embedding: &embedding(2),
                objects: &[cube],
                start: &start(),
                n: 2,
                seed: 5,
            })
            .unwrap(),
        model
            .sample(&SampleRequest {
                skill: "hover",
                embedding: &embedding(4),
                objects: &[cube, target],
                start: &start(),
                n: 2,
                seed: 5,
            })
            .unwrap(),
    )
}

#[test]
fn served_skills_sample_exactly_as_the_network_that_knew_them() {
    let set = training_set(4);
    let config = Config::tiny();
    let manifest = manifest_for(&set, &config);
    let (base, tuned, retuned) = (
        TemporalUnet::new(&config.model, &device()),
        TemporalUnet::new(&config.model, &device()),
        TemporalUnet::new(&config.model, &device()),
    );
    let base_dir = tempfile::tempdir().unwrap();
    checkpoint::save(base_dir.path(), &base, None, &[], &[], &manifest).unwrap();
    let base_model = DiffusionModel::new(base.clone(), manifest.clone(), device());

    // A fine-tune that learned "hover" and leaves "reach" to the base network.
    let tuned_dir = tempfile::tempdir().unwrap();
    let networks = checkpoint::networks_serving(base_dir.path(), &["reach".into()]).unwrap();
    let mut tuned_manifest = manifest.clone();
    tuned_manifest.served_by = checkpoint::write_served(tuned_dir.path(), &networks).unwrap();
    checkpoint::save(tuned_dir.path(), &tuned, None, &[], &[], &tuned_manifest).unwrap();
    let composite = checkpoint::load_model(tuned_dir.path(), &device()).unwrap();
    assert_eq!(composite.networks(), 2);
    let tuned_model = DiffusionModel::new(tuned.clone(), manifest.clone(), device());
    let (reach, hover) = reach_and_hover(&composite);
    assert_eq!(reach, reach_and_hover(&base_model).0);
    assert_eq!(hover, reach_and_hover(&tuned_model).1);
    assert_ne!(hover, reach_and_hover(&base_model).1);

    // Fine-tuned again, in place, keeping both: "reach" still comes from the base network,
    // "hover" from the first fine-tune's, flat under the new checkpoint.
    let networks =
        checkpoint::networks_serving(tuned_dir.path(), &["reach".into(), "hover".into()]).unwrap();
    let mut retuned_manifest = manifest.clone();
    retuned_manifest.served_by = checkpoint::write_served(tuned_dir.path(), &networks).unwrap();
    checkpoint::save(
        tuned_dir.path(),
        &retuned,
        None,
        &[],
        &[],
        &retuned_manifest,
    )
    .unwrap();
    let composite = checkpoint::load_model(tuned_dir.path(), &device()).unwrap();
    assert_eq!(composite.networks(), 3);
    assert_eq!(
        reach_and_hover(&composite),
        (
            reach_and_hover(&base_model).0,
            reach_and_hover(&tuned_model).1
        )
    );
    let served =
        |dir: &std::path::Path| std::fs::read_dir(dir.join("served")).map_or(0, |d| d.count());
    assert_eq!(served(tuned_dir.path()), 2);
    // A run that serves every skill itself leaves no network behind.
    checkpoint::save(tuned_dir.path(), &retuned, None, &[], &[], &manifest).unwrap();
    assert_eq!(served(tuned_dir.path()), 0);
}

#[test]
fn a_served_skill_its_network_does_not_know_is_refused() {
    let set = training_set(4);
    let config = Config::tiny();
    let mut manifest = manifest_for(&set, &config);
    let network = TemporalUnet::new(&config.model, &device());
    let dir = tempfile::tempdir().unwrap();
    let err = checkpoint::networks_serving(dir.path(), &["reach".into()]).unwrap_err();
    assert!(err.to_string().contains("drom train"), "{err}");
    checkpoint::save(dir.path(), &network, None, &[], &[], &manifest).unwrap();
    let err = checkpoint::networks_serving(dir.path(), &["stack".into()]).unwrap_err();
    assert!(err.to_string().contains("`stack`"), "{err}");

    let networks = checkpoint::networks_serving(dir.path(), &["reach".into()]).unwrap();
    manifest.served_by = checkpoint::write_served(dir.path(), &networks).unwrap();
    manifest.served_by[0].skills = vec!["stack".into()];
    checkpoint::save(dir.path(), &network, None, &[], &[], &manifest).unwrap();
    let err = match checkpoint::load_model(dir.path(), &device()) {
        Err(err) => err.to_string(),
        Ok(_) => panic!("a network serving a skill it was not trained on loaded"),
    };
    assert!(err.contains("`stack`") && err.contains("served/"), "{err}");
}

#[test]
fn learning_only_some_skills_needs_one_of_them_with_data() {
    let set = training_set(4);
    let mut config = Config::tiny();
    config.train.epochs = 1;
    for (only, expected) in [
        (vec![true], "names 1 skills"),
        (vec![false, false], "no training data"),
    ] {
        let options = TrainOptions {
            device: device(),
            time_budget: None,
            resume: None,
            init: None,
            keep: None,
            learn_only: Some(only),
        };
        match train(&set, &config, options, &mut Quiet) {
            Err(err) => assert!(err.to_string().contains(expected), "{err}"),
            Ok(_) => panic!("trained with learn_only naming no usable skill"),
        }
    }
}
