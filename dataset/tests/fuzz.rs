//! Fuzzing of what a dataset folder feeds the readers: `meta/info.json`, the parquet
//! tables (`meta/tasks.parquet`, the episodes table, an episode's data file), a shard's
//! plan (`meta/haptic_twin.json`, read by `dataset merge`) and the `--shard I/N` text.
//! A three-episode dataset written by the crate's own writer is the seed: its JSON is
//! mutated in its tree and its text, its parquet files in their bytes (anywhere, or in
//! the footer that the parquet reader trusts) and in their arrow columns (dropped,
//! retyped, reshaped, given hostile values, rows dropped or repeated) and written back
//! as valid parquet. Each input goes through what `haptic-twin` does with a dataset:
//! open it, read every episode, read the reward stage's input and merge it as a shard.
//! Every step must answer `Ok` or an error with a message, within the time limit and
//! without one giant allocation. `scripts/fuzz` runs these long;
//! `docs/guide/fuzzing.md` says what each feeds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../../common/tests/fuzz_support/mod.rs"]
mod fuzz_support;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Float64Array, Int64Array, UInt32Array};
use arrow::datatypes::DataType;
use fuzz_support::{
    ByteEdit, MAX_ALLOC, Scratch, Verdict, apply_bytes, byte_edits, guard, mutate_json, run,
    text_edits, tree_edits,
};
use haptic_common::Image;
use haptic_dataset::encode::{EpisodeOrigin, STATE, encode_episode, features};
use haptic_dataset::plan::{GenerateSpec, PLAN_FILE, PlanFile, ScenarioCounts, parse_shard};
use haptic_dataset::record::{EpisodeRecord, FrameRecord, Outcome};
use haptic_dataset::writer::{EPISODES_FILE, batch, write_parquet};
use haptic_dataset::{Dataset, DatasetError, DatasetWriter, merge};
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::TestCaseError;

const INFO: &str = "meta/info.json";
const TASKS: &str = "meta/tasks.parquet";
const DATA: &str = "data/chunk-000/file-000.parquet";
/// The tables the mutations pick from.
const TABLES: [&str; 3] = [TASKS, EPISODES_FILE, DATA];

// ---- the seed dataset --------------------------------------------------------------------

fn frame(t: usize) -> FrameRecord {
    let x = t as f32;
    let mut tactile = [[[0.0; 10]; 10]; 2];
    tactile[1][4][5] = 0.5 + x;
    FrameRecord {
        timestamp: t as f64 / 30.0,
        state: std::array::from_fn(|j| x + j as f32),
        action: std::array::from_fn(|j| x - j as f32),
        tactile,
        tactile_load: tactile,
        tactile_120hz: [tactile; 4],
        pad_force: [x, 2.0 * x],
        slip_speed: [0.0; 2],
        object_pose: [0.1, 0.0, 0.02, 1.0, 0.0, 0.0, 0.0],
        environment_state: std::array::from_fn(|k| k as f32 / 10.0),
        damage: 0.0,
        images: vec![Image {
            width: 4,
            height: 3,
            rgb: (0..36).map(|p| (p * 7 + t) as u8).collect(),
        }],
        body_poses: vec![],
    }
}

/// The plan of the seed dataset: jar, two clean episodes and one faulty.
fn spec() -> GenerateSpec {
    GenerateSpec {
        scenarios: vec![ScenarioCounts {
            scenario: "jar".into(),
            success: 2,
            faulty: 1,
        }],
        seed: 5,
        cameras: vec!["top".into()],
        width: 4,
        height: 3,
        shard: None,
        exec_noise_deg: 0.0,
        grip_excursions: false,
    }
}

/// Writes the seed dataset at `root`: three episodes of 2, 3 and 4 frames, two task
/// strings, one camera, and the plan a `generate` run would have left.
fn write_seed(root: &Path) {
    let spec = spec();
    let plan = PlanFile {
        generator: "haptic-twin fuzz".into(),
        spec: spec.clone(),
        episodes: spec.full_plan(),
    };
    std::fs::create_dir_all(root.join("meta")).unwrap();
    std::fs::write(
        root.join(PLAN_FILE),
        serde_json::to_vec_pretty(&plan).unwrap(),
    )
    .unwrap();
    let cams = vec!["top".to_string()];
    let mut w = DatasetWriter::create(root, 30, features(&cams, 4, 3), None).unwrap();
    for (k, p) in plan.episodes.iter().enumerate() {
        let rec = EpisodeRecord {
            fps: 30.0,
            cameras: cams.clone(),
            frames: (0..k + 2).map(frame).collect(),
            ..Default::default()
        };
        let outcome = Outcome {
            scenario: "jar".into(),
            seed: p.seed,
            success: p.fault == "none",
            drop: false,
            slip: false,
            damage: p.fault != "none",
            reason: "placed intact".into(),
            peak_force_n: 3.5,
            steps: k + 2,
            damage_trace: vec![],
            qpos_hash: 0xfeed,
        };
        let task = if k == 1 { "Open it" } else { "Pick a jar" };
        let origin = EpisodeOrigin {
            scenario: "jar".into(),
            seed: p.seed,
            fault: p.fault.clone(),
        };
        w.commit(encode_episode(&rec, &outcome, task, origin).unwrap())
            .unwrap();
    }
}

/// A seed dataset of this test's own, and its files' bytes to restore after each input.
struct Seed {
    dir: Scratch,
    files: Vec<(PathBuf, Vec<u8>)>,
}

impl Seed {
    fn new(what: &str) -> Self {
        let dir = Scratch::new(what);
        write_seed(&dir.path().join("ds"));
        let mut files = vec![];
        collect(&dir.path().join("ds"), &mut files);
        Seed { dir, files }
    }

    fn root(&self) -> PathBuf {
        self.dir.path().join("ds")
    }

    fn bytes(&self, rel: &str) -> Vec<u8> {
        let p = self.root().join(rel);
        self.files
            .iter()
            .find(|(f, _)| *f == p)
            .map(|(_, b)| b.clone())
            .unwrap_or_else(|| panic!("no {rel} in the seed"))
    }

    /// Puts every file back as written.
    fn restore(&self) {
        for (p, b) in &self.files {
            std::fs::write(p, b).unwrap();
        }
    }

    /// Runs `steps` on the seed with `rel` replaced by `bytes`.
    fn check_with(&self, rel: &str, bytes: Vec<u8>) -> Result<Verdict, TestCaseError> {
        self.restore();
        std::fs::write(self.root().join(rel), &bytes).unwrap();
        let root = self.root();
        let out = self.dir.path().join("merged");
        let r = guard(MAX_ALLOC, move || steps(&root, &out));
        self.restore();
        let r = r?;
        fuzz_support::verdict(&r)
    }
}

fn collect(dir: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            collect(&p, out);
        } else {
            let b = std::fs::read(&p).unwrap();
            out.push((p, b));
        }
    }
}

/// What the command line does with a dataset: open it, read every episode whole and
/// by column, read the reward stage's input, merge it as a shard into `out`. Each
/// error must carry a message; the verdict is the first refusal.
fn steps(root: &Path, out: &Path) -> Result<(), String> {
    let clean = |e: DatasetError| {
        let m = e.to_string();
        assert!(!m.trim().is_empty(), "an empty message: {e:?}");
        m
    };
    let _ = std::fs::remove_dir_all(out);
    let merged = merge::merge(&[root], out).map_err(clean);
    let _ = std::fs::remove_dir_all(out);
    let ds = Dataset::open(root).map_err(clean)?;
    for i in 0..ds.episodes().len() {
        ds.episode(i, None).map_err(clean)?;
        let ep = ds.episode(i, Some(&[STATE, "task_index"])).map_err(clean)?;
        // as training reads a column: rows as wide as info.json says
        if let Some(f) = ds.info().features.get(STATE) {
            let _ = ep.rows_f32(STATE, f.numel());
        }
    }
    haptic_dataset::rewards::reward_inputs(&ds, -1.0).map_err(clean)?;
    merged.map(drop)
}

// ---- meta/info.json ----------------------------------------------------------------------

#[test]
fn fuzz_info_json() {
    let seed = Seed::new("info");
    let info: serde_json::Value = serde_json::from_slice(&seed.bytes(INFO)).unwrap();
    let case = (tree_edits(3), text_edits(3))
        .prop_map(move |(tree, text)| mutate_json(&info, &tree, &text, 256 << 10));
    run("dataset/info_json", 120, case, |b| {
        seed.check_with(INFO, b.0)
    });
}

// ---- the plan a shard carries (dataset merge) ---------------------------------------------

#[test]
fn fuzz_plan_json() {
    let seed = Seed::new("plan");
    let plan: serde_json::Value = serde_json::from_slice(&seed.bytes(PLAN_FILE)).unwrap();
    let case = (tree_edits(3), text_edits(2))
        .prop_map(move |(tree, text)| mutate_json(&plan, &tree, &text, 256 << 10));
    run("dataset/plan_json", 120, case, |b| {
        seed.check_with(PLAN_FILE, b.0)
    });
}

// ---- the parquet files' bytes ------------------------------------------------------------

/// Sharp bytes for parquet: the magic, thrift varints of i32 and i64 extremes, a field
/// header with a huge length, a stop byte.
const PARQUET_TOKENS: &[&[u8]] = &[
    b"PAR1",
    &[0xff, 0xff, 0xff, 0xff, 0x0f],
    &[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01],
    &[0x15, 0xfe, 0xff, 0xff, 0xff, 0x0f],
    &[
        0x16, 0xfe, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01,
    ],
    &[0x18, 0xff, 0xff, 0xff, 0xff, 0x0f],
    &[0x19, 0xfc],
    &[0x00],
    &[0x01],
];

/// Byte edits of a parquet file, anywhere or (half of the time) inside its footer,
/// the thrift metadata that the reader decodes first and trusts for every offset.
fn mutate_parquet(file: &[u8], edits: &[ByteEdit], in_footer: bool) -> Vec<u8> {
    let n = file.len();
    let footer = if n >= 12 {
        u32::from_le_bytes(file[n - 8..n - 4].try_into().unwrap()) as usize
    } else {
        0
    };
    if in_footer && footer + 8 <= n {
        let start = n - 8 - footer;
        let mut f = file[start..n - 8].to_vec();
        apply_bytes(&mut f, edits, PARQUET_TOKENS, 1 << 20);
        let mut out = file[..start].to_vec();
        out.extend(&f);
        // the length field still tells the footer's own (edited) length, or the
        // edits' last boundary value when one hit it
        out.extend((f.len() as u32).to_le_bytes());
        out.extend(b"PAR1");
        out
    } else {
        let mut out = file.to_vec();
        apply_bytes(&mut out, edits, PARQUET_TOKENS, 4 << 20);
        out
    }
}

#[test]
fn fuzz_parquet_bytes() {
    let seed = Seed::new("parquet-bytes");
    let tables: Vec<Vec<u8>> = TABLES.iter().map(|t| seed.bytes(t)).collect();
    let case = (0..TABLES.len(), byte_edits(4), any::<bool>());
    run(
        "dataset/parquet_bytes",
        250,
        case,
        |(k, edits, in_footer)| {
            seed.check_with(TABLES[k], mutate_parquet(&tables[k], &edits, in_footer))
        },
    );
}

// ---- the parquet files' columns ----------------------------------------------------------

/// One edit of a table's arrow columns; the result is written as valid parquet.
#[derive(Debug, Clone)]
enum ColumnEdit {
    /// Drop a column (a missing key).
    Drop(Index),
    /// Cast a column to another type (int32, float64, utf8, boolean), or make it all
    /// null.
    Retype(Index, u8),
    /// Set one value of a numeric column (as i64 for integers, f64 for floats).
    Value(Index, Index, i64),
    /// Give a fixed-size list column (a tensor, a statistic) one value more or less per
    /// row.
    Reshape(Index, bool),
    /// Drop a row.
    DropRow(Index),
    /// Repeat a row.
    RepeatRow(Index),
    /// Rename a column.
    Rename(Index, String),
}

fn column_edits() -> impl Strategy<Value = Vec<ColumnEdit>> {
    let hostile = prop_oneof![
        Just(-1i64),
        Just(0),
        Just(i64::MAX),
        Just(i64::MIN),
        Just(1 << 32),
        Just(1000),
        any::<i64>()
    ];
    let edit = prop_oneof![
        2 => any::<Index>().prop_map(ColumnEdit::Drop),
        2 => (any::<Index>(), 0u8..5).prop_map(|(i, t)| ColumnEdit::Retype(i, t)),
        4 => (any::<Index>(), any::<Index>(), hostile).prop_map(|(c, r, v)| ColumnEdit::Value(c, r, v)),
        2 => (any::<Index>(), any::<bool>()).prop_map(|(c, up)| ColumnEdit::Reshape(c, up)),
        1 => any::<Index>().prop_map(ColumnEdit::DropRow),
        1 => any::<Index>().prop_map(ColumnEdit::RepeatRow),
        1 => (any::<Index>(), "[a-z_/.]{1,12}").prop_map(|(c, n)| ColumnEdit::Rename(c, n)),
    ];
    prop::collection::vec(edit, 1..4)
}

fn read_batches(path: &Path) -> Vec<arrow::record_batch::RecordBatch> {
    let f = std::fs::File::open(path).unwrap();
    parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

fn flat_f64(a: &ArrayRef) -> Option<Vec<f64>> {
    haptic_dataset::columns::flatten(a.as_ref()).ok()
}

/// Applies column edits; `None` when arrow refuses the result (no input then).
fn edit_columns(cols: &mut Vec<(String, ArrayRef)>, edits: &[ColumnEdit]) -> Option<()> {
    for e in edits {
        if cols.is_empty() {
            return Some(());
        }
        let rows = cols[0].1.len();
        let pick = |i: &Index| i.index(cols.len());
        match e {
            ColumnEdit::Drop(i) => {
                cols.remove(pick(i));
            }
            ColumnEdit::Rename(i, n) => {
                let k = pick(i);
                cols[k].0 = n.clone();
            }
            ColumnEdit::Retype(i, t) => {
                let k = pick(i);
                let to = match t {
                    0 => DataType::Int32,
                    1 => DataType::Float64,
                    2 => DataType::Utf8,
                    3 => DataType::Boolean,
                    _ => DataType::Null,
                };
                cols[k].1 = if to == DataType::Null {
                    arrow::array::new_null_array(cols[k].1.data_type(), rows)
                } else {
                    arrow::compute::cast(&cols[k].1, &to)
                        .unwrap_or_else(|_| arrow::array::new_null_array(&to, rows))
                };
            }
            ColumnEdit::Value(i, r, v) if rows > 0 => {
                let k = pick(i);
                let row = r.index(rows);
                let a = &cols[k].1;
                if let Some(ints) = a.as_any().downcast_ref::<Int64Array>() {
                    let mut vals: Vec<i64> = ints.values().to_vec();
                    vals[row] = *v;
                    cols[k].1 = Arc::new(Int64Array::from(vals));
                } else if let Some(f) = a.as_any().downcast_ref::<Float64Array>() {
                    let mut vals: Vec<f64> = f.values().to_vec();
                    vals[row] = match v % 4 {
                        0 => f64::NAN,
                        1 => f64::INFINITY,
                        2 => -1e300,
                        _ => *v as f64,
                    };
                    cols[k].1 = Arc::new(Float64Array::from(vals));
                } else if let DataType::FixedSizeList(_, n) = a.data_type()
                    && let Some(mut vals) = flat_f64(a)
                {
                    let n = *n as usize;
                    if let Some(x) = vals.get_mut(row * n) {
                        *x = if v % 2 == 0 { f64::NAN } else { *v as f64 };
                    }
                    cols[k].1 = haptic_dataset::columns::f64_column(vals, &[n]).ok()?;
                }
            }
            ColumnEdit::Reshape(i, up) => {
                let k = pick(i);
                if let DataType::FixedSizeList(_, n) = cols[k].1.data_type()
                    && let Some(vals) = flat_f64(&cols[k].1)
                {
                    let n = *n as usize;
                    let m = if *up {
                        n + 1
                    } else {
                        n.saturating_sub(1).max(1)
                    };
                    let mut rowsv: Vec<f64> = vec![];
                    for r in 0..rows {
                        let row = &vals[r * n..(r + 1) * n];
                        rowsv.extend((0..m).map(|j| row.get(j).copied().unwrap_or(7.0)));
                    }
                    cols[k].1 = haptic_dataset::columns::f64_column(rowsv, &[m]).ok()?;
                }
            }
            ColumnEdit::DropRow(r) | ColumnEdit::RepeatRow(r) if rows > 0 => {
                let row = r.index(rows) as u32;
                let idx: Vec<u32> = match e {
                    ColumnEdit::DropRow(_) => (0..rows as u32).filter(|&x| x != row).collect(),
                    _ => (0..rows as u32)
                        .flat_map(|x| if x == row { vec![x, x] } else { vec![x] })
                        .collect(),
                };
                let take = UInt32Array::from(idx);
                for c in cols.iter_mut() {
                    c.1 = arrow::compute::take(c.1.as_ref(), &take, None).ok()?;
                }
            }
            _ => {}
        }
    }
    Some(())
}

#[test]
fn fuzz_parquet_columns() {
    let seed = Seed::new("parquet-columns");
    let tables: Vec<Vec<(String, ArrayRef)>> = TABLES
        .iter()
        .map(|t| {
            let batches = read_batches(&seed.root().join(t));
            let b = &batches[0];
            b.schema()
                .fields()
                .iter()
                .zip(b.columns())
                .map(|(f, c)| (f.name().clone(), c.clone()))
                .collect()
        })
        .collect();
    let scratch = seed.dir.path().join("edited.parquet");
    run(
        "dataset/parquet_columns",
        200,
        (0..TABLES.len(), column_edits()),
        |(k, edits)| {
            let mut cols = tables[k].clone();
            if edit_columns(&mut cols, &edits).is_none() || cols.is_empty() {
                return Ok(Verdict::Refused);
            }
            let Ok(b) = batch(cols) else {
                return Ok(Verdict::Refused);
            };
            write_parquet(&scratch, &b).unwrap();
            seed.check_with(TABLES[k], std::fs::read(&scratch).unwrap())
        },
    );
}

// ---- --shard I/N -------------------------------------------------------------------------

#[test]
fn fuzz_shard_spec() {
    let number = prop_oneof![
        Just("0".to_string()),
        Just("1".to_string()),
        Just("3".to_string()),
        Just(usize::MAX.to_string()),
        Just((usize::MAX - 1).to_string()),
        Just((1usize << 63).to_string()),
        Just("18446744073709551616".to_string()),
        Just("-1".to_string()),
        Just("+2".to_string()),
        Just(" 1".to_string()),
        Just("".to_string()),
        Just("1e3".to_string()),
        Just("٣".to_string()),
        any::<usize>().prop_map(|n| n.to_string()),
        (0usize..64).prop_map(|n| n.to_string()),
    ];
    let sep = prop_oneof![Just("/"), Just("//"), Just(""), Just("\\"), Just("/ ")];
    let case = (number.clone(), sep, number, 0usize..40, 0usize..40);
    run(
        "dataset/shard_spec",
        3000,
        case,
        |(i, sep, n, success, faulty)| {
            let text = format!("{i}{sep}{n}");
            guard(MAX_ALLOC, move || -> Result<Verdict, String> {
                let shard = parse_shard(&text).map_err(|e| e.to_string())?;
                let spec = GenerateSpec {
                    shard: Some(shard),
                    scenarios: vec![ScenarioCounts {
                        scenario: "jar".into(),
                        success,
                        faulty,
                    }],
                    ..spec()
                };
                let plan = spec.plan().map_err(|e| e.to_string())?;
                // a shard is a contiguous slice of the whole plan
                let full = spec.full_plan();
                assert!(plan.len() <= full.len());
                if let Some(first) = plan.first() {
                    let at = first.plan_index;
                    assert_eq!(plan[..], full[at..at + plan.len()]);
                }
                Ok(Verdict::Accepted)
            })?
            .or_else(|e| {
                prop_assert!(!e.trim().is_empty());
                Ok(Verdict::Refused)
            })
        },
    );
}

#[test]
fn shards_cover_the_plan_once() {
    let spec = |shard| GenerateSpec { shard, ..spec() };
    for n in 1..6 {
        let all: Vec<_> = (0..n)
            .flat_map(|i| {
                spec(Some(parse_shard(&format!("{i}/{n}")).unwrap()))
                    .plan()
                    .unwrap()
            })
            .collect();
        assert_eq!(all, spec(None).full_plan());
    }
    for bad in ["", "1", "1/0", "4/4", "a/2", "1/b", "-1/2"] {
        let e = parse_shard(bad).unwrap_err().to_string();
        assert!(e.contains("--shard"), "{bad}: {e}");
    }
}

#[test]
fn the_seed_dataset_reads_and_merges() {
    let seed = Seed::new("seed");
    assert_eq!(
        seed.check_with(INFO, seed.bytes(INFO)).unwrap(),
        Verdict::Accepted
    );
}

// ---- regression tests: each failure the fuzzing found, as its smallest input -------------

/// `fuzz_shard_spec`: the cut points `i * t / n` overflowed (a panic in debug builds,
/// a slice out of range in release) for shard numbers near `usize::MAX`.
#[test]
fn regression_a_shard_number_near_usize_max_gives_its_slice() {
    let shard = parse_shard("18446744073709551614/18446744073709551615").unwrap();
    let last = GenerateSpec {
        shard: Some(shard),
        ..spec()
    };
    assert_eq!(last.plan().unwrap(), spec().full_plan()[2..].to_vec());
    let first = GenerateSpec {
        shard: Some((0, usize::MAX)),
        ..spec()
    };
    assert_eq!(first.plan().unwrap(), vec![]);
}

/// `fuzz_plan_json`: `dataset merge` built the whole plan from the shard's counts
/// before comparing it with the shard's episodes, so a plan claiming 2^53 clean
/// episodes ran (and allocated) for days.
#[test]
fn regression_a_plan_claiming_2_pow_53_episodes_is_refused_at_once() {
    let seed = Seed::new("plan-2-53");
    let mut plan: serde_json::Value = serde_json::from_slice(&seed.bytes(PLAN_FILE)).unwrap();
    plan["spec"]["scenarios"][0]["success"] = serde_json::json!(1u64 << 53);
    let root = seed.root();
    std::fs::write(root.join(PLAN_FILE), serde_json::to_vec(&plan).unwrap()).unwrap();
    let out = seed.dir.path().join("merged");
    let e = guard(MAX_ALLOC, move || merge::merge(&[root.as_path()], &out))
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(e.contains("9007199254740993 episodes"), "{e}");
    // counts whose sum overflows
    plan["spec"]["scenarios"][0]["success"] = serde_json::json!(u64::MAX);
    let root = seed.root();
    std::fs::write(root.join(PLAN_FILE), serde_json::to_vec(&plan).unwrap()).unwrap();
    let out = seed.dir.path().join("merged");
    let e = guard(MAX_ALLOC, move || merge::merge(&[root.as_path()], &out))
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(e.contains("overflowing"), "{e}");
}

/// `fuzz_info_json` (seed 390001): a feature shape of `[2, 18446744073709551615, 10]`
/// overflowed `Feature::numel` when `Dataset::open` matched it with the episodes'
/// statistics, and a width that large overflowed `frames × width` in
/// `EpisodeFrames::rows_f32` and the reward stage's input (panics in debug builds).
/// `numel` saturates and the products are checked.
#[test]
fn regression_a_feature_shape_whose_product_overflows_is_an_error() {
    let seed = Seed::new("numel");
    let info: serde_json::Value = serde_json::from_slice(&seed.bytes(INFO)).unwrap();
    for (key, shape) in [
        ("observation.tactile", serde_json::json!([2, u64::MAX, 10])),
        (STATE, serde_json::json!([u64::MAX])),
        (STATE, serde_json::json!([u64::MAX, u64::MAX, 0])),
    ] {
        let mut i = info.clone();
        i["features"][key]["shape"] = shape;
        let v = seed
            .check_with(INFO, serde_json::to_vec(&i).unwrap())
            .unwrap();
        assert_eq!(v, Verdict::Refused, "{key}");
    }
}

/// `fuzz_parquet_bytes` (seed 390001): one bit flipped in a data file's footer gave its
/// embedded arrow schema an integer type of bit width 0, and arrow-ipc 58.4 panicked
/// decoding it ("Int type with bit width of 0 ... not supported"). `read_parquet`
/// turns a panic of the parquet reader into an error naming the file. The bit is the
/// one the fuzzer picked (Index 17603073454763626512 of the footer, bit 1).
#[test]
fn regression_a_parquet_footer_that_panics_the_arrow_reader_is_an_error() {
    let seed = Seed::new("footer-bit");
    let file = seed.bytes(DATA);
    let n = file.len();
    let footer = u32::from_le_bytes(file[n - 8..n - 4].try_into().unwrap()) as usize;
    let start = n - 8 - footer;
    let at = ((footer as u128 * 17_603_073_454_763_626_512u128) >> 64) as usize;
    let mut bad = file.clone();
    bad[start + at] ^= 1 << 1;
    let root = seed.root();
    std::fs::write(root.join(DATA), &bad).unwrap();
    let r = guard(MAX_ALLOC, move || {
        let ds = Dataset::open(&root).unwrap();
        ds.episode(0, None).map(drop).map_err(|e| e.to_string())
    })
    .unwrap();
    seed.restore();
    let e = r.unwrap_err();
    assert!(e.contains(DATA.rsplit('/').next().unwrap()), "{e}");
}

/// What `proptest::sample::Index(raw).index(size)` picks, to replay a fuzzer's edit.
fn replay_index(raw: u64, size: usize) -> usize {
    ((size as u128 * raw as u128) >> 64) as usize
}

/// `fuzz_parquet_bytes` (seed 390002): 14 bytes cut from the episodes table's footer
/// and a thrift field of `i32::MAX` inserted made the parquet reader believe a count
/// and ask for 16 GiB at once.
#[test]
fn regression_a_parquet_footer_claiming_2_pow_31_values_does_not_allocate_them() {
    let seed = Seed::new("footer-count");
    let file = seed.bytes(EPISODES_FILE);
    let n = file.len();
    let footer_len = u32::from_le_bytes(file[n - 8..n - 4].try_into().unwrap()) as usize;
    let start = n - 8 - footer_len;
    let mut footer = file[start..n - 8].to_vec();
    let p = replay_index(3_193_672_190_420_791_345, footer.len());
    footer.drain(p..(p + 14).min(footer.len()));
    let p = replay_index(1_882_499_791_377_832_733, footer.len() + 1);
    let token = PARQUET_TOKENS[replay_index(6_148_914_691_236_517_206, PARQUET_TOKENS.len())];
    footer.splice(p..p, token.iter().copied());
    let mut bad = file[..start].to_vec();
    bad.extend(&footer);
    bad.extend((footer.len() as u32).to_le_bytes());
    bad.extend(b"PAR1");
    assert_eq!(
        seed.check_with(EPISODES_FILE, bad).unwrap(),
        Verdict::Refused
    );
}

/// Found by reading (helper report of session 26): an `info.json` whose `data_path`
/// leads out of the dataset had the reader read, and `resume` write, files elsewhere.
#[test]
fn regression_a_data_path_out_of_the_dataset_is_refused() {
    let seed = Seed::new("data-path");
    let info: serde_json::Value = serde_json::from_slice(&seed.bytes(INFO)).unwrap();
    for bad in [
        "../elsewhere/file-{file_index:03d}.parquet",
        "/tmp/file-{file_index:03d}.parquet",
        "data/../../x-{file_index:03d}.parquet",
    ] {
        let mut v = info.clone();
        v["data_path"] = bad.into();
        std::fs::write(seed.root().join(INFO), serde_json::to_vec(&v).unwrap()).unwrap();
        let e = Dataset::open(&seed.root()).unwrap_err().to_string();
        assert!(
            e.contains("leads out of the dataset") && e.contains(bad),
            "{bad}: {e}"
        );
    }
    std::fs::write(seed.root().join(INFO), seed.bytes(INFO)).unwrap();
    assert!(Dataset::open(&seed.root()).is_ok());
}
