//! Fuzzing of checkpoints as `--policy` and `train --resume` load them: `NAME.json` (or
//! `model.json`) and `NAME.safetensors`. Small models saved by the crate's own
//! [`save_model`] are the seeds. The JSON is mutated in its tree (sizes replaced by
//! huge, zero or negative ones, keys dropped, repeated or renamed, wrong types) and its
//! text; the safetensors file in its header (the JSON of names, dtypes, shapes and data
//! offsets, and the 8-byte length before it) and in its bytes. The weights' recorded
//! digest is dropped from the config, as an older checkpoint has none, so that the
//! mutated weights reach the safetensors reader. Loading must give a model or an error
//! with a message, within the time limit and without one giant allocation.
//! `scripts/fuzz` runs these long; `docs/guide/fuzzing.md` says what each feeds.

#[path = "../../../common/tests/fuzz_support/mod.rs"]
mod fuzz_support;

use std::path::{Path, PathBuf};

use fuzz_support::{
    ByteEdit, Input, MAX_ALLOC, Scratch, TreeEdit, Verdict, apply_bytes, byte_edits, mutate_json,
    run, survives, text_edits, tree_edits,
};
use haptic_policy::checkpoint::{CheckpointPaths, read_meta};
use haptic_policy::*;
use proptest::prelude::*;

use crate::common::tiny_cfg;

/// A seed checkpoint: its files' bytes (config without the weights digest).
#[derive(Debug, Clone)]
struct Seed {
    /// `true`: named `NAME.safetensors`; `false`: a folder.
    by_file: bool,
    json: serde_json::Value,
    weights: Vec<u8>,
}

/// Two small checkpoints: a state-mode baseline as a folder, an image-mode teacher as
/// `NAME.safetensors` + `NAME.json`.
fn seeds(dir: &Path) -> Vec<Seed> {
    [
        (PolicyKind::Baseline, ObsMode::State, false),
        (PolicyKind::Teacher, ObsMode::Images, true),
    ]
    .into_iter()
    .enumerate()
    .map(|(k, (kind, mode, by_file))| {
        let (model, params) = FlowModel::init(&tiny_cfg(kind, mode), 3).unwrap();
        let path = checkpoint_path(&dir.join(format!("seed{k}")), by_file);
        save_model(&path, &model, &params, None).unwrap();
        let paths = CheckpointPaths::of(&path);
        let mut json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&paths.config).unwrap()).unwrap();
        if let Some(m) = json.as_object_mut() {
            m.remove("weights_sha256");
        }
        Seed {
            by_file,
            json,
            weights: std::fs::read(&paths.weights).unwrap(),
        }
    })
    .collect()
}

fn checkpoint_path(dir: &Path, by_file: bool) -> PathBuf {
    if by_file {
        dir.join("policy.safetensors")
    } else {
        dir.to_path_buf()
    }
}

/// Writes a checkpoint's two files into `dir` and loads it every way `haptic-twin`
/// does: its config alone, the model, a policy. The verdict is the policy's.
fn load(
    dir: &Path,
    by_file: bool,
    json: &[u8],
    weights: &[u8],
) -> Result<Verdict, proptest::test_runner::TestCaseError> {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    let path = checkpoint_path(dir, by_file);
    let paths = CheckpointPaths::of(&path);
    std::fs::write(&paths.config, json).unwrap();
    std::fs::write(&paths.weights, weights).unwrap();
    survives(MAX_ALLOC, move || {
        let clean = |e: PolicyError| {
            let m = e.to_string();
            assert!(!m.trim().is_empty(), "an empty message: {e:?}");
            m
        };
        let _ = read_meta(&path).map_err(clean);
        let _ = load_model(&path).map_err(clean);
        FlowPolicy::from_checkpoint(&path, 1)
            .map(drop)
            .map_err(clean)
    })
}

#[test]
fn fuzz_checkpoint_json() {
    let scratch = Scratch::new("policy-json");
    let seeds = seeds(scratch.path());
    let n = seeds.len();
    let s2 = seeds.clone();
    let case = (0..n, tree_edits(3), text_edits(2))
        .prop_map(move |(k, tree, text)| (k, mutate_json(&s2[k].json, &tree, &text, 256 << 10)));
    let dir = scratch.path().join("case");
    run("policy/checkpoint_json", 150, case, |(k, json)| {
        load(&dir, seeds[k].by_file, &json.0, &seeds[k].weights)
    });
}

/// The header of a safetensors file: its 8-byte length, its JSON, the data after it.
fn split_safetensors(file: &[u8]) -> (serde_json::Value, Vec<u8>) {
    let n = u64::from_le_bytes(file[..8].try_into().unwrap()) as usize;
    let header = serde_json::from_slice(&file[8..8 + n]).unwrap();
    (header, file[8 + n..].to_vec())
}

/// A safetensors file mutated in its header's JSON, its length field and its bytes.
#[derive(Debug, Clone)]
struct WeightsEdit {
    header: Vec<TreeEdit>,
    /// Replace the header length by this one (`None`: the true length).
    length: Option<u64>,
    bytes: Option<Vec<ByteEdit>>,
}

fn weights_edit() -> impl Strategy<Value = WeightsEdit> {
    let length = prop_oneof![
        Just(u64::MAX),
        Just(1u64 << 32),
        Just(100_000_000),
        Just(0),
        Just(1),
        0u64..100_000
    ];
    (
        tree_edits(3),
        prop::option::weighted(0.2, length),
        prop::option::weighted(0.5, byte_edits(4)),
    )
        .prop_map(|(header, length, bytes)| WeightsEdit {
            header,
            length,
            bytes,
        })
}

fn mutate_weights(file: &[u8], e: &WeightsEdit) -> Input {
    let (mut header, data) = split_safetensors(file);
    fuzz_support::apply_tree(&mut header, &e.header);
    let h = serde_json::to_vec(&header).unwrap();
    let mut out = e.length.unwrap_or(h.len() as u64).to_le_bytes().to_vec();
    out.extend(h);
    out.extend(data);
    if let Some(b) = &e.bytes {
        apply_bytes(
            &mut out,
            b,
            &[&[0xff; 8], b"\"F64\"", b"\"I64\"", b"[]"],
            4 << 20,
        );
    }
    Input(out)
}

#[test]
fn fuzz_checkpoint_safetensors() {
    let scratch = Scratch::new("policy-weights");
    let seeds = seeds(scratch.path());
    let dir = scratch.path().join("case");
    run(
        "policy/checkpoint_safetensors",
        150,
        (0..seeds.len(), weights_edit()),
        |(k, e)| {
            let s = &seeds[k];
            let json = serde_json::to_vec_pretty(&s.json).unwrap();
            load(&dir, s.by_file, &json, &mutate_weights(&s.weights, &e).0)
        },
    );
}

#[test]
fn the_seed_checkpoints_load() {
    let scratch = Scratch::new("policy-seeds");
    for (k, s) in seeds(scratch.path()).into_iter().enumerate() {
        let json = serde_json::to_vec_pretty(&s.json).unwrap();
        let dir = scratch.path().join(format!("load{k}"));
        assert_eq!(
            load(&dir, s.by_file, &json, &s.weights).unwrap(),
            Verdict::Accepted
        );
    }
}

// ---- regression tests: each failure the fuzzing found, as its smallest input -------------

/// `fuzz_checkpoint_json`: a `task_dim` of 2^63 - 1 overflowed the context width
/// `obs_dim + task_dim + arms · proj_dim` (a panic in debug builds); every size of a
/// config is now at most 2^16 and the error names the key.
#[test]
fn regression_a_huge_size_in_the_config_is_refused_by_name() {
    let scratch = Scratch::new("policy-huge-size");
    let s = seeds(scratch.path()).remove(0);
    for key in ["task_dim", "arms", "hidden_dim", "chunk_len", "blocks"] {
        let mut json = s.json.clone();
        json["model"][key] = serde_json::json!(i64::MAX);
        let path = scratch.path().join(key);
        std::fs::create_dir_all(&path).unwrap();
        std::fs::write(path.join("model.json"), serde_json::to_vec(&json).unwrap()).unwrap();
        std::fs::write(path.join("model.safetensors"), &s.weights).unwrap();
        let e = fuzz_support::guard(MAX_ALLOC, move || load_model(&path).map(drop))
            .unwrap()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("model.{key}")) && e.contains("at most 65536"),
            "{e}"
        );
    }
}

/// Found with the bound above, by reading: sizes under it still asked for gigabytes
/// of freshly drawn weights before the weights file was read (a hidden width of
/// 60 000 is 3.6 G values per block); the model may now take at most twice the
/// weights the file holds, plus 4 M.
#[test]
fn regression_a_config_asking_for_more_weights_than_the_file_holds_is_refused() {
    let scratch = Scratch::new("policy-budget");
    let s = seeds(scratch.path()).remove(0);
    let mut json = s.json.clone();
    json["model"]["hidden_dim"] = serde_json::json!(60_000);
    let path = scratch.path().join("big");
    std::fs::create_dir_all(&path).unwrap();
    std::fs::write(path.join("model.json"), serde_json::to_vec(&json).unwrap()).unwrap();
    std::fs::write(path.join("model.safetensors"), &s.weights).unwrap();
    let e = fuzz_support::guard(MAX_ALLOC, move || load_model(&path).map(drop))
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("more weights than its weights file holds"),
        "{e}"
    );
}
