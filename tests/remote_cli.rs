//! `serve` and `eval --policy ws://…` end to end: PyPI's openpi-client against our
//! server, our evaluation against a Python server written with openpi-client's
//! msgpack helpers, a 64 MiB frame against the server's memory, a misbehaving server
//! against the evaluation, real-time chunking over the wire against the same model
//! in process, Ctrl-C, and the loopback bench.

// tests: a failed unwrap is a failed test (the helpers below are not #[test] fns)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use haptic_policy::{FlowModel, ModelConfig, ObsMode, PolicyKind};
use haptic_remote::codec::{self, NdArray};
use haptic_remote::protocol::{self, STATE, TASK};
use tungstenite::Message;

const BIN: &str = env!("CARGO_BIN_EXE_haptic-twin");

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("haptic-twin-remote-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An untrained state-mode baseline (default size): these tests are about the
/// protocol, and an untrained model's chunks are finite all the same.
fn checkpoint(dir: &Path) -> PathBuf {
    let cfg = ModelConfig::so101(PolicyKind::Baseline, ObsMode::State);
    let (model, params) = FlowModel::init(&cfg, 7).unwrap();
    let p = dir.join("baseline.safetensors");
    haptic_policy::save_model(&p, &model, &params, None).unwrap();
    p
}

/// [`checkpoint`] with its zero-initialised layers (adaLN-Zero's modulation, the
/// output) drawn at random, so that its chunks depend on the observation and on the
/// flow: an untrained model's velocity is zero and its chunk the starting noise.
fn reactive_checkpoint(dir: &Path) -> PathBuf {
    let cfg = ModelConfig::so101(PolicyKind::Baseline, ObsMode::State);
    let (model, params) = FlowModel::init(&cfg, 7).unwrap();
    // seeded, so every run (and every machine) gets the same checkpoint: candle's
    // `Tensor::randn` draws from an unseeded generator, and one draw in a CI run
    // drove the arm into the jar within a chunk
    let mut rng = haptic_policy::SeededRng::new(11);
    let mut woken = 0;
    for (_, var) in params.vars() {
        let t = var.as_tensor();
        let size: f32 = t.abs().unwrap().sum_all().unwrap().to_scalar().unwrap();
        if size == 0.0 {
            let v: Vec<f32> = rng
                .normal_vec(t.elem_count())
                .iter()
                .map(|x| x * 0.02)
                .collect();
            let r = candle_core::Tensor::from_vec(v, t.shape(), t.device()).unwrap();
            var.set(&r).unwrap();
            woken += 1;
        }
    }
    assert!(
        woken > 0,
        "no zero-initialised layer in {:?}",
        params.names()
    );
    let p = dir.join("reactive.safetensors");
    haptic_policy::save_model(&p, &model, &params, None).unwrap();
    p
}

/// The jar task with a 2 s time limit: a hold-still policy's trial then ends
/// (as `timeout`) after 60 control ticks instead of 900.
fn short_jar(dir: &Path) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/jar.toml")).unwrap();
    assert!(text.contains("time_limit_s = 30"));
    let p = dir.join("jar.toml");
    std::fs::write(&p, text.replace("time_limit_s = 30", "time_limit_s = 2")).unwrap();
    p
}

/// `.venv/bin/python` when it has openpi-client; otherwise says SKIP (and fails
/// under CI, which must run these checks).
fn python(check: &str) -> Option<PathBuf> {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let ok = py.is_file()
        && Command::new(&py)
            .args([
                "-c",
                "import openpi_client.websocket_client_policy, websockets",
            ])
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        return Some(py);
    }
    let msg = format!(
        "SKIP ({check}): .venv/bin/python with openpi-client is missing; scripts/setup-python.sh installs it"
    );
    if std::env::var_os("CI").is_some() {
        panic!("{msg}; CI must run this check");
    }
    eprintln!("{msg}");
    None
}

/// A child process killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `haptic-twin serve --port 0 …` and reads the address it prints.
fn serve(ckpt: &Path, extra: &[&str]) -> (Proc, SocketAddr) {
    let mut child = Command::new(BIN)
        .arg("serve")
        .arg("--policy")
        .arg(ckpt)
        .args(["--port", "0"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .split("ws://")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .unwrap_or_else(|| panic!("no address in `{line}`"))
        .parse()
        .unwrap();
    (Proc(child), addr)
}

#[test]
fn openpi_client_reads_metadata_gets_actions_and_needs_the_key() {
    let Some(py) = python("openpi-client against serve") else {
        return;
    };
    let d = tmp("openpi");
    let ckpt = checkpoint(&d);
    std::fs::write(d.join("key"), "k-123\n").unwrap();
    let (_srv, addr) = serve(&ckpt, &["--api-key-file", d.join("key").to_str().unwrap()]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/openpi_client_check.py");
    let o = Command::new(py)
        .arg(script)
        .args([
            addr.ip().to_string(),
            addr.port().to_string(),
            "k-123".into(),
        ])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("actions (50, 12) float32"), "{out}");
    assert!(
        out.contains("real-time chunking: a chunk continuing 20 queued actions"),
        "{out}"
    );
    assert!(out.contains("key None: refused with HTTP 401"), "{out}");
    assert!(out.contains("openpi-client check: ok"), "{out}");
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn eval_scores_a_python_server_like_a_checkpoint() {
    let Some(py) = python("eval against a Python hold-still server") else {
        return;
    };
    let d = tmp("hold");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/hold_server.py");
    let mut child = Command::new(py)
        .arg(script)
        .args(["0", "10"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let _srv = Proc(child);
    let port = line.trim().strip_prefix("PORT ").expect(&line).to_string();
    // --rtc asked for, but an openpi server continues no prefix: merged, and said
    let policy = format!("hold=ws://127.0.0.1:{port}");
    let (out, j) = async_eval(&policy, &["--rtc"], &d, "report");
    let notes = j["notes"].to_string();
    assert!(
        notes.contains("`hold` cannot continue a prefix") && notes.contains("merged"),
        "{notes}"
    );
    let trials = j["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2);
    for (i, t) in trials.iter().enumerate() {
        assert_eq!(t["policy"], "hold");
        assert_eq!(t["seed"], i as u64, "paired seeds 0, 1");
        // the arms held still: the jar never moved, the time limit ended the trial
        assert_eq!(t["failure"], "timeout", "{t}");
        assert!(t["chunks"].as_u64().unwrap() >= 6, "{t}");
        let rt = &t["round_trip_ms"];
        assert_eq!(rt["requests"], t["chunks"], "{t}");
        assert!(rt["mean_ms"].as_f64().unwrap() > 0.0, "{t}");
        assert_eq!(rt["simulated_ms"], 100.0);
    }
    let csv = std::fs::read_to_string(out.join("trials.csv")).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .ends_with("latency_ms,round_trip_mean_ms,round_trip_max_ms")
    );
    assert_eq!(csv.lines().count(), 3);
    for f in ["report.md", "table.csv", "junit.xml", "success_rate.png"] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
}

/// `eval --mode async --latency-ms 100` on two short jar trials into `dir/name`:
/// that folder and its report.
fn async_eval(
    policy: &str,
    extra: &[&str],
    dir: &Path,
    name: &str,
) -> (PathBuf, serde_json::Value) {
    let out = dir.join(name);
    let o = Command::new(BIN)
        .args(["eval", "--policy", policy])
        .arg("--scenario")
        .arg(short_jar(dir))
        .args(["--trials", "2", "--jobs", "2", "--mode", "async"])
        .args(["--latency-ms", "100"])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j = report(&out);
    (out, j)
}

/// [`async_eval`]'s qpos digest per trial, for a policy that continues prefixes.
fn async_digests(policy: &str, extra: &[&str], dir: &Path, name: &str) -> Vec<String> {
    let (_, j) = async_eval(policy, extra, dir, name);
    assert!(
        !j["notes"].to_string().contains("cannot continue"),
        "{}",
        j["notes"]
    );
    j["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            assert!(t["chunks"].as_u64().unwrap() >= 2, "{t}");
            t["qpos_hash"].as_str().unwrap().to_string()
        })
        .collect()
}

#[test]
fn real_time_chunking_over_the_wire_is_the_checkpoint_in_process() {
    let d = tmp("rtc");
    let ckpt = reactive_checkpoint(&d);
    // deterministic sampling on both sides, so the chunks can be compared bit for bit
    let (_srv, addr) = serve(&ckpt, &["--noise-scale", "0"]);
    let meta =
        haptic_remote::Connection::open(&haptic_remote::ClientConfig::new(&format!("ws://{addr}")))
            .unwrap()
            .meta
            .clone();
    assert!(meta.real_time_chunking, "a checkpoint continues prefixes");
    let remote = format!("m=ws://{addr}");
    let local = format!("m={}", ckpt.display());
    let zero = ["--noise-scale", "0"];
    let rtc_remote = async_digests(&remote, &["--rtc"], &d, "rtc-remote");
    let rtc_local = async_digests(&local, &["--rtc", zero[0], zero[1]], &d, "rtc-local");
    assert_eq!(
        rtc_remote, rtc_local,
        "the server continued the prefix as in process"
    );
    let merged = async_digests(&remote, &[], &d, "merge-remote");
    for (r, m) in rtc_remote.iter().zip(&merged) {
        assert_ne!(r, m, "with --rtc the trials must differ from the merge");
    }
    let guided_less = async_digests(&remote, &["--rtc", "--rtc-guidance", "0"], &d, "b0");
    assert_eq!(
        guided_less,
        async_digests(
            &local,
            &["--rtc", "--rtc-guidance", "0", zero[0], zero[1]],
            &d,
            "b0-local"
        ),
        "the guidance clip travels with the prefix"
    );
    assert_ne!(guided_less, rtc_remote);
}

fn peak_rss_kib(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap()
}

/// The task object's pose (and no carton lid), in `observation.environment_state`'s layout.
fn object_pose() -> Vec<f32> {
    let mut v = vec![0.0; haptic_policy::observation::ENV_STATE_DIM];
    v[..7].copy_from_slice(&[0.3, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0]);
    v
}

fn good_request() -> Vec<u8> {
    codec::encode(&codec::map(vec![
        (STATE, codec::f32_array(&[12], &[0.0; 12])),
        (
            "observation.environment_state",
            codec::f32_array(&[haptic_policy::observation::ENV_STATE_DIM], &object_pose()),
        ),
        (TASK, rmpv::Value::from("jar")),
    ]))
}

fn client(addr: SocketAddr) -> tungstenite::WebSocket<TcpStream> {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let (mut ws, _) = tungstenite::client::client(format!("ws://{addr}/"), s).unwrap();
    assert!(ws.read().unwrap().is_binary(), "no metadata frame");
    ws
}

fn served(addr: SocketAddr) -> bool {
    let mut ws = client(addr);
    ws.send(Message::binary(good_request())).unwrap();
    match ws.read().unwrap() {
        Message::Binary(b) => {
            let v = codec::decode(&b).unwrap();
            protocol::reply_chunk(&v, 50, 12)
                .unwrap()
                .actions
                .iter()
                .all(|x| x.is_finite())
        }
        m => panic!("{m:?}"),
    }
}

#[test]
fn a_64_mib_frame_is_refused_without_buffering_and_the_next_client_is_served() {
    let d = tmp("big");
    let (srv, addr) = serve(&checkpoint(&d), &["--max-frame-mib", "16"]);
    assert!(served(addr));
    let before = peak_rss_kib(srv.0.id());
    let mut ws = client(addr);
    let sent = ws.send(Message::binary(vec![7u8; 64 << 20]));
    // the server answers on the error channel and closes; depending on how much of
    // the 64 MiB it had drained, the close may reach us as a reset instead
    let mut text = String::new();
    while let Ok(m) = ws.read() {
        if let Message::Text(t) = m {
            text = t.as_str().to_string();
        }
    }
    assert!(text.is_empty() || text.contains("frame refused"), "{text}");
    eprintln!("64 MiB frame: send {sent:?}, error frame `{text}`");
    assert!(
        served(addr),
        "the server stopped serving after the big frame"
    );
    let after = peak_rss_kib(srv.0.id());
    // a server that buffered the frame would have grown by 64 MiB or more; the
    // 16 MiB bound leaves room for allocator noise without letting that through.
    // VmHWM can read lower later: the server hands freed pages back when its last
    // client leaves (madvise), which the kernel's high-water mark does not see,
    // while a 64 MiB buffer is an mmap whose unmapping it does.
    assert!(
        after.saturating_sub(before) < 16 * 1024,
        "peak RSS grew from {before} KiB to {after} KiB"
    );
}

/// A server of the protocol written here: connection 0 (the evaluation's probe)
/// gets the metadata, connection 1 never answers, later ones get hold-still chunks.
fn misbehaving_server() -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    let n = Arc::new(AtomicUsize::new(0));
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(s) = s else { return };
            let i = n.fetch_add(1, Ordering::SeqCst);
            std::thread::spawn(move || {
                let Ok(mut ws) = tungstenite::accept(s) else {
                    return;
                };
                let meta = codec::map(vec![
                    ("chunk_len", rmpv::Value::from(10)),
                    ("action_dim", rmpv::Value::from(12)),
                    (
                        "observation_keys",
                        rmpv::Value::Array(vec![STATE.into(), TASK.into()]),
                    ),
                ]);
                let _ = ws.send(Message::binary(codec::encode(&meta)));
                while let Ok(m) = ws.read() {
                    let Message::Binary(b) = m else { continue };
                    if i == 1 {
                        std::thread::sleep(Duration::from_secs(5));
                        return;
                    }
                    let v = codec::decode(&b).unwrap();
                    let q =
                        NdArray::from_value(codec::get(v.as_map().unwrap(), STATE).unwrap(), STATE)
                            .unwrap()
                            .to_f32(STATE)
                            .unwrap();
                    let chunk = haptic_policy::ActionChunk {
                        chunk_len: 10,
                        action_dim: 12,
                        actions: q.repeat(10),
                    };
                    let _ = ws.send(Message::binary(codec::encode(&protocol::reply_value(
                        &chunk, 0.1,
                    ))));
                }
            });
        }
    });
    addr
}

#[test]
fn a_stalled_server_fails_its_trial_by_name_and_the_evaluation_goes_on() {
    let d = tmp("stall");
    let addr = misbehaving_server();
    let out = d.join("report");
    let t0 = Instant::now();
    let o = Command::new(BIN)
        .args(["eval", "--policy", &format!("ws://{addr}")])
        .arg("--scenario")
        .arg(short_jar(&d))
        .args(["--trials", "2", "--jobs", "1", "--policy-timeout-ms", "300"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j = report(&out);
    let t = j["trials"].as_array().unwrap();
    assert_eq!(t.len(), 2, "the report keeps every trial");
    assert_eq!(t[0]["failure"], "policy_error", "{}", t[0]);
    let r = t[0]["reason"].as_str().unwrap();
    assert!(
        r.starts_with("policy_error: timeout") && r.contains("300 ms"),
        "{r}"
    );
    assert_eq!(t[1]["failure"], "timeout", "{}", t[1]);
    assert!(t[1]["round_trip_ms"]["requests"].as_u64().unwrap() >= 6);
    let policy_errors = j["cells"][0]["failures"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f[0] == "policy_error")
        .map(|f| f[1].clone());
    assert_eq!(policy_errors, Some(serde_json::json!(1)), "{}", j["cells"]);
    assert!(t0.elapsed() < Duration::from_secs(60));
}

#[test]
fn ctrl_c_stops_the_server_cleanly_and_healthz_answers() {
    let d = tmp("ctrlc");
    let (mut srv, addr) = serve(&checkpoint(&d), &[]);
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(addr).unwrap();
    write!(s, "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut h = String::new();
    s.read_to_string(&mut h).unwrap();
    assert!(h.starts_with("HTTP/1.1 200"), "{h}");
    // a connected, idle client must not hold the shutdown up
    let _idle = client(addr);
    let st = Command::new("kill")
        .args(["-INT", &srv.0.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = srv.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "serve did not stop on Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{status:?}");
}

#[test]
fn serve_bench_prints_the_round_trip_ratio() {
    let o = Command::new(BIN)
        .args(["serve-bench", "--requests", "5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let ratio: f64 = out
        .split("ratio ")
        .nth(1)
        .and_then(|r| r.split('x').next())
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("no ratio in `{out}`"));
    // a round trip contains the inference it times
    assert!(ratio >= 1.0, "{out}");
}

#[test]
fn the_lerobot_example_server_speaks_the_protocol() {
    let Some(py) = python("examples/lerobot_policy_server.py wire check") else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let help = Command::new(&py)
        .arg(root.join("examples/lerobot_policy_server.py"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--checkpoint"));
    let o = Command::new(&py)
        .arg(root.join("tests/python/example_server_check.py"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && out.contains("example server check: ok"),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
