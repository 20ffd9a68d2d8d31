//! Checkpoints: round trip, errors naming the tensor, exact resume, loss CSV.

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use haptic_policy::checkpoint::{CONFIG_FILE, WEIGHTS_FILE, read_meta};
use haptic_policy::*;

use crate::common::{flat, random_batch, random_obs, tiny_cfg};
use crate::distill::tempdir;

#[test]
fn save_and_load_give_the_same_policy() {
    let cfg = tiny_cfg(PolicyKind::Teacher, ObsMode::Images);
    let (model, params) = FlowModel::init(&cfg, 4).unwrap();
    let mut trainer = Trainer::new(model, params, TrainConfig::default()).unwrap();
    let batch = random_batch(&cfg, 3, 1);
    for _ in 0..3 {
        trainer.train_step(&batch, Some(&[1.0, 0.5, 2.0])).unwrap();
    }
    let tmp = tempdir("roundtrip");
    let dir = tmp.path();
    save_model(dir, trainer.model(), trainer.params(), None).unwrap();
    assert!(dir.join(WEIGHTS_FILE).exists() && dir.join(CONFIG_FILE).exists());
    let meta = read_meta(dir).unwrap();
    assert_eq!(meta.model, cfg);
    assert_eq!(meta.num_params, trainer.params().num_params());
    let mut a = FlowPolicy::new(trainer.model().clone(), trainer.params().clone(), 3);
    let mut b = FlowPolicy::from_checkpoint(dir, 3).unwrap();
    let obs = random_obs(&cfg, &mut SeededRng::new(2), 0);
    assert_eq!(a.act(&obs).unwrap(), b.act(&obs).unwrap());
}

#[test]
fn wrong_shape_missing_or_unknown_tensor_is_an_error_naming_it() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (model, params) = FlowModel::init(&cfg, 4).unwrap();
    let tmp = tempdir("bad-tensors");
    let dir = tmp.path();
    save_model(dir, &model, &params, None).unwrap();
    // these files are rewritten tensor by tensor below: without the digest (as
    // checkpoints saved before it was recorded) the loader's own checks are reached
    drop_digest(dir);
    let path = dir.join(WEIGHTS_FILE);
    let good: HashMap<String, Tensor> =
        candle_core::safetensors::load(&path, &Device::Cpu).unwrap();

    // wrong shape
    let mut m = good.clone();
    m.insert(
        "context.fc2.weight".into(),
        Tensor::zeros((3, 3), candle_core::DType::F32, &Device::Cpu).unwrap(),
    );
    candle_core::safetensors::save(&m, &path).unwrap();
    let err = load_model(dir).unwrap_err();
    assert!(matches!(err, PolicyError::ShapeMismatch { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("`context.fc2.weight`") && msg.contains("[3, 3]"),
        "{msg}"
    );

    // missing
    let mut m = good.clone();
    m.remove("velocity.blocks.1.fc1.bias");
    candle_core::safetensors::save(&m, &path).unwrap();
    let msg = load_model(dir).unwrap_err().to_string();
    assert!(
        msg.contains("missing tensor `velocity.blocks.1.fc1.bias`"),
        "{msg}"
    );
    assert!(
        msg.contains(WEIGHTS_FILE),
        "the error names the file: {msg}"
    );

    // unknown (e.g. a teacher's weights under a baseline's config)
    let mut m = good.clone();
    m.insert(
        "tactile_encoder.fuse.bias".into(),
        Tensor::zeros(128, candle_core::DType::F32, &Device::Cpu).unwrap(),
    );
    candle_core::safetensors::save(&m, &path).unwrap();
    let msg = load_model(dir).unwrap_err().to_string();
    assert!(
        msg.contains("unexpected tensor `tactile_encoder.fuse.bias`"),
        "{msg}"
    );

    // a bad config key is named too
    candle_core::safetensors::save(&good, &path).unwrap();
    let json = std::fs::read_to_string(dir.join(CONFIG_FILE)).unwrap();
    std::fs::write(
        dir.join(CONFIG_FILE),
        json.replace("\"chunk_len\": 4", "\"chunk_len\": 0"),
    )
    .unwrap();
    let msg = load_model(dir).unwrap_err().to_string();
    assert!(msg.contains("model.chunk_len"), "{msg}");
}

#[test]
fn resume_continues_exactly_and_the_csv_drops_rows_after_the_checkpoint() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let batches: Vec<Batch> = (0..6).map(|i| random_batch(&cfg, 4, 100 + i)).collect();
    let scores = RewardScores {
        chunk: vec![0.0, -1.0, -2.0, 0.5],
        episode: vec![1.0, 0.0, -3.0, 2.0],
        group: vec![0; 4],
    };
    let make = || {
        let (m, p) = FlowModel::init(&cfg, 8).unwrap();
        let theta0 = p.snapshot().unwrap();
        let tc = TrainConfig {
            seed: 5,
            rwfm: RwfmConfig {
                warmup_steps: 4,
                ..RwfmConfig::default()
            },
            ..TrainConfig::default()
        };
        let mut t = Trainer::new(m, p, tc).unwrap();
        t.set_anchor(Some(theta0)).unwrap();
        t
    };
    // six steps straight
    let mut straight = make();
    let mut losses = Vec::new();
    for b in &batches {
        losses.push(straight.rwfm_step(b, &scores).unwrap().0.loss_total);
    }
    // three, save, resume, three
    let tmp = tempdir("resume");
    let dir = tmp.path();
    let csv = dir.join("loss.csv");
    let mut first = make();
    let mut log = LossCsv::create(&csv).unwrap();
    for b in &batches[..3] {
        let (s, _) = first.rwfm_step(b, &scores).unwrap();
        log.write(&s, None).unwrap();
    }
    first.save(dir).unwrap();
    // the crashed run wrote one more row past its checkpoint
    let (s, _) = first.rwfm_step(&batches[3], &scores).unwrap();
    log.write(&s, Some(0.5)).unwrap();
    drop(log);
    let meta = read_meta(dir).unwrap();
    assert_eq!(
        meta.train.as_ref().map(|t| t.step),
        Some(3),
        "step count in model.json"
    );

    let mut resumed = Trainer::resume(dir).unwrap();
    assert_eq!(resumed.step(), 3);
    assert!(resumed.anchor().is_some());
    let mut log = LossCsv::resume(&csv, resumed.step()).unwrap();
    for (i, b) in batches[3..].iter().enumerate() {
        let (s, _) = resumed.rwfm_step(b, &scores).unwrap();
        assert_eq!(s.loss_total, losses[3 + i], "step {}", s.step);
        log.write(&s, None).unwrap();
    }
    assert_eq!(
        flat(resumed.params()),
        flat(straight.params()),
        "bit-exact resume"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let steps: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(steps, vec!["1", "2", "3", "4", "5", "6"]);
    assert!(text.starts_with("step,loss_total,"));
}

/// Removes `weights_sha256` from a checkpoint's config.
fn drop_digest(dir: &std::path::Path) {
    let path = dir.join(CONFIG_FILE);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert!(
        v.as_object_mut()
            .unwrap()
            .remove("weights_sha256")
            .is_some()
    );
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn a_truncated_or_edited_weights_file_is_refused_by_its_digest() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (model, params) = FlowModel::init(&cfg, 4).unwrap();
    let tmp = tempdir("digest");
    let dir = tmp.path();
    save_model(dir, &model, &params, None).unwrap();
    let path = dir.join(WEIGHTS_FILE);
    let good = std::fs::read(&path).unwrap();
    let meta = read_meta(dir).unwrap();
    let sha = meta.weights_sha256.clone().unwrap();
    assert_eq!(sha, haptic_common::digest::sha256(&good));
    assert!(load_model(dir).is_ok());

    // truncated (a copy cut short): refused by name, before any tensor is read
    std::fs::write(&path, &good[..good.len() / 2]).unwrap();
    let msg = load_model(dir).unwrap_err().to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("truncated or changed"),
        "{msg}"
    );
    assert!(msg.contains(&sha), "{msg}");
    // one weight's byte changed: still a valid safetensors file, refused all the same
    let mut edited = good.clone();
    let last = edited.len() - 1;
    edited[last] ^= 0x40;
    std::fs::write(&path, &edited).unwrap();
    assert!(candle_core::safetensors::load(&path, &Device::Cpu).is_ok());
    let msg = FlowPolicy::from_checkpoint(dir, 0)
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("truncated or changed"), "{msg}");
    // the same file under a config without a digest (an older checkpoint) loads
    drop_digest(dir);
    assert!(load_model(dir).is_ok());
    // and the saved bytes load again once restored
    std::fs::write(&path, &good).unwrap();
    assert!(load_model(dir).is_ok());
}

#[test]
fn a_version_1_checkpoint_is_refused_with_the_reason() {
    let cfg = tiny_cfg(PolicyKind::Baseline, ObsMode::State);
    let (model, params) = FlowModel::init(&cfg, 4).unwrap();
    let tmp = tempdir("format-v1");
    let dir = tmp.path();
    save_model(dir, &model, &params, None).unwrap();
    // what a version-1 model.json held: its format and the flattened MLP's keys
    let path = dir.join(CONFIG_FILE);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v["format"] = "haptic-policy/1".into();
    v["model"].as_object_mut().unwrap().remove("heads");
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    let msg = load_model(dir).unwrap_err().to_string();
    assert!(
        msg.contains("haptic-policy/1") && msg.contains("retrain") && msg.contains(CONFIG_FILE),
        "{msg}"
    );
}
