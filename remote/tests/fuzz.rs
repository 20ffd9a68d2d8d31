//! Fuzzing of what a server or client reads off the wire: msgpack frames with numpy
//! arrays (`codec`) and the metadata, request and reply frames (`protocol`). Valid
//! frames, built by the crate's own encoders, are mutated in their msgpack tree (values
//! replaced by hostile ones, entries dropped or repeated) and then in their bytes
//! (bits, boundary integers, container headers claiming up to 2^32 elements). Every
//! reader must answer `Ok` or an error with a message, within the time limit and
//! without one giant allocation; valid values and frames must round-trip.
//! `scripts/fuzz` runs these long; `docs/guide/fuzzing.md` says what each feeds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../../common/tests/fuzz_support/mod.rs"]
mod fuzz_support;

use fuzz_support::{ByteEdit, Input, Verdict, apply_bytes, byte_edits, guard, run};
use haptic_policy::{
    ActionChunk, CameraFrame, ChunkPrefix, Observation, TACTILE_PADS, TAXEL_COLS, TAXEL_ROWS,
};
use haptic_remote::codec::{self, DType, NdArray};
use haptic_remote::protocol::{
    self, DELAY, ENV_STATE, IMAGES, MAX_GUIDANCE, PREFIX, RequestSpec, STATE, TACTILE, TASK,
};
use haptic_remote::{Metadata, ProtocolError};
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::TestCaseError;
use rmpv::Value;

/// Largest single allocation one frame may cause: the frames here are under 64 KiB.
const FRAME_ALLOC: usize = 8 << 20;
/// Largest mutated frame (bytes).
const FRAME_CAP: usize = 64 << 10;

/// msgpack headers that claim more than any frame holds, and other sharp bytes.
const MSGPACK_TOKENS: &[&[u8]] = &[
    &[0xdd, 0xff, 0xff, 0xff, 0xff],
    &[0xdd, 0x00, 0x01, 0x00, 0x00],
    &[0xdc, 0xff, 0xff],
    &[0xdf, 0xff, 0xff, 0xff, 0xff],
    &[0xde, 0xff, 0xff],
    &[0xc6, 0xff, 0xff, 0xff, 0xff],
    &[0xc5, 0xff, 0xff],
    &[0xdb, 0xff, 0xff, 0xff, 0xff],
    &[0xda, 0xff, 0xff],
    &[0xc9, 0xff, 0xff, 0xff, 0xff, 0x01],
    &[0xd8, 0x01],
    &[0xc1],
    &[0x9f],
    &[0x8f],
    &[
        0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91, 0x91,
        0x91, 0x91, 0x91,
    ],
    &[0xcb, 0x7f, 0xf8, 0, 0, 0, 0, 0, 0],
    &[0xca, 0x7f, 0x80, 0, 0],
    &[0xcf, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
    &[0xd3, 0x80, 0, 0, 0, 0, 0, 0, 0],
    &[0xa4, b'd', b'a', b't', b'a'],
    &[0xa5, b's', b'h', b'a', b'p', b'e'],
    &[0xa3, b'|', b'O', b'8'],
];

// ---- the valid frames the mutations start from ------------------------------------------

/// A model's metadata reading every input: state, object pose, touch, one 4×3 camera,
/// real-time chunking.
fn full_metadata() -> Metadata {
    Metadata {
        chunk_len: 4,
        action_dim: 12,
        state_dim: 12,
        joint_names: (0..12).map(|i| format!("j{i}")).collect(),
        observation_keys: vec![
            STATE.into(),
            ENV_STATE.into(),
            TACTILE.into(),
            format!("{IMAGES}top"),
            TASK.into(),
        ],
        cameras: vec![("top".into(), 4, 3)],
        environment_dim: Some(15),
        tasks: vec!["Pick a jar".into(), "Open the carton".into()],
        task_names: vec!["jar".into(), "egg".into()],
        model: vec![("kind".into(), "teacher".into())],
        real_time_chunking: true,
    }
}

fn full_observation() -> Observation {
    let mut tactile = [[[0.0; TAXEL_COLS]; TAXEL_ROWS]; TACTILE_PADS];
    tactile[1][3][4] = 2.5;
    Observation {
        joint_state: (0..12).map(|i| i as f32 * 1.5).collect(),
        object_pose: Some((0..15).map(|i| i as f32 / 10.0).collect()),
        images: Some(vec![CameraFrame {
            camera: "top".into(),
            width: 3,
            height: 4,
            rgb: (0..36).collect(),
        }]),
        tactile: Some(tactile),
        task_index: 1,
        instruction: "Open the carton".into(),
    }
}

fn prefix() -> ChunkPrefix {
    ChunkPrefix {
        actions: (0..24).map(|i| i as f32).collect(),
        action_dim: 12,
        delay: 1,
        max_guidance: 5.0,
    }
}

/// The seed frames: a request, a continuing request, the metadata, a reply.
fn seed_frames() -> Vec<Value> {
    let meta = full_metadata();
    let obs = full_observation();
    let chunk = ActionChunk {
        chunk_len: 4,
        action_dim: 12,
        actions: (0..48).map(|i| i as f32 - 20.0).collect(),
    };
    vec![
        protocol::observation_value(&obs, meta.inputs()),
        protocol::continuing_value(&obs, meta.inputs(), &prefix()),
        meta.to_value(),
        protocol::reply_value(&chunk, 3.5),
    ]
}

// ---- msgpack tree edits ------------------------------------------------------------------

/// A msgpack value that breaks type, range and shape checks.
fn hostile_msgpack() -> impl Strategy<Value = Value> {
    let bin = |s: &str| Value::Binary(s.as_bytes().to_vec());
    prop_oneof![
        Just(Value::Nil),
        Just(Value::Boolean(false)),
        Just(Value::from(u64::MAX)),
        Just(Value::from(i64::MIN)),
        Just(Value::from(-1)),
        Just(Value::from(0)),
        Just(Value::from(1u64 << 32)),
        Just(Value::F32(f32::NAN)),
        Just(Value::F64(f64::INFINITY)),
        Just(Value::F64(-1e308)),
        Just(Value::from("")),
        Just(Value::from("|O")),
        Just(Value::from(">f4")),
        Just(Value::from("<c8")),
        Just(Value::from("<f8")),
        Just(Value::from("|u1")),
        Just(Value::Binary(vec![])),
        Just(Value::Binary(vec![0xff; 7])),
        Just(Value::Array(vec![])),
        Just(Value::Array(vec![
            Value::from(u64::MAX),
            Value::from(u64::MAX)
        ])),
        Just(Value::Array(vec![
            Value::from(1u64 << 20),
            Value::from(1u64 << 20)
        ])),
        Just(Value::Array(vec![Value::from(-3)])),
        Just(Value::Map(vec![])),
        Just(Value::Map(vec![(bin("__ndarray__"), Value::Boolean(true))])),
        Just(Value::Ext(-1, vec![0; 12])),
        Just(codec::ndarray(DType::U8, &[0], vec![])),
        Just(codec::ndarray(DType::F64, &[2, 12], vec![0x7f; 192])),
        Just(codec::f32_array(&[3], &[f32::NAN, f32::INFINITY, -0.0])),
        any::<i64>().prop_map(Value::from),
        any::<f64>().prop_map(Value::F64),
        "[ -~]{0,10}".prop_map(|s| Value::from(s.as_str())),
    ]
}

#[derive(Debug, Clone)]
enum MsgEdit {
    Replace(Index, Value),
    Remove(Index),
    Duplicate(Index),
    Wrap(Index),
}

fn msg_edits() -> impl Strategy<Value = Vec<MsgEdit>> {
    let edit = prop_oneof![
        4 => (any::<Index>(), hostile_msgpack()).prop_map(|(i, v)| MsgEdit::Replace(i, v)),
        2 => any::<Index>().prop_map(MsgEdit::Remove),
        1 => any::<Index>().prop_map(MsgEdit::Duplicate),
        1 => any::<Index>().prop_map(MsgEdit::Wrap),
    ];
    prop::collection::vec(edit, 0..4)
}

/// Steps from the root to a node: into an array element, a map key or a map value.
#[derive(Debug, Clone, Copy)]
enum Step {
    At(usize),
    Key(usize),
    Val(usize),
}

fn paths(v: &Value, here: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(here.clone());
    match v {
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                here.push(Step::At(i));
                paths(c, here, out);
                here.pop();
            }
        }
        Value::Map(m) => {
            for (i, (k, c)) in m.iter().enumerate() {
                here.push(Step::Key(i));
                paths(k, here, out);
                here.pop();
                here.push(Step::Val(i));
                paths(c, here, out);
                here.pop();
            }
        }
        _ => {}
    }
}

fn node<'a>(v: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, s| match (v, s) {
        (Value::Array(a), Step::At(i)) => a.get_mut(*i),
        (Value::Map(m), Step::Key(i)) => m.get_mut(*i).map(|e| &mut e.0),
        (Value::Map(m), Step::Val(i)) => m.get_mut(*i).map(|e| &mut e.1),
        _ => None,
    })
}

fn apply_msg(v: &mut Value, edits: &[MsgEdit]) {
    for e in edits {
        let mut all = vec![];
        paths(v, &mut vec![], &mut all);
        let pick = |i: &Index| all[i.index(all.len())].clone();
        match e {
            MsgEdit::Replace(i, new) => {
                if let Some(n) = node(v, &pick(i)) {
                    *n = new.clone();
                }
            }
            MsgEdit::Wrap(i) => {
                if let Some(n) = node(v, &pick(i)) {
                    *n = Value::Array(vec![std::mem::replace(n, Value::Nil)]);
                }
            }
            MsgEdit::Remove(i) | MsgEdit::Duplicate(i) => {
                let path = pick(i);
                let Some((last, parent)) = path.split_last() else {
                    continue;
                };
                let dup = matches!(e, MsgEdit::Duplicate(_));
                match (node(v, parent), last) {
                    (Some(Value::Array(a)), Step::At(k)) if dup => a.insert(*k, a[*k].clone()),
                    (Some(Value::Array(a)), Step::At(k)) => {
                        a.remove(*k);
                    }
                    (Some(Value::Map(m)), Step::Key(k) | Step::Val(k)) if dup => {
                        m.insert(*k, m[*k].clone())
                    }
                    (Some(Value::Map(m)), Step::Key(k) | Step::Val(k)) => {
                        m.remove(*k);
                    }
                    _ => {}
                }
            }
        }
    }
}

/// A seed frame mutated in its tree, then in its bytes.
fn mutated_frame() -> impl Strategy<Value = (usize, Input)> {
    let seeds = seed_frames();
    let n = seeds.len();
    (
        0..n,
        msg_edits(),
        prop::option::weighted(0.8, byte_edits(6)),
    )
        .prop_map(
            move |(k, tree, bytes): (usize, Vec<MsgEdit>, Option<Vec<ByteEdit>>)| {
                let mut v = seeds[k].clone();
                apply_msg(&mut v, &tree);
                let mut b = codec::encode(&v);
                if let Some(edits) = bytes {
                    apply_bytes(&mut b, &edits, MSGPACK_TOKENS, FRAME_CAP);
                }
                (k, Input(b))
            },
        )
}

/// Every reader of the protocol over one frame: the decoder, then (when it decodes)
/// the metadata, request, prefix and reply readers. A decoded value must re-encode to
/// bytes that decode to the same value.
fn read_frame(kind: usize, frame: Vec<u8>) -> Result<Verdict, TestCaseError> {
    let (verdict, decoded) = guard(FRAME_ALLOC, move || {
        let spec = RequestSpec {
            meta: full_metadata(),
        };
        let v = match codec::decode(&frame) {
            Ok(v) => v,
            Err(e) => return (Err(e), None),
        };
        let results: Vec<Result<(), ProtocolError>> = vec![
            Metadata::from_value(&v).map(drop),
            spec.observation(&v).map(drop),
            spec.prefix(&v).map(drop),
            protocol::reply_chunk(&v, 4, 12).map(drop),
        ];
        let _ = protocol::reply_infer_ms(&v);
        // the reader the seed frame was made for decides the verdict
        let own = match kind {
            0 | 1 => 1,
            2 => 0,
            _ => 3,
        };
        for r in &results {
            if let Err(e) = r {
                assert!(
                    !e.to_string().trim().is_empty() && !e.key.is_empty(),
                    "{e:?}"
                );
            }
        }
        (results[own].clone(), Some(v))
    })?;
    if let Some(v) = decoded {
        let again = codec::encode(&v);
        let back = codec::decode(&again).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(
            codec::encode(&back),
            again,
            "decode ∘ encode is not the identity"
        );
    }
    fuzz_support::verdict(&verdict)
}

#[test]
fn fuzz_mutated_frames() {
    run("remote/frames", 1500, mutated_frame(), |(kind, frame)| {
        read_frame(kind, frame.0)
    });
}

// ---- round trips of valid values ---------------------------------------------------------

/// Any msgpack value of a few levels (floats of every bit pattern, NaN included).
fn msgpack_value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Nil),
        any::<bool>().prop_map(Value::Boolean),
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        any::<f32>().prop_map(Value::F32),
        any::<f64>().prop_map(Value::F64),
        ".{0,40}".prop_map(|s| Value::from(s.as_str())),
        prop::collection::vec(any::<u8>(), 0..300).prop_map(Value::Binary),
        (any::<i8>(), prop::collection::vec(any::<u8>(), 0..20))
            .prop_map(|(t, d)| Value::Ext(t, d)),
    ];
    leaf.prop_recursive(5, 200, 20, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..20).prop_map(Value::Array),
            prop::collection::vec((inner.clone(), inner), 0..20).prop_map(Value::Map),
        ]
    })
}

#[test]
fn fuzz_msgpack_round_trip() {
    run("remote/msgpack_round_trip", 600, msgpack_value(), |v| {
        let bytes = codec::encode(&v);
        let back = guard(FRAME_ALLOC, move || codec::decode(&bytes))?
            .map_err(|e| TestCaseError::fail(format!("a valid value refused: {e}")))?;
        // compared as bytes: NaN is not equal to itself
        prop_assert_eq!(codec::encode(&back), codec::encode(&v));
        Ok(Verdict::Accepted)
    });
}

fn dtype() -> impl Strategy<Value = DType> {
    prop_oneof![Just(DType::F32), Just(DType::F64), Just(DType::U8)]
}

#[test]
fn fuzz_numpy_round_trip() {
    let array = (dtype(), prop::collection::vec(0usize..6, 0..4)).prop_flat_map(|(d, shape)| {
        let n: usize = shape.iter().product::<usize>() * d.size();
        (
            Just(d),
            Just(shape),
            prop::collection::vec(any::<u8>(), n..=n),
        )
    });
    run("remote/numpy_round_trip", 600, array, |(d, shape, data)| {
        let v = codec::ndarray(d, &shape, data.clone());
        let back = codec::decode(&codec::encode(&v))
            .and_then(|v| NdArray::from_value(&v, "x"))
            .map_err(|e| TestCaseError::fail(format!("a valid array refused: {e}")))?;
        prop_assert_eq!(
            &back,
            &NdArray {
                dtype: d,
                shape,
                data
            }
        );
        if d != DType::U8 {
            let f = back
                .floats("x")
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(f.len(), back.data.len() / d.size());
        }
        Ok(Verdict::Accepted)
    });
}

/// A metadata frame's content: any sizes, names, cameras and tasks (task strings
/// distinct once trimmed and lower-cased, as [`RequestSpec::task_index`] matches them).
fn metadata() -> impl Strategy<Value = Metadata> {
    (
        (1usize..8, 1usize..14, 1usize..14, any::<bool>()),
        prop::collection::vec(".{0,8}", 0..4),
        (any::<bool>(), any::<bool>(), 0usize..3),
        prop::collection::vec((1usize..5, 1usize..5), 0..3),
        prop::option::of(1usize..20),
        prop::collection::vec("[a-z ]{0,12}", 1..4),
        prop::collection::vec(("[a-z_]{1,8}", ".{0,10}"), 0..3),
    )
        .prop_map(
            |((k, a, s, rtc), joints, (tactile, env, ncam), sizes, env_dim, tasks, model)| {
                let cameras: Vec<(String, usize, usize)> = sizes
                    .iter()
                    .take(ncam)
                    .enumerate()
                    .map(|(i, &(h, w))| (format!("cam{i}"), h, w))
                    .collect();
                let mut keys = vec![STATE.to_string(), TASK.to_string()];
                if tactile {
                    keys.push(TACTILE.into());
                }
                if env {
                    keys.push(ENV_STATE.into());
                }
                keys.extend(cameras.iter().map(|(c, _, _)| format!("{IMAGES}{c}")));
                Metadata {
                    chunk_len: k,
                    action_dim: a,
                    state_dim: s,
                    joint_names: joints,
                    observation_keys: keys,
                    cameras,
                    environment_dim: env_dim.filter(|_| env),
                    tasks: tasks
                        .iter()
                        .enumerate()
                        .map(|(i, t)| format!("task {i}: {t}"))
                        .collect(),
                    task_names: (0..tasks.len()).map(|i| format!("t{i}")).collect(),
                    model,
                    real_time_chunking: rtc,
                }
            },
        )
}

/// An observation that `meta`'s model reads, with finite values.
fn observation(meta: Metadata) -> impl Strategy<Value = (Metadata, Observation)> {
    let inputs = meta.inputs();
    let finite = || -1e6f32..1e6;
    let env_n = meta.environment_dim.unwrap_or(7);
    let cams = meta.cameras.clone();
    let tasks = meta.tasks.len();
    (
        prop::collection::vec(finite(), meta.state_dim..=meta.state_dim),
        prop::collection::vec(finite(), env_n..=env_n),
        prop::collection::vec(
            finite(),
            TACTILE_PADS * TAXEL_ROWS * TAXEL_COLS..=TACTILE_PADS * TAXEL_ROWS * TAXEL_COLS,
        ),
        prop::collection::vec(any::<u8>(), 75..=75),
        0..tasks,
        any::<bool>(),
    )
        .prop_map(move |(state, env, taxels, pixels, task, by_name)| {
            let mut t = [[[0.0; TAXEL_COLS]; TAXEL_ROWS]; TACTILE_PADS];
            for (i, x) in taxels.into_iter().enumerate() {
                t[i / 100][(i / 10) % 10][i % 10] = x;
            }
            let obs = Observation {
                joint_state: state,
                object_pose: inputs.object_pose.then_some(env),
                images: inputs.images.then(|| {
                    cams.iter()
                        .map(|(c, h, w)| CameraFrame {
                            camera: c.clone(),
                            width: *w,
                            height: *h,
                            rgb: pixels[..h * w * 3].to_vec(),
                        })
                        .collect()
                }),
                tactile: inputs.tactile.then_some(t),
                task_index: task,
                instruction: if by_name {
                    meta.task_names[task].clone()
                } else {
                    meta.tasks[task].clone()
                },
            };
            (meta.clone(), obs)
        })
}

#[test]
fn fuzz_frames_round_trip() {
    let case = metadata().prop_flat_map(observation);
    run("remote/frames_round_trip", 500, case, |(meta, obs)| {
        let wire = |v: &Value| codec::decode(&codec::encode(v));
        let err = |what: &str, e: ProtocolError| TestCaseError::fail(format!("{what}: {e}"));
        let back = wire(&meta.to_value())
            .and_then(|v| Metadata::from_value(&v))
            .map_err(|e| err("metadata", e))?;
        prop_assert_eq!(&back, &meta);
        let spec = RequestSpec { meta: meta.clone() };
        let req = wire(&protocol::observation_value(&obs, meta.inputs()))
            .map_err(|e| err("request", e))?;
        let read = spec.observation(&req).map_err(|e| err("request", e))?;
        prop_assert_eq!(read, obs.clone());
        prop_assert_eq!(spec.prefix(&req).map_err(|e| err("prefix", e))?, None);
        // a reply of the model's chunk shape, values of any bits (NaN kept)
        let n = meta.chunk_len * meta.action_dim;
        let actions: Vec<f32> = (0..n)
            .map(|i| f32::from_bits((i as u32).wrapping_mul(0x9e37_79b9)))
            .collect();
        let chunk = ActionChunk {
            chunk_len: meta.chunk_len,
            action_dim: meta.action_dim,
            actions,
        };
        let reply = wire(&protocol::reply_value(&chunk, 1.25)).map_err(|e| err("reply", e))?;
        let got = protocol::reply_chunk(&reply, meta.chunk_len, meta.action_dim)
            .map_err(|e| err("reply", e))?;
        let bits = |c: &ActionChunk| c.actions.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&got), bits(&chunk));
        prop_assert_eq!(protocol::reply_infer_ms(&reply), Some(1.25));
        // with real-time chunking, a prefix of up to chunk_len steps comes back
        if meta.real_time_chunking {
            let steps = meta.chunk_len.min(2);
            let p = ChunkPrefix {
                actions: (0..steps * meta.action_dim).map(|i| i as f32).collect(),
                action_dim: meta.action_dim,
                delay: steps / 2,
                max_guidance: 2.5,
            };
            let req = wire(&protocol::continuing_value(&obs, meta.inputs(), &p))
                .map_err(|e| err("continuing request", e))?;
            prop_assert_eq!(spec.prefix(&req).map_err(|e| err("prefix", e))?, Some(p));
        }
        Ok(Verdict::Accepted)
    });
}

// ---- hostile length prefixes -------------------------------------------------------------

/// A container, string, bin or ext header that claims `claim` elements or bytes.
fn claiming_header(marker: u8, claim: u32) -> Vec<u8> {
    let mut h = vec![marker];
    match marker {
        0xdc | 0xde | 0xc5 | 0xda => h.extend((claim.min(0xffff) as u16).to_be_bytes()),
        0xc9 => {
            h.extend(claim.to_be_bytes());
            h.push(1);
        }
        _ => h.extend(claim.to_be_bytes()),
    }
    h
}

#[test]
fn fuzz_hostile_length_prefixes() {
    let markers = prop_oneof![
        Just(0xddu8),
        Just(0xdf),
        Just(0xdc),
        Just(0xde),
        Just(0xc6),
        Just(0xdb),
        Just(0xc5),
        Just(0xda),
        Just(0xc9)
    ];
    let claims = prop_oneof![
        Just(u32::MAX),
        Just(1u32 << 31),
        Just(1 << 24),
        1u32..1 << 20
    ];
    let case = (0..seed_frames().len(), any::<Index>(), markers, claims);
    run(
        "remote/length_prefixes",
        400,
        case,
        |(k, at, marker, claim)| {
            // the header goes where a value starts: in front of one of the frame's values
            let mut frame = codec::encode(&seed_frames()[k]);
            let p = at.index(frame.len());
            frame.splice(p..p, claiming_header(marker, claim));
            let len = frame.len();
            let started = std::time::Instant::now();
            let r = guard(1 << 20, move || codec::decode(&frame).map(drop))?;
            prop_assert!(
                started.elapsed() < std::time::Duration::from_secs(2),
                "{len} bytes took {:?}",
                started.elapsed()
            );
            fuzz_support::verdict(&r)
        },
    );
}

// ---- regression tests and pinned hostile inputs ------------------------------------------

#[test]
fn an_array_header_claiming_2_pow_32_elements_is_refused_without_allocating() {
    for frame in [
        vec![0xdd, 0xff, 0xff, 0xff, 0xff],
        vec![0xdf, 0xff, 0xff, 0xff, 0xff],
        vec![0xc6, 0xff, 0xff, 0xff, 0xff, 0x00],
        vec![0xdb, 0xff, 0xff, 0xff, 0xff, b'a'],
        vec![0xc9, 0xff, 0xff, 0xff, 0xff, 0x01, 0x00],
        // inside a valid map, after a key
        vec![0x81, 0xa1, b'a', 0xdd, 0xff, 0xff, 0xff, 0xff, 0x01],
    ] {
        let e = guard(1 << 16, move || codec::decode(&frame))
            .unwrap()
            .unwrap_err();
        assert!(e.message.contains("truncated"), "{e}");
    }
}

#[test]
fn nesting_deeper_than_the_limit_is_refused() {
    let mut frame = vec![0x91; codec::MAX_DEPTH + 2];
    frame.push(0xc0);
    let e = codec::decode(&frame).unwrap_err();
    assert!(e.message.contains("nested deeper"), "{e}");
    // 100 000 levels: refused by the walk, no stack overflow
    let mut deep = vec![0x91; 100_000];
    deep.push(0xc0);
    assert!(
        guard(1 << 20, move || codec::decode(&deep))
            .unwrap()
            .is_err()
    );
}

#[test]
fn a_shape_whose_product_overflows_is_refused_by_name() {
    let v = codec::ndarray(DType::F32, &[usize::MAX, 2], vec![]);
    let e = NdArray::from_value(&codec::decode(&codec::encode(&v)).unwrap(), STATE).unwrap_err();
    assert_eq!(e.key, STATE);
    assert!(e.message.contains("too large"), "{e}");
}

#[test]
fn a_prefix_delay_past_its_steps_and_a_nan_guidance_are_named() {
    let spec = RequestSpec {
        meta: full_metadata(),
    };
    let obs = full_observation();
    let with = |key: &str, v: Value| {
        let Value::Map(mut m) = protocol::continuing_value(&obs, spec.meta.inputs(), &prefix())
        else {
            unreachable!()
        };
        for e in &mut m {
            if e.0.as_str() == Some(key) {
                e.1 = v.clone();
            }
        }
        spec.prefix(&Value::Map(m)).unwrap_err()
    };
    assert_eq!(with(DELAY, Value::from(u64::MAX)).key, DELAY);
    assert_eq!(with(MAX_GUIDANCE, Value::F64(f64::NAN)).key, MAX_GUIDANCE);
    assert_eq!(
        with(PREFIX, codec::f32_array(&[9, 12], &[0.0; 108])).key,
        PREFIX
    );
}

#[test]
fn the_guard_fails_a_panic_a_hang_and_a_giant_allocation() {
    use std::time::Duration;
    // the panic's backtrace (RUST_BACKTRACE) may take a while on a busy machine: only
    // the hang is timed short
    let long = Duration::from_secs(30);
    let panic = fuzz_support::guard_within(long, 1 << 20, || -> u8 { panic!("boom") });
    assert!(format!("{:?}", panic.unwrap_err()).contains("boom"));
    let hang = fuzz_support::guard_within(Duration::from_millis(200), 1 << 20, || {
        std::thread::sleep(Duration::from_secs(2));
    });
    assert!(format!("{:?}", hang.unwrap_err()).contains("hang"));
    let giant = fuzz_support::guard_within(long, 1 << 20, || vec![0u8; 8 << 20].len());
    assert!(format!("{:?}", giant.unwrap_err()).contains("allocation"));
    assert_eq!(fuzz_support::guard_within(long, 1 << 20, || 7).unwrap(), 7);
}
