//! The server against bad input (every item answered on the error channel, the
//! connection and the server going on), several clients, health and keys; the
//! client against servers that stall, close, or send garbage or misshapen actions.
//! A hold-still model stands in for a checkpoint: these tests are about the wire.

// Test code may panic: a failed unwrap is a failed test. clippy.toml allows
// unwrap/expect in `#[test]` functions only, not in these files' helpers.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use haptic_policy::{
    ActionChunk, ChunkPrefix, HoldPolicy, InputSpec, Observation, Policy, PolicyError,
};
use haptic_remote::codec::{self, DType};
use haptic_remote::protocol::{self, DELAY, MAX_GUIDANCE, PREFIX, STATE, TASK};
use haptic_remote::{ClientConfig, Connection, Metadata, RemotePolicy, ServeConfig, Server};
use rmpv::Value;
use tungstenite::{Message, WebSocket};

const K: usize = 5;

fn metadata() -> Metadata {
    Metadata {
        chunk_len: K,
        action_dim: 12,
        state_dim: 12,
        joint_names: (0..12).map(|i| format!("j{i}")).collect(),
        observation_keys: vec![STATE.into(), TASK.into()],
        cameras: vec![],
        environment_dim: None,
        tasks: vec!["Pick a jar of marmalade and place it into the box".into()],
        task_names: vec!["jar".into()],
        model: vec![("kind".into(), "hold".into())],
        real_time_chunking: false,
    }
}

struct Running {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(api_key: Option<&str>) -> Running {
    let hold = HoldPolicy {
        chunk_len: K,
        action_dim: 12,
    };
    serve_model(api_key, Box::new(hold), metadata())
}

fn serve_model(api_key: Option<&str>, model: Box<dyn Policy + Send>, meta: Metadata) -> Running {
    let server = Server::bind(
        ServeConfig {
            addr: "127.0.0.1:0".into(),
            api_key: api_key.map(str::to_string),
            max_frame_bytes: 1 << 20,
            max_clients: 16,
            ..ServeConfig::default()
        },
        model,
        meta,
    )
    .unwrap();
    let addr = server.local_addr().unwrap();
    let stop = server.shutdown_flag();
    let thread = Some(std::thread::spawn(move || server.run()));
    Running { addr, stop, thread }
}

fn state(values: &[f32]) -> Value {
    codec::f32_array(&[values.len()], values)
}

fn request(entries: Vec<(&str, Value)>) -> Vec<u8> {
    codec::encode(&codec::map(entries))
}

fn good() -> Vec<u8> {
    let q: Vec<f32> = (0..12).map(|i| i as f32).collect();
    request(vec![(STATE, state(&q)), (TASK, Value::from("jar"))])
}

/// A raw client that has read the metadata frame.
fn raw(addr: SocketAddr) -> WebSocket<TcpStream> {
    raw_expecting(addr, &metadata())
}

/// A raw client that has read the metadata frame and checked it is `expected`.
fn raw_expecting(addr: SocketAddr, expected: &Metadata) -> WebSocket<TcpStream> {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let (mut ws, _) = tungstenite::client::client(format!("ws://{addr}/"), s).unwrap();
    let m = ws.read().unwrap();
    let meta = Metadata::from_value(&codec::decode(&m.into_data()).unwrap()).unwrap();
    assert_eq!(&meta, expected);
    ws
}

/// Sends a frame; the reply is `Ok(actions)` or `Err(error text)`.
fn exchange(ws: &mut WebSocket<TcpStream>, frame: Vec<u8>) -> Result<Vec<f32>, String> {
    ws.send(Message::binary(frame)).unwrap();
    match ws.read().unwrap() {
        Message::Binary(b) => {
            let v = codec::decode(&b).unwrap();
            let c = protocol::reply_chunk(&v, K, 12).unwrap();
            assert!(protocol::reply_infer_ms(&v).unwrap() >= 0.0);
            Ok(c.actions)
        }
        Message::Text(t) => Err(t.as_str().to_string()),
        m => panic!("unexpected {m:?}"),
    }
}

#[test]
fn good_requests_get_the_hold_chunk() {
    let s = serve(None);
    let mut ws = raw(s.addr);
    let a = exchange(&mut ws, good()).unwrap();
    assert_eq!(a.len(), K * 12);
    assert_eq!(
        &a[12..24],
        &(0..12).map(|i| i as f32).collect::<Vec<_>>()[..]
    );
    // float64 state and the instruction instead of the task name are accepted
    let q: Vec<u8> = (0..12).flat_map(|i| (i as f64).to_le_bytes()).collect();
    let f64_req = request(vec![
        (STATE, codec::ndarray(DType::F64, &[12], q)),
        (TASK, Value::from(metadata().tasks[0].as_str())),
    ]);
    assert_eq!(exchange(&mut ws, f64_req).unwrap(), a);
}

/// Each bad request gets a text frame naming the problem, and the same
/// connection then serves a good request.
fn refused(ws: &mut WebSocket<TcpStream>, frame: Vec<u8>, expect: &[&str]) {
    let e = exchange(ws, frame).expect_err("a bad request was answered with actions");
    for x in expect {
        assert!(e.contains(x), "error `{e}` lacks `{x}`");
    }
    assert!(
        exchange(ws, good()).is_ok(),
        "the connection stopped serving after `{e}`"
    );
}

#[test]
fn malformed_msgpack_is_an_error_frame() {
    let s = serve(None);
    let mut ws = raw(s.addr);
    refused(&mut ws, vec![0xc1, 0x00], &["not valid msgpack"]);
    let mut truncated = good();
    truncated.truncate(truncated.len() - 7);
    refused(&mut ws, truncated, &["not valid msgpack", "truncated"]);
    refused(&mut ws, codec::encode(&Value::from(3)), &["expected a map"]);
    ws.send(Message::text("{\"observation.state\": []}"))
        .unwrap();
    let Message::Text(t) = ws.read().unwrap() else {
        panic!("a text request was answered with a binary frame")
    };
    assert!(t.as_str().contains("binary msgpack"), "{}", t.as_str());
}

#[test]
fn wrong_shapes_and_dtypes_are_named() {
    let s = serve(None);
    let mut ws = raw(s.addr);
    let eleven: Vec<f32> = vec![0.0; 11];
    refused(
        &mut ws,
        request(vec![(STATE, state(&eleven)), (TASK, Value::from("jar"))]),
        &["observation.state", "shape [11], expected [12]"],
    );
    let ints: Vec<u8> = (0..12i32).flat_map(|i| i.to_le_bytes()).collect();
    let Value::Map(mut m) = codec::ndarray(DType::F32, &[12], ints) else {
        unreachable!()
    };
    m[2].1 = Value::from("<i4");
    refused(
        &mut ws,
        request(vec![(STATE, Value::Map(m)), (TASK, Value::from("jar"))]),
        &["observation.state", "dtype `<i4`"],
    );
    refused(
        &mut ws,
        request(vec![
            (STATE, codec::ndarray(DType::U8, &[12], vec![0; 12])),
            (TASK, Value::from("jar")),
        ]),
        &["observation.state", "expected float32"],
    );
    // data that does not fill the shape
    refused(
        &mut ws,
        request(vec![
            (STATE, codec::ndarray(DType::F32, &[12], vec![0; 40])),
            (TASK, Value::from("jar")),
        ]),
        &["observation.state", "40 data bytes"],
    );
    // a plain list instead of a numpy array
    refused(
        &mut ws,
        request(vec![
            (STATE, Value::Array((0..12).map(Value::from).collect())),
            (TASK, Value::from("jar")),
        ]),
        &["observation.state", "expected a numpy array"],
    );
    refused(
        &mut ws,
        request(vec![(STATE, state(&[0.0; 12])), (TASK, Value::from(7))]),
        &["task", "expected a string"],
    );
}

#[test]
fn missing_keys_and_unknown_tasks_are_named() {
    let s = serve(None);
    let mut ws = raw(s.addr);
    refused(
        &mut ws,
        request(vec![(TASK, Value::from("jar"))]),
        &["observation.state", "missing"],
    );
    refused(
        &mut ws,
        request(vec![(STATE, state(&[0.0; 12]))]),
        &["task", "missing"],
    );
    refused(
        &mut ws,
        request(vec![
            (STATE, state(&[0.0; 12])),
            (TASK, Value::from("juggle")),
        ]),
        &["task", "juggle", "jar"],
    );
    let Value::Map(mut m) = state(&[0.0; 12]) else {
        unreachable!()
    };
    m.retain(|(k, _)| codec::key_name(k).as_deref() != Some("dtype"));
    refused(
        &mut ws,
        request(vec![(STATE, Value::Map(m)), (TASK, Value::from("jar"))]),
        &["observation.state", "without `dtype`"],
    );
}

#[test]
fn non_finite_values_are_refused() {
    let s = serve(None);
    let mut ws = raw(s.addr);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut q = [1.0f32; 12];
        q[4] = bad;
        refused(
            &mut ws,
            request(vec![(STATE, state(&q)), (TASK, Value::from("jar"))]),
            &["observation.state", "value 4 is", "finite"],
        );
    }
}

#[test]
fn object_arrays_are_refused_unread() {
    let s = serve(None);
    let mut ws = raw(s.addr);
    // a pickled payload under an object dtype: refused by its dtype, never decoded
    let pickle = b"\x80\x04\x95cos\nsystem\n(S'echo pwned'\ntR.".to_vec();
    let Value::Map(mut m) = codec::ndarray(DType::U8, &[pickle.len()], pickle) else {
        unreachable!()
    };
    m[2].1 = Value::from("|O");
    refused(
        &mut ws,
        request(vec![(STATE, Value::Map(m)), (TASK, Value::from("jar"))]),
        &["observation.state", "object array", "refused"],
    );
    let Value::Map(mut m) = state(&[0.0; 12]) else {
        unreachable!()
    };
    m[2].1 = Value::from("|V48");
    refused(
        &mut ws,
        request(vec![(STATE, Value::Map(m)), (TASK, Value::from("jar"))]),
        &["void or complex"],
    );
}

#[test]
fn a_frame_over_the_limit_closes_that_connection_only() {
    let s = serve(None);
    let mut big = raw(s.addr);
    // 2 MiB against the 1 MiB limit (the 64 MiB case, with the server's memory
    // measured, is in the root crate's tests/remote_cli.rs)
    big.send(Message::binary(vec![0u8; 2 << 20])).ok();
    let mut text = None;
    while let Ok(m) = big.read() {
        if let Message::Text(t) = m {
            text = Some(t.as_str().to_string());
        }
    }
    let text = text.expect("no error frame before the close");
    assert!(text.contains("frame refused"), "{text}");
    let mut next = raw(s.addr);
    assert!(exchange(&mut next, good()).is_ok());
}

#[test]
fn several_clients_are_served_at_once() {
    let s = serve(None);
    let addr = s.addr;
    let threads: Vec<_> = (0..6)
        .map(|c| {
            std::thread::spawn(move || {
                let mut ws = raw(addr);
                for r in 0..10 {
                    let q: Vec<f32> = (0..12).map(|i| (c * 100 + r * 12 + i) as f32).collect();
                    let a = exchange(
                        &mut ws,
                        request(vec![(STATE, state(&q)), (TASK, Value::from("jar"))]),
                    )
                    .unwrap();
                    // each client gets its own state back, never another's
                    assert_eq!(&a[..12], &q[..]);
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
}

fn http_get(addr: SocketAddr, path: &str) -> String {
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(addr).unwrap();
    write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    out
}

#[test]
fn healthz_and_api_keys() {
    let s = serve(Some("s3cret"));
    let h = http_get(s.addr, "/healthz");
    assert!(h.starts_with("HTTP/1.1 200"), "{h}");
    assert!(http_get(s.addr, "/").starts_with("HTTP/1.1 400"));
    let mut cfg = ClientConfig::new(&format!("ws://{}", s.addr));
    for key in [None, Some("wrong")] {
        cfg.api_key = key.map(str::to_string);
        match Connection::open(&cfg) {
            Err(PolicyError::Remote { reason, message }) => {
                assert_eq!(reason, "refused");
                assert!(message.contains("401"), "{message}");
            }
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("key {key:?} was let in"),
        }
    }
    cfg.api_key = Some("s3cret".into());
    let mut p = RemotePolicy::probe(&cfg).unwrap();
    assert_eq!(p.chunk_shape(), (K, 12));
    let q: Vec<f32> = (0..12).map(|i| i as f32 * 2.0).collect();
    let mut obs = Observation::from_joint_state(q.clone(), 0);
    obs.instruction = "jar".into();
    let c = p.act(&obs).unwrap();
    assert_eq!(c.step(K - 1).unwrap(), &q[..]);
}

/// A fake server: sends `meta`, then answers every request with `reply`
/// (`None`: never answers).
fn fake(meta: Vec<u8>, reply: Option<Message>, close_after_meta: bool) -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(s) = s else { return };
            let (meta, reply) = (meta.clone(), reply.clone());
            std::thread::spawn(move || {
                let Ok(mut ws) = tungstenite::accept(s) else {
                    return;
                };
                let _ = ws.send(Message::binary(meta));
                if close_after_meta {
                    let _ = ws.close(None);
                    let _ = ws.flush();
                    std::thread::sleep(Duration::from_millis(200));
                    return;
                }
                while let Ok(m) = ws.read() {
                    if !m.is_binary() {
                        continue;
                    }
                    match &reply {
                        Some(r) => {
                            let _ = ws.send(r.clone());
                        }
                        None => std::thread::sleep(Duration::from_secs(3)),
                    }
                }
            });
        }
    });
    addr
}

fn act_against(addr: SocketAddr) -> PolicyError {
    let mut cfg = ClientConfig::new(&format!("ws://{addr}"));
    cfg.timeout = Duration::from_millis(300);
    let mut p = RemotePolicy::probe(&cfg).unwrap();
    let obs = Observation::from_joint_state(vec![0.0; 12], 0);
    p.act(&obs).expect_err("a bad server's reply was taken")
}

fn reason(e: &PolicyError) -> &str {
    match e {
        PolicyError::Remote { reason, .. } => reason,
        e => panic!("not a remote error: {e}"),
    }
}

#[test]
fn the_client_names_what_a_bad_server_did() {
    let meta = codec::encode(&metadata().to_value());
    let t0 = Instant::now();
    let e = act_against(fake(meta.clone(), None, false));
    assert_eq!(reason(&e), "timeout", "{e}");
    assert!(e.to_string().contains("300 ms"), "{e}");
    assert!(
        t0.elapsed() < Duration::from_secs(3),
        "the timeout did not end the wait"
    );
    let e = act_against(fake(meta.clone(), None, true));
    assert_eq!(reason(&e), "closed", "{e}");
    let e = act_against(fake(
        meta.clone(),
        Some(Message::binary(vec![0xc1, 1, 2])),
        false,
    ));
    assert_eq!(reason(&e), "bad_reply", "{e}");
    let wrong = protocol::reply_value(
        &haptic_policy::ActionChunk {
            chunk_len: K,
            action_dim: 6,
            actions: vec![0.0; K * 6],
        },
        1.0,
    );
    let e = act_against(fake(
        meta.clone(),
        Some(Message::binary(codec::encode(&wrong))),
        false,
    ));
    assert_eq!(reason(&e), "bad_actions", "{e}");
    assert!(e.to_string().contains("expected [5, 12]"), "{e}");
    let no_actions = codec::map(vec![("acts", Value::Nil)]);
    let e = act_against(fake(
        meta.clone(),
        Some(Message::binary(codec::encode(&no_actions))),
        false,
    ));
    assert_eq!(reason(&e), "bad_actions", "{e}");
    let e = act_against(fake(
        meta,
        Some(Message::text("Traceback: CUDA out of memory")),
        false,
    ));
    assert_eq!(reason(&e), "server_error", "{e}");
    assert!(e.to_string().contains("CUDA out of memory"), "{e}");
    // a server whose metadata frame is garbage fails the probe, by name
    let bad_meta = fake(vec![0x93, 1], None, false);
    match RemotePolicy::probe(&ClientConfig::new(&format!("ws://{bad_meta}"))) {
        Err(e) => assert_eq!(reason(&e), "bad_reply", "{e}"),
        Ok(_) => panic!("garbage metadata was accepted"),
    }
}

/// A model that continues a prefix in a way a test can read back: its chunk is the
/// prefix, then steps holding the state, with the delay and the guidance clip
/// written into the last step's first two values.
struct Continuing;

impl Policy for Continuing {
    fn inputs(&self) -> InputSpec {
        InputSpec::default()
    }

    fn chunk_shape(&self) -> (usize, usize) {
        (K, 12)
    }

    fn act(&mut self, obs: &Observation) -> haptic_policy::Result<ActionChunk> {
        Ok(ActionChunk {
            chunk_len: K,
            action_dim: 12,
            actions: obs.joint_state.repeat(K),
        })
    }

    fn continues_prefix(&self) -> bool {
        true
    }

    fn act_continuing(
        &mut self,
        obs: &Observation,
        prefix: &ChunkPrefix,
    ) -> haptic_policy::Result<ActionChunk> {
        let mut c = self.act(obs)?;
        c.actions[..prefix.actions.len()].copy_from_slice(&prefix.actions);
        let last = (K - 1) * 12;
        c.actions[last] = prefix.delay as f32;
        c.actions[last + 1] = prefix.max_guidance;
        Ok(c)
    }

    fn reset(&mut self) {}
}

fn rtc_metadata() -> Metadata {
    Metadata {
        real_time_chunking: true,
        ..metadata()
    }
}

/// A jar observation holding every joint at 0.5, and a two-step prefix of 7s with
/// delay 2 and guidance clip `max_guidance`.
fn jar_and_prefix(max_guidance: f32) -> (Observation, ChunkPrefix) {
    let mut obs = Observation::from_joint_state(vec![0.5; 12], 0);
    obs.instruction = "jar".into();
    let prefix = ChunkPrefix {
        actions: vec![7.0; 24],
        action_dim: 12,
        delay: 2,
        max_guidance,
    };
    (obs, prefix)
}

fn with_prefix(steps: usize, extra: Vec<(&str, Value)>) -> Vec<u8> {
    let q: Vec<f32> = (0..12).map(|i| i as f32).collect();
    let prefix: Vec<f32> = (0..steps * 12).map(|i| 100.0 + i as f32).collect();
    let mut e = vec![
        (STATE, state(&q)),
        (TASK, Value::from("jar")),
        (PREFIX, codec::f32_array(&[steps, 12], &prefix)),
    ];
    e.extend(extra);
    request(e)
}

#[test]
fn a_prefix_reaches_a_model_that_continues_one() {
    let s = serve_model(None, Box::new(Continuing), rtc_metadata());
    let mut ws = raw_expecting(s.addr, &rtc_metadata());
    let a = exchange(&mut ws, with_prefix(2, vec![(DELAY, Value::from(1u64))])).unwrap();
    let prefix: Vec<f32> = (0..24).map(|i| 100.0 + i as f32).collect();
    assert_eq!(
        &a[..24],
        &prefix[..],
        "the chunk starts with the sent prefix"
    );
    assert_eq!(
        &a[24..36],
        &(0..12).map(|i| i as f32).collect::<Vec<_>>()[..]
    );
    let last = (K - 1) * 12;
    assert_eq!(a[last], 1.0, "inference_delay");
    assert_eq!(
        a[last + 1],
        haptic_policy::rtc::MAX_GUIDANCE,
        "the paper's β when absent"
    );
    let a = exchange(
        &mut ws,
        with_prefix(
            3,
            vec![(DELAY, Value::from(3u64)), (MAX_GUIDANCE, Value::F64(10.0))],
        ),
    )
    .unwrap();
    assert_eq!((a[last], a[last + 1]), (3.0, 10.0));
    // without the keys the same server answers as `act`
    assert_eq!(exchange(&mut ws, good()).unwrap()[..12], a[36..48]);

    // the client: the metadata says the server continues prefixes, and the prefix
    // goes over the wire
    let mut p = RemotePolicy::probe(&ClientConfig::new(&format!("ws://{}", s.addr))).unwrap();
    assert!(p.continues_prefix());
    let (obs, sent) = jar_and_prefix(0.0);
    let c = p.act_continuing(&obs, &sent).unwrap();
    assert_eq!(&c.actions[..24], &sent.actions[..]);
    assert_eq!((c.actions[last], c.actions[last + 1]), (2.0, 0.0));
    assert_eq!(p.act(&obs).unwrap().actions[..24], [0.5; 24]);
}

#[test]
fn bad_prefixes_are_named_and_refused_where_none_is_read() {
    let s = serve_model(None, Box::new(Continuing), rtc_metadata());
    let mut ws = raw_expecting(s.addr, &rtc_metadata());
    let q = [0.0f32; 12];
    refused(
        &mut ws,
        with_prefix(2, vec![]),
        &["inference_delay", "missing"],
    );
    refused(
        &mut ws,
        with_prefix(2, vec![(DELAY, Value::from(3u64))]),
        &["inference_delay", "3", "from 0 to the prefix's 2 steps"],
    );
    refused(
        &mut ws,
        with_prefix(2, vec![(DELAY, Value::from(-1i64))]),
        &["inference_delay", "-1"],
    );
    refused(
        &mut ws,
        with_prefix(K + 1, vec![(DELAY, Value::from(0u64))]),
        &["prev_chunk_left_over", "[6, 12]", "at most 5 steps"],
    );
    refused(
        &mut ws,
        request(vec![
            (STATE, state(&q)),
            (TASK, Value::from("jar")),
            (PREFIX, codec::f32_array(&[24], &[0.0; 24])),
            (DELAY, Value::from(0u64)),
        ]),
        &["prev_chunk_left_over", "shape [24]", "(steps, 12)"],
    );
    let mut nan = [0.0f32; 24];
    nan[13] = f32::NAN;
    refused(
        &mut ws,
        request(vec![
            (STATE, state(&q)),
            (TASK, Value::from("jar")),
            (PREFIX, codec::f32_array(&[2, 12], &nan)),
            (DELAY, Value::from(0u64)),
        ]),
        &["prev_chunk_left_over", "value 13 is NaN"],
    );
    for g in [Value::F64(-1.0), Value::F64(f64::NAN), Value::from("five")] {
        refused(
            &mut ws,
            with_prefix(
                2,
                vec![(DELAY, Value::from(0u64)), (MAX_GUIDANCE, g.clone())],
            ),
            &["max_guidance_weight", "a finite number >= 0"],
        );
    }
    refused(
        &mut ws,
        request(vec![
            (STATE, state(&q)),
            (TASK, Value::from("jar")),
            (DELAY, Value::from(0u64)),
        ]),
        &["inference_delay", "without `prev_chunk_left_over`"],
    );

    // a server whose model cannot continue a prefix says so rather than ignore it
    let hold = serve(None);
    let mut ws = raw(hold.addr);
    refused(
        &mut ws,
        with_prefix(2, vec![(DELAY, Value::from(0u64))]),
        &[
            "prev_chunk_left_over",
            "does not continue a prefix",
            "real_time_chunking: false",
        ],
    );
    let mut p = RemotePolicy::probe(&ClientConfig::new(&format!("ws://{}", hold.addr))).unwrap();
    assert!(!p.continues_prefix(), "openpi servers advertise nothing");
    let (obs, sent) = jar_and_prefix(5.0);
    assert_eq!(
        p.act_continuing(&obs, &sent).unwrap().actions[..24],
        [0.5; 24],
        "the client sends no prefix to a server that reads none"
    );
}

#[test]
fn metadata_says_whether_the_model_continues_a_prefix() {
    for m in [metadata(), rtc_metadata()] {
        assert_eq!(Metadata::from_value(&m.to_value()).unwrap(), m);
    }
    // an openpi server sends no such key: taken as no
    let Value::Map(mut entries) = rtc_metadata().to_value() else {
        unreachable!()
    };
    entries.retain(|(k, _)| codec::key_name(k).as_deref() != Some(protocol::RTC));
    let plain = Metadata::from_value(&Value::Map(entries.clone())).unwrap();
    assert!(!plain.real_time_chunking);
    entries.push((Value::from(protocol::RTC), Value::from("yes")));
    let e = Metadata::from_value(&Value::Map(entries)).unwrap_err();
    assert_eq!(e.key, "real_time_chunking", "{e}");
    assert!(e.message.contains("expected a boolean"), "{e}");
}
