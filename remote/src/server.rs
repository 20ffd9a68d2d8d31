//! The policy server: one inference thread that owns the model, one thread per client.
//!
//! On connect the server sends the metadata frame; then each binary frame (a msgpack
//! request) gets a binary reply or, for any bad request, a text frame naming what
//! is wrong, and the connection goes on. `GET /healthz` on the same port answers
//! 200. With an API key, the WebSocket handshake must carry
//! `Authorization: Api-Key <key>` (openpi-client's header) or it is refused with
//! HTTP 401. Frames and messages over the size limit are refused by the WebSocket
//! layer from their header, before their payload is read; that connection is then
//! closed (its stream cannot be resynchronised) and the server goes on.
//!
//! Under load: at most `max_clients` connections are open at once (counted from
//! `accept`, so sockets that never finish a handshake count too); one more is answered
//! HTTP 503 by the accepting thread itself, without a thread of its own. A client gets
//! `handshake_timeout` to send its request head and `idle_timeout` between requests,
//! then a close frame. Memory is bounded overall: the model runs on the one inference
//! thread, so its buffers are allocated once and reused (when each client thread ran
//! the model, every thread's allocator heap grew to the model's working set: 64
//! clients took the server from 50 to 470 MB); a connection holds its frames (at most
//! `max_frame_bytes` each way), its WebSocket buffers and a 1 MiB thread stack.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use haptic_policy::{ActionChunk, ChunkPrefix, Observation, Policy};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::StatusCode;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::protocol::frame::CloseFrame;
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::{Message, WebSocket};

use crate::codec;
use crate::protocol::{self, Metadata, RequestSpec};

/// A model the server can hand to its inference thread.
pub type SharedModel = Box<dyn Policy + Send>;

/// How often client threads look at the shutdown flag while waiting for a frame.
const POLL: Duration = Duration::from_millis(100);
/// Longest HTTP request head read (bytes).
const MAX_HEAD: usize = 16 * 1024;
/// A client thread's stack: it decodes frames (nesting capped by the codec) and
/// never runs the model.
const CLIENT_STACK: usize = 1 << 20;
/// How long a refused socket is kept to read what its client still sends (so the
/// 503 reaches it rather than a TCP reset), and how many such sockets at most.
const LINGER: Duration = Duration::from_millis(500);
const MAX_LINGERING: usize = 1024;

/// Server settings.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// `HOST:PORT` to listen on (port 0: any free port).
    pub addr: String,
    /// The API key a client must present, if any.
    pub api_key: Option<String>,
    /// Largest frame and message accepted (bytes).
    pub max_frame_bytes: usize,
    /// Connections open at once; one more is answered HTTP 503.
    pub max_clients: usize,
    /// How long a new connection may take to send its HTTP request head and finish
    /// the WebSocket handshake.
    pub handshake_timeout: Duration,
    /// How long a connection may wait between requests before the server closes it
    /// (close code 1001, "going away", with the reason).
    pub idle_timeout: Duration,
    /// Called on the accepting thread whenever the last open connection has ended:
    /// the place for the program to hand freed memory back to the system (the
    /// allocator is the program's choice, not this crate's).
    pub on_idle: Option<fn()>,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            addr: "127.0.0.1:8000".into(),
            api_key: None,
            max_frame_bytes: 16 << 20,
            max_clients: 64,
            handshake_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(300),
            on_idle: None,
        }
    }
}

/// One request for the inference thread, with where its answer goes.
struct Job {
    obs: Observation,
    prefix: Option<ChunkPrefix>,
    reply: mpsc::SyncSender<Result<(ActionChunk, f64), String>>,
}

struct State {
    cfg: ServeConfig,
    meta_frame: Vec<u8>,
    spec: RequestSpec,
    jobs: mpsc::Sender<Job>,
    clients: AtomicUsize,
    shutdown: Arc<AtomicBool>,
}

/// A bound server; [`Server::run`] serves until its shutdown flag is set.
pub struct Server {
    listener: TcpListener,
    state: Arc<State>,
    inference: JoinHandle<()>,
}

impl Server {
    /// Binds the address and starts the inference thread. Errors name the address.
    pub fn bind(cfg: ServeConfig, model: SharedModel, meta: Metadata) -> io::Result<Self> {
        if cfg.max_clients == 0 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "max_clients must be at least 1",
            ));
        }
        let listener = TcpListener::bind(&cfg.addr)
            .map_err(|e| io::Error::new(e.kind(), format!("cannot listen on {}: {e}", cfg.addr)))?;
        listener.set_nonblocking(true)?;
        let (jobs, queue) = mpsc::channel::<Job>();
        let inference = std::thread::Builder::new()
            .name("inference".into())
            .spawn(move || infer_loop(model, queue))?;
        let state = State {
            meta_frame: codec::encode(&meta.to_value()),
            spec: RequestSpec { meta },
            cfg,
            jobs,
            clients: AtomicUsize::new(0),
            shutdown: Arc::new(AtomicBool::new(false)),
        };
        Ok(Self {
            listener,
            state: Arc::new(state),
            inference,
        })
    }

    /// The address listened on.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Set it to stop [`Server::run`] (clients get a close frame).
    pub fn shutdown_flag(&self) -> Arc<AtomicBool> {
        self.state.shutdown.clone()
    }

    /// Serves until the shutdown flag is set, then waits for the client threads and
    /// the inference thread.
    pub fn run(self) -> io::Result<()> {
        let mut threads: Vec<JoinHandle<()>> = vec![];
        let mut lingering: Vec<(TcpStream, Instant)> = vec![];
        let mut busy = false;
        while !self.state.shutdown.load(Ordering::SeqCst) {
            drain_refused(&mut lingering);
            let open = self.state.clients.load(Ordering::SeqCst);
            if busy
                && open == 0
                && let Some(f) = self.state.cfg.on_idle
            {
                f();
            }
            busy = open > 0;
            match self.listener.accept() {
                Ok((stream, peer)) => {
                    threads.retain(|t| !t.is_finished());
                    let st = self.state.clone();
                    if st.clients.fetch_add(1, Ordering::SeqCst) >= st.cfg.max_clients {
                        st.clients.fetch_sub(1, Ordering::SeqCst);
                        log(peer, "refused (HTTP 503): too many clients");
                        refuse_busy(stream, st.cfg.max_clients, &mut lingering);
                        continue;
                    }
                    let spawned = std::thread::Builder::new()
                        .name(format!("client {peer}"))
                        .stack_size(CLIENT_STACK)
                        .spawn(move || {
                            let r = std::panic::catch_unwind(AssertUnwindSafe(|| {
                                serve_client(&st, stream, peer)
                            }));
                            if r.is_err() {
                                log(peer, "client thread panicked; connection dropped");
                            }
                            st.clients.fetch_sub(1, Ordering::SeqCst);
                        });
                    match spawned {
                        Ok(t) => threads.push(t),
                        Err(e) => {
                            self.state.clients.fetch_sub(1, Ordering::SeqCst);
                            log(peer, &format!("cannot start a thread: {e}"))
                        }
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(10))
                }
                Err(e) => {
                    eprintln!("haptic-twin serve: accept failed: {e}");
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        }
        for t in threads {
            let _ = t.join();
        }
        // the last sender goes with the state: the inference thread then ends
        let Self {
            state, inference, ..
        } = self;
        drop(state);
        let _ = inference.join();
        Ok(())
    }
}

/// The inference thread: every model call, in arrival order.
fn infer_loop(mut model: SharedModel, queue: mpsc::Receiver<Job>) {
    for job in queue {
        let t0 = Instant::now();
        let r = std::panic::catch_unwind(AssertUnwindSafe(|| match &job.prefix {
            Some(p) => model.act_continuing(&job.obs, p),
            None => model.act(&job.obs),
        }));
        let infer_ms = t0.elapsed().as_secs_f64() * 1e3;
        let r = match r {
            Err(_) => Err("inference failed: the model panicked".to_string()),
            Ok(Err(e)) => Err(format!("inference failed: {e}")),
            Ok(Ok(chunk)) => Ok((chunk, infer_ms)),
        };
        // a client that went away meanwhile drops its receiver: nothing to do
        let _ = job.reply.send(r);
    }
}

/// Answers a connection over the cap with HTTP 503 at once and keeps the socket a
/// moment to read what its client still sends.
fn refuse_busy(mut stream: TcpStream, max: usize, lingering: &mut Vec<(TcpStream, Instant)>) {
    let body = format!("too many clients: this server serves {max} at once; try again later\n");
    plain_http(
        &mut stream,
        "503 Service Unavailable\r\nRetry-After: 1",
        &body,
    );
    if lingering.len() < MAX_LINGERING && stream.set_nonblocking(true).is_ok() {
        lingering.push((stream, Instant::now()));
    }
}

/// Reads and discards what refused clients send; drops their sockets at EOF or
/// after [`LINGER`].
fn drain_refused(lingering: &mut Vec<(TcpStream, Instant)>) {
    let mut buf = [0u8; 4096];
    lingering.retain_mut(|(s, since)| {
        if since.elapsed() > LINGER {
            return false;
        }
        loop {
            match s.read(&mut buf) {
                Ok(0) => return false,
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return true,
                Err(_) => return false,
            }
        }
    });
}

fn log(peer: SocketAddr, msg: &str) {
    eprintln!("haptic-twin serve: {peer}: {msg}");
}

/// Waits for a full HTTP request head without consuming it (the WebSocket layer
/// reads it again).
fn peek_head(stream: &TcpStream, timeout: Duration, shutdown: &AtomicBool) -> io::Result<String> {
    let start = Instant::now();
    let mut buf = vec![0u8; MAX_HEAD];
    loop {
        let n = match stream.peek(&mut buf) {
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                if start.elapsed() > timeout || shutdown.load(Ordering::SeqCst) {
                    return Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        "no request head in time",
                    ));
                }
                continue;
            }
            Err(e) => return Err(e),
        };
        if n == 0 {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "closed before sending a request",
            ));
        }
        if let Some(end) = buf[..n].windows(4).position(|w| w == b"\r\n\r\n") {
            return Ok(String::from_utf8_lossy(&buf[..end]).into_owned());
        }
        if n == MAX_HEAD {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "request head over 16 KiB",
            ));
        }
        if start.elapsed() > timeout || shutdown.load(Ordering::SeqCst) {
            return Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "no complete request head in time",
            ));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Writes a plain-text HTTP response (`status` may carry header lines after it) and
/// ends the writing side.
fn plain_http(stream: &mut TcpStream, status: &str, body: &str) {
    let _ = write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = stream.flush();
    let _ = stream.shutdown(Shutdown::Write);
}

fn serve_client(st: &State, stream: TcpStream, peer: SocketAddr) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(POLL));
    let _ = stream.set_write_timeout(Some(st.cfg.handshake_timeout));
    let head = match peek_head(&stream, st.cfg.handshake_timeout, &st.shutdown) {
        Ok(h) => h,
        Err(e) => return log(peer, &format!("no request: {e}")),
    };
    let first = head.lines().next().unwrap_or("");
    let mut parts = first.split_whitespace();
    let (method, path) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let upgrade = head.lines().any(|l| {
        l.to_ascii_lowercase().starts_with("upgrade:")
            && l.to_ascii_lowercase().contains("websocket")
    });
    if method == "GET" && path.split('?').next() == Some("/healthz") && !upgrade {
        return plain_http(&mut { stream }, "200 OK", "ok\n");
    }
    if !upgrade {
        return plain_http(
            &mut { stream },
            "400 Bad Request",
            "this port speaks the openpi WebSocket protocol (msgpack frames); GET /healthz for health\n",
        );
    }
    let max = st.cfg.max_frame_bytes;
    let config = WebSocketConfig::default()
        .max_message_size(Some(max))
        .max_frame_size(Some(max));
    let key = st.cfg.api_key.clone();
    let check = move |req: &Request, resp: Response| -> Result<Response, ErrorResponse> {
        let Some(key) = key else { return Ok(resp) };
        let given = req
            .headers()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().strip_prefix("Api-Key "))
            .map(str::trim);
        if given == Some(key.as_str()) {
            return Ok(resp);
        }
        let mut r = ErrorResponse::new(Some(
            "wrong or missing API key (send `Authorization: Api-Key <key>`)\n".into(),
        ));
        *r.status_mut() = StatusCode::UNAUTHORIZED;
        Err(r)
    };
    let deadline = Instant::now() + st.cfg.handshake_timeout;
    let mut hs = tungstenite::accept_hdr_with_config(stream, check, Some(config));
    while let Err(tungstenite::HandshakeError::Interrupted(mid)) = hs {
        if Instant::now() > deadline {
            return log(peer, "handshake timed out");
        }
        hs = mid.handshake();
    }
    let mut ws = match hs {
        Ok(ws) => ws,
        Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r)))
            if r.status() == StatusCode::UNAUTHORIZED =>
        {
            return log(peer, "refused (HTTP 401): wrong or missing API key");
        }
        Err(e) => return log(peer, &format!("handshake failed: {e}")),
    };
    log(peer, "connected");
    if let Err(e) = ws.send(Message::binary(st.meta_frame.clone())) {
        return log(peer, &format!("cannot send the metadata: {e}"));
    }
    let mut served = 0usize;
    let mut last = Instant::now();
    loop {
        if st.shutdown.load(Ordering::SeqCst) {
            close_and_wait(&mut ws, CloseCode::Away, "the server is shutting down");
            break;
        }
        if last.elapsed() > st.cfg.idle_timeout {
            let why = format!(
                "idle for {} s (this server's limit); reconnect to go on",
                st.cfg.idle_timeout.as_secs_f64()
            );
            log(peer, &format!("closing: {why}"));
            close_and_wait(&mut ws, CloseCode::Away, &why);
            break;
        }
        match ws.read() {
            Ok(Message::Binary(frame)) => {
                let msg = match answer(st, &frame) {
                    Ok(reply) => {
                        served += 1;
                        Message::binary(reply)
                    }
                    Err(text) => {
                        log(peer, &text);
                        Message::text(text)
                    }
                };
                if let Err(e) = ws.send(msg) {
                    log(peer, &format!("cannot reply: {e}"));
                    break;
                }
                last = Instant::now();
            }
            Ok(Message::Text(_)) => {
                last = Instant::now();
                let text =
                    "bad request: a text frame; requests are binary msgpack frames".to_string();
                log(peer, &text);
                if ws.send(Message::text(text)).is_err() {
                    break;
                }
            }
            // the WebSocket layer queues the answering close frame; the next read
            // sends it and then reports the connection closed
            Ok(Message::Close(_)) => {}
            Ok(_) => last = Instant::now(),
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(tungstenite::Error::Capacity(e)) => {
                let text = format!(
                    "frame refused: {e} (this server's limit is {} bytes); closing the connection",
                    max
                );
                log(peer, &text);
                refuse_and_drain(&mut ws, text);
                break;
            }
            Err(e) => {
                log(peer, &format!("connection dropped: {e}"));
                let _ = ws.send(Message::text(format!("protocol error: {e}")));
                break;
            }
        }
    }
    log(peer, &format!("disconnected after {served} replies"));
}

/// Sends a close frame and waits (a second at most) for the client's answering one,
/// so that both ends see a clean closing handshake.
fn close_and_wait(ws: &mut WebSocket<TcpStream>, code: CloseCode, reason: &str) {
    let frame = CloseFrame {
        code,
        reason: reason.chars().take(120).collect::<String>().into(),
    };
    if ws.close(Some(frame)).is_err() {
        return;
    }
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(1) {
        match ws.read() {
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break,
        }
    }
}

/// Sends the error, then reads and discards what the client is still sending
/// (into a fixed buffer, for at most a second) so that the error is not lost to a
/// TCP reset.
fn refuse_and_drain(ws: &mut WebSocket<TcpStream>, text: String) {
    // written as raw frames: after a capacity error the WebSocket layer's own state
    // is not to be relied on. A server's frames are unmasked: FIN + opcode, length.
    let s = ws.get_mut();
    let mut frame = vec![0x81u8];
    let t = text.as_bytes();
    match t.len() {
        n if n < 126 => frame.push(n as u8),
        n => {
            frame.push(126);
            frame.extend_from_slice(&(n.min(65535) as u16).to_be_bytes());
        }
    }
    frame.extend_from_slice(&t[..t.len().min(65535)]);
    // close, status 1009 (message too big)
    frame.extend_from_slice(&[0x88, 0x02, 0x03, 0xf1]);
    let _ = s.write_all(&frame);
    let _ = s.flush();
    let _ = s.shutdown(Shutdown::Write);
    let start = Instant::now();
    let mut buf = [0u8; 64 * 1024];
    while start.elapsed() < Duration::from_secs(1) {
        match s.read(&mut buf) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break,
        }
    }
}

/// One request → the reply frame, or the error text.
fn answer(st: &State, frame: &[u8]) -> Result<Vec<u8>, String> {
    let v = codec::decode(frame).map_err(|e| format!("bad request: {e}"))?;
    let obs = st
        .spec
        .observation(&v)
        .map_err(|e| format!("bad request: {e}"))?;
    let prefix = st
        .spec
        .prefix(&v)
        .map_err(|e| format!("bad request: {e}"))?;
    let (tx, rx) = mpsc::sync_channel(1);
    let job = Job {
        obs,
        prefix,
        reply: tx,
    };
    if st.jobs.send(job).is_err() {
        return Err("inference failed: the inference thread has stopped".into());
    }
    let (chunk, infer_ms) = rx
        .recv()
        .map_err(|_| "inference failed: the inference thread has stopped".to_string())??;
    let meta = &st.spec.meta;
    if chunk.chunk_len != meta.chunk_len
        || chunk.action_dim != meta.action_dim
        || chunk.actions.len() != meta.chunk_len * meta.action_dim
    {
        return Err(format!(
            "inference failed: the model returned a {}x{} chunk, the metadata says {}x{}",
            chunk.chunk_len, chunk.action_dim, meta.chunk_len, meta.action_dim
        ));
    }
    if let Some(i) = chunk.actions.iter().position(|x| !x.is_finite()) {
        return Err(format!(
            "inference failed: action value {i} is {} (not sent)",
            chunk.actions[i]
        ));
    }
    Ok(codec::encode(&protocol::reply_value(&chunk, infer_ms)))
}
