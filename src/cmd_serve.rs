//! `haptic-twin serve`: a checkpoint behind the openpi WebSocket protocol
//! (`haptic_remote`), `serve-bench`: its loopback overhead, and the remote side of
//! `eval --policy ws://…`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use haptic_eval::{PolicyMaker, PolicySpec};
use haptic_policy::{
    FlowModel, FlowPolicy, JOINT_NAMES, ModelConfig, ObsMode, Observation, Policy, PolicyKind,
};
use haptic_remote::protocol::{ENV_STATE, IMAGES, STATE, TACTILE, TASK};
use haptic_remote::{ClientConfig, Connection, Metadata, RemotePolicy, ServeConfig, Server};

/// `haptic-twin serve`.
#[derive(Args)]
pub struct ServeArgs {
    /// The checkpoint to serve (any `eval` SPEC but `expert`; a LABEL= is ignored).
    #[arg(long)]
    pub policy: String,
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Port (0: any free port; the address is printed).
    #[arg(long, default_value_t = 8000)]
    pub port: u16,
    /// File holding the API key clients must send (`Authorization: Api-Key KEY`).
    #[arg(long)]
    pub api_key_file: Option<PathBuf>,
    /// Largest WebSocket frame and message accepted (MiB).
    #[arg(long, default_value_t = 16)]
    pub max_frame_mib: usize,
    /// Connections open at once (handshaking ones included); one more is answered
    /// HTTP 503 without being read.
    #[arg(long, default_value_t = 64)]
    pub max_clients: usize,
    /// Seconds a new connection has to send its request head and finish the handshake.
    #[arg(long, default_value_t = 10.0)]
    pub handshake_timeout_s: f64,
    /// Seconds a client may wait between requests before the server closes the
    /// connection (close code 1001 with the reason).
    #[arg(long, default_value_t = 300.0)]
    pub idle_timeout_s: f64,
    /// Seed of the model's sampling noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scale of the sampler's starting noise (default: the checkpoint's).
    #[arg(long, allow_negative_numbers = true)]
    pub noise_scale: Option<f32>,
}

/// Hands the pages that exited client threads freed back to the system: mimalloc
/// keeps them for reuse and purges them only when some thread allocates again, so
/// an idle server would otherwise hold its high-water mark (measured: 132 MB after
/// 64 clients, against 52 MB before them).
fn return_freed_memory() {
    // SAFETY: mi_collect only walks the allocator's own structures; `force` also
    // collects the segments of threads that have exited (from the main thread).
    unsafe { libmimalloc_sys::mi_collect(true) }
}

/// A positive, finite number of seconds given to `flag`.
fn seconds(flag: &str, s: f64) -> Result<Duration> {
    if !(s.is_finite() && s > 0.0 && s < 1e9) {
        bail!("{flag} {s}: give a positive number of seconds");
    }
    Ok(Duration::from_secs_f64(s))
}

/// `haptic-twin serve-bench`.
#[derive(Args)]
pub struct ServeBenchArgs {
    /// Checkpoint to time (default: an untrained state-mode baseline of the default
    /// size: inference cost does not depend on the weights' values).
    #[arg(long)]
    pub policy: Option<String>,
    /// Timed requests (after 3 warm-up ones).
    #[arg(long, default_value_t = 50)]
    pub requests: usize,
}

/// Reads an API key file (first line, trimmed); an empty key is an error.
pub fn read_key(path: &Path) -> Result<String> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--api-key-file {}", path.display()))?;
    let key = text.lines().next().unwrap_or("").trim().to_string();
    if key.is_empty() {
        bail!("--api-key-file {}: the file holds no key", path.display());
    }
    Ok(key)
}

/// The checkpoint folder of a SPEC (`LABEL=` dropped); the expert and remote
/// policies cannot be served.
fn checkpoint_of(spec: &str) -> Result<PathBuf> {
    let spec = spec.split_once('=').map_or(spec, |(_, s)| s).trim();
    if spec == "expert" {
        bail!(
            "--policy expert: the scripted expert reads the twin's internal state and cannot be served; give a checkpoint"
        );
    }
    if spec.contains("://") {
        bail!("--policy {spec}: serve a checkpoint, not another server");
    }
    let p = PathBuf::from(spec);
    if !p.exists() {
        bail!("--policy {spec}: no such checkpoint (a NAME.safetensors file or a folder)");
    }
    Ok(p)
}

/// The metadata frame for a model: its shapes, the keys it needs, the cameras at
/// the size `eval` renders them, its tasks with their scenario instructions.
pub fn metadata(policy: &FlowPolicy, source: &str) -> Metadata {
    let cfg = policy.model().config();
    let inputs = policy.inputs();
    let mut keys = vec![STATE.to_string()];
    if inputs.object_pose {
        keys.push(ENV_STATE.into());
    }
    if inputs.tactile {
        keys.push(TACTILE.into());
    }
    let (w, h) = haptic_eval::runner::CAMERA_SIZE;
    let cameras: Vec<(String, usize, usize)> = if inputs.images {
        cfg.cameras
            .iter()
            .map(|c| (c.clone(), h as usize, w as usize))
            .collect()
    } else {
        vec![]
    };
    keys.extend(cameras.iter().map(|(c, _, _)| format!("{IMAGES}{c}")));
    keys.push(TASK.into());
    let tasks = cfg
        .tasks
        .iter()
        .map(|t| {
            haptic_tasks::scenario::Scenario::resolve(&t.name)
                .map(|s| s.instruction)
                .unwrap_or_else(|_| t.name.clone())
        })
        .collect();
    Metadata {
        chunk_len: cfg.chunk_len,
        action_dim: cfg.action_dim,
        state_dim: cfg.state_dim(),
        joint_names: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
        observation_keys: keys,
        cameras,
        environment_dim: inputs.object_pose.then_some(cfg.object_dim),
        tasks,
        task_names: cfg.tasks.iter().map(|t| t.name.clone()).collect(),
        model: vec![
            ("kind".into(), format!("{:?}", cfg.kind).to_lowercase()),
            (
                "obs_mode".into(),
                format!("{:?}", cfg.obs_mode).to_lowercase(),
            ),
            ("checkpoint".into(), source.into()),
            (
                "server".into(),
                format!("haptic-twin {}", env!("CARGO_PKG_VERSION")),
            ),
        ],
        real_time_chunking: policy.continues_prefix(),
    }
}

fn load(spec: &str, seed: u64) -> Result<(FlowPolicy, Metadata)> {
    let dir = checkpoint_of(spec)?;
    let policy = FlowPolicy::from_checkpoint(&dir, seed)
        .with_context(|| format!("--policy {}", dir.display()))?;
    let meta = metadata(&policy, &dir.display().to_string());
    Ok((policy, meta))
}

/// Runs `serve` until Ctrl-C.
pub fn run(a: &ServeArgs) -> Result<()> {
    let (mut policy, meta) = load(&a.policy, a.seed)?;
    if let Some(ns) = a.noise_scale {
        policy.set_noise_scale(ns)?;
    }
    let api_key = a.api_key_file.as_deref().map(read_key).transpose()?;
    if a.max_frame_mib == 0 {
        bail!("--max-frame-mib must be at least 1");
    }
    if a.max_clients == 0 {
        bail!("--max-clients must be at least 1");
    }
    let cfg = ServeConfig {
        addr: format!("{}:{}", a.host, a.port),
        api_key,
        max_frame_bytes: a.max_frame_mib << 20,
        max_clients: a.max_clients,
        handshake_timeout: seconds("--handshake-timeout-s", a.handshake_timeout_s)?,
        idle_timeout: seconds("--idle-timeout-s", a.idle_timeout_s)?,
        on_idle: Some(return_freed_memory),
    };
    let keyed = cfg.api_key.is_some();
    let server = Server::bind(cfg, Box::new(policy), meta.clone())?;
    let addr = server.local_addr()?;
    let stop = server.shutdown_flag();
    ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
        .context("cannot install the Ctrl-C handler")?;
    say!(
        "haptic-twin serve: listening on ws://{addr} (health: http://{addr}/healthz); {} model, K = {}, keys {}{}; Ctrl-C stops",
        meta.model
            .iter()
            .find(|(k, _)| k == "kind")
            .map_or("", |(_, v)| v),
        meta.chunk_len,
        meta.observation_keys.join(", "),
        if keyed { "; API key required" } else { "" }
    );
    server.run()?;
    eprintln!("haptic-twin serve: stopped");
    Ok(())
}

/// An `eval` policy for `ws://…`: the server is probed now (a server that is down
/// fails before any trial); each trial opens its own connection.
pub fn remote_spec(text: &str, api_key: Option<&str>, timeout_ms: u64) -> Result<PolicySpec> {
    let (label, url) = match text.split_once('=') {
        Some((l, u)) if !l.contains("://") => (Some(l.trim().to_string()), u.trim()),
        _ => (None, text.trim()),
    };
    if timeout_ms == 0 {
        bail!("--policy-timeout-ms must be at least 1");
    }
    let mut cfg = ClientConfig::new(url);
    cfg.api_key = api_key.map(str::to_string);
    cfg.timeout = Duration::from_millis(timeout_ms);
    let probe = RemotePolicy::probe(&cfg).with_context(|| format!("--policy {url}"))?;
    let meta = probe.metadata().clone();
    eprintln!(
        "{url}: K = {}, {} values per action, keys {}",
        meta.chunk_len,
        meta.action_dim,
        meta.observation_keys.join(", ")
    );
    let label = label.unwrap_or_else(|| {
        url.trim_start_matches("ws://")
            .trim_end_matches('/')
            .to_string()
    });
    let make = move |_seed: u64| -> haptic_eval::Result<Box<dyn Policy>> {
        Ok(Box::new(RemotePolicy::with_metadata(&cfg, meta.clone())))
    };
    Ok(PolicySpec::custom(
        &label,
        PolicyMaker::new(None, Arc::new(make))
            .into_remote()
            .with_source(url),
    ))
}

fn median(v: &mut [f64]) -> f64 {
    haptic_common::stats::median(v).unwrap_or(f64::NAN)
}

/// Runs `serve-bench`: the loopback round trip of one request against the model's
/// own inference time (the server's `server_timing.infer_ms` for the same request),
/// printed as a ratio.
pub fn bench(a: &ServeBenchArgs) -> Result<()> {
    if a.requests == 0 {
        bail!("--requests must be at least 1");
    }
    let (policy, meta) = match &a.policy {
        Some(spec) => load(spec, 0)?,
        None => {
            let cfg = ModelConfig::so101(PolicyKind::Baseline, ObsMode::State);
            let (model, params) = FlowModel::init(&cfg, 0)?;
            let policy = FlowPolicy::new(model, params, 0);
            let meta = metadata(&policy, "untrained state-mode baseline");
            (policy, meta)
        }
    };
    let server = Server::bind(
        ServeConfig {
            addr: "127.0.0.1:0".into(),
            ..ServeConfig::default()
        },
        Box::new(policy),
        meta.clone(),
    )?;
    let addr = server.local_addr()?;
    let stop = server.shutdown_flag();
    let thread = std::thread::spawn(move || server.run());
    let result = (|| -> Result<(f64, f64)> {
        let mut c = Connection::open(&ClientConfig::new(&format!("ws://{addr}")))?;
        let mut obs = Observation::from_joint_state(
            vec![
                0.0, -30.0, 30.0, 0.0, 0.0, 50.0, 0.0, -30.0, 30.0, 0.0, 0.0, 50.0,
            ],
            0,
        );
        // the object's pose and no carton lid, as long as the model reads it
        let mut env = vec![0.0f32; meta.environment_dim.unwrap_or(7).max(7)];
        env[..7].copy_from_slice(&[0.3, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0]);
        obs.object_pose = Some(env);
        obs.tactile = Some(Default::default());
        obs.instruction = meta.tasks.first().cloned().unwrap_or_default();
        let inputs = c.meta.inputs();
        if inputs.images {
            bail!("serve-bench times state-mode models (an images model needs camera frames)");
        }
        let (mut rt, mut inf) = (vec![], vec![]);
        for i in 0..a.requests + 3 {
            let frame = haptic_remote::codec::encode(&haptic_remote::protocol::observation_value(
                &obs, inputs,
            ));
            let t0 = Instant::now();
            let reply = c.round_trip(frame)?;
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            let v = haptic_remote::codec::decode(&reply)?;
            let infer = haptic_remote::protocol::reply_infer_ms(&v)
                .context("the reply has no server_timing.infer_ms")?;
            if i >= 3 {
                rt.push(ms);
                inf.push(infer);
            }
        }
        Ok((median(&mut rt), median(&mut inf)))
    })();
    stop.store(true, Ordering::SeqCst);
    let _ = thread.join();
    let (rt, inf) = result?;
    say!(
        "loopback round trip (median of {}): {rt:.3} ms; model inference: {inf:.3} ms; protocol overhead {:.3} ms; ratio {:.3}x (goal <= 1.5x)",
        a.requests,
        rt - inf,
        rt / inf.max(1e-9)
    );
    Ok(())
}
