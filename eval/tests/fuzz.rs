//! Fuzzing of what `haptic-twin eval` reads from its command line and the files it
//! names: `--policy SPEC` (`expert`, a checkpoint folder or `NAME.safetensors`, behind
//! an optional `LABEL=`), `--sensor FILE` (a table of changes to the shipped tactile
//! sensor) and `--perturb` (a ranges file or `NAME=MIN..MAX,…`). The specs start from valid ones, naming a small checkpoint saved by
//! `haptic-policy`'s own `save_model`, and are mutated in their text (separators and
//! fragments inserted, parts cut, bytes flipped, invalid UTF-8 replaced); the sensor
//! tables are keys of the shipped table, mutated in their TOML tree and their text.
//! Each must give a spec or sensor, or an error with a message, within the time limit.
//! `scripts/fuzz` runs these long; `docs/guide/fuzzing.md` says what each feeds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../../common/tests/fuzz_support/mod.rs"]
mod fuzz_support;

use fuzz_support::{
    Input, MAX_ALLOC, Scratch, Verdict, apply_text, lossy, mutate_toml, run, survives, text_edits,
    tree_edits,
};
use haptic_eval::perturb::Param;
use haptic_eval::{Driver, Perturbation, PolicySpec, Sensor};
use haptic_policy::{FlowModel, ModelConfig, ObsMode, PolicyKind, save_model};
use haptic_sim::tactile::SENSOR_TABLE;
use proptest::prelude::*;

/// A small state-mode baseline saved as a folder and as `policy.safetensors`.
fn checkpoints(dir: &std::path::Path) -> (String, String) {
    let mut cfg = ModelConfig::so101(PolicyKind::Baseline, ObsMode::State);
    cfg.chunk_len = 4;
    cfg.hidden_dim = 16;
    cfg.blocks = 1;
    cfg.ctx_dim = 16;
    cfg.obs_dim = 8;
    cfg.task_dim = 4;
    cfg.time_dim = 8;
    let (model, params) = FlowModel::init(&cfg, 1).unwrap();
    let folder = dir.join("ckpt");
    let file = dir.join("policy.safetensors");
    save_model(&folder, &model, &params, None).unwrap();
    save_model(&file, &model, &params, None).unwrap();
    (folder.display().to_string(), file.display().to_string())
}

#[test]
fn fuzz_policy_spec() {
    let scratch = Scratch::new("eval-spec");
    let (folder, file) = checkpoints(scratch.path());
    let seeds: Vec<String> = vec![
        "expert".into(),
        "scripted=expert".into(),
        folder.clone(),
        format!("teacher={folder}"),
        file.clone(),
        format!(" student = {file} "),
        "ws://127.0.0.1:8000".into(),
        "a=b=c".into(),
        format!("{folder}/"),
        format!("{folder}/model.safetensors"),
    ];
    let n = seeds.len();
    let case = (0..n, text_edits(4))
        .prop_map(move |(k, edits)| Input(apply_text(seeds[k].as_bytes(), &edits, 4096)));
    run("eval/policy_spec", 400, case, |text| {
        survives(MAX_ALLOC, move || {
            let spec = PolicySpec::parse(&lossy(&text.0))?;
            assert!(!spec.label.is_empty(), "an empty label");
            if let Driver::Policy(p) = &spec.driver {
                // a checkpoint spec's maker builds its policy
                p.make(0)?;
            }
            Ok::<_, haptic_eval::EvalError>(())
        })
    });
}

/// Tables of changes: a few of the shipped table's lines (keys with their values).
fn change_table() -> impl Strategy<Value = String> {
    let keys: Vec<String> = SENSOR_TABLE
        .lines()
        .filter(|l| l.contains('=') && !l.trim_start().starts_with('#'))
        .map(|l| l.split('#').next().unwrap_or("").trim().to_string())
        .collect();
    prop::collection::vec(prop::sample::select(keys), 0..4).prop_map(|l| l.join("\n"))
}

#[test]
fn fuzz_sensor_file() {
    let scratch = Scratch::new("eval-sensor");
    let path = scratch.path().join("sensor.toml");
    let case = (change_table(), tree_edits(2), text_edits(3))
        .prop_map(|(seed, tree, text)| mutate_toml(&seed, &tree, &text, 16 << 10));
    run("eval/sensor_file", 300, case, |text| {
        std::fs::write(&path, &text.0).unwrap();
        let p = path.clone();
        survives(MAX_ALLOC, move || {
            let s = Sensor::from_file(&p)?;
            assert!(s.describe().contains("sensor.toml"));
            Ok::<_, haptic_eval::EvalError>(())
        })
    });
}

/// A perturbation file (`NAME = [MIN, MAX]` or `NAME = V` per parameter) and the
/// command line's shorthand (`NAME=MIN..MAX,…`) of a few parameters.
fn perturbation() -> impl Strategy<Value = (String, String)> {
    let item = (
        prop::sample::select(Param::ALL.to_vec()),
        0.5f64..1.5,
        0.0f64..0.5,
        any::<bool>(),
    );
    prop::collection::vec(item, 0..4).prop_map(|items| {
        let (mut toml, mut cli) = (vec![], vec![]);
        for (p, lo, w, single) in items {
            let n = p.name();
            if single {
                toml.push(format!("{n} = {lo}"));
                cli.push(format!("{n}={lo}"));
            } else {
                toml.push(format!("{n} = [{lo}, {}]", lo + w));
                cli.push(format!("{n}={lo}..{}", lo + w));
            }
        }
        (toml.join("\n"), cli.join(","))
    })
}

#[test]
fn fuzz_perturbation() {
    let case = (perturbation(), tree_edits(2), text_edits(3), any::<bool>()).prop_map(
        |((toml, cli), tree, text, as_file)| {
            if as_file {
                (true, mutate_toml(&toml, &tree, &text, 16 << 10))
            } else {
                (false, Input(apply_text(cli.as_bytes(), &text, 4096)))
            }
        },
    );
    run("eval/perturbation", 400, case, |(as_file, text)| {
        survives(MAX_ALLOC, move || {
            let t = lossy(&text.0);
            if as_file {
                Perturbation::from_toml(&t).map(drop)
            } else {
                Perturbation::parse(&t).map(drop)
            }
        })
    });
}

#[test]
fn the_seed_specs_are_read() {
    let scratch = Scratch::new("eval-seeds");
    let (folder, file) = checkpoints(scratch.path());
    for spec in ["expert".to_string(), format!("t={folder}"), file] {
        assert_eq!(
            survives(MAX_ALLOC, move || PolicySpec::parse(&spec).map(drop)).unwrap(),
            Verdict::Accepted
        );
    }
}

// ---- regression tests: each failure the fuzzing found, as its smallest input -------------

/// `fuzz_perturbation` (seed 390005): a ranges file `strength = ` (a key without its
/// value) was refused with an empty message: toml's `message()` is empty for that
/// error, and the whole error (which quotes the line) is given instead.
#[test]
fn regression_a_key_without_a_value_is_refused_with_a_message() {
    let e = Perturbation::from_toml("strength = ")
        .unwrap_err()
        .to_string();
    assert!(!e.trim().is_empty() && e.contains("strength"), "{e}");
}
