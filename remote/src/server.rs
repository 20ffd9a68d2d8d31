//! The policy server: one model behind a mutex, one thread per client.
//!
//! On connect the server sends the metadata frame; then each binary frame (a msgpack
//! request) gets a binary reply or, for any bad request, a text frame naming what
//! is wrong, and the connection goes on. `GET /healthz` on the same port answers
//! 200. With an API key, the WebSocket handshake must carry
//! `Authorization: Api-Key <key>` (openpi-client's header) or it is refused with
//! HTTP 401. Frames and messages over the size limit are refused by the WebSocket
//! layer from their header, before their payload is read; that connection is then
//! closed (its stream cannot be resynchronised) and the server goes on.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use haptic_policy::Policy;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::StatusCode;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

use crate::codec;
use crate::protocol::{self, Metadata, RequestSpec};

/// A model the server can share between client threads.
pub type SharedModel = Box<dyn Policy + Send>;

/// How long a client may take to send its HTTP request head.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);
/// How often client threads look at the shutdown flag while waiting for a frame.
const POLL: Duration = Duration::from_millis(100);
/// Longest HTTP request head read (bytes).
const MAX_HEAD: usize = 16 * 1024;

/// Server settings.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// `HOST:PORT` to listen on (port 0: any free port).
    pub addr: String,
    /// The API key a client must present, if any.
    pub api_key: Option<String>,
    /// Largest frame and message accepted (bytes).
    pub max_frame_bytes: usize,
    /// Clients served at once; more are refused with HTTP 503.
    pub max_clients: usize,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            addr: "127.0.0.1:8000".into(),
            api_key: None,
            max_frame_bytes: 16 << 20,
            max_clients: 64,
        }
    }
}

struct State {
    cfg: ServeConfig,
    meta_frame: Vec<u8>,
    spec: RequestSpec,
    model: Mutex<SharedModel>,
    clients: AtomicUsize,
    shutdown: Arc<AtomicBool>,
}

/// A bound server; [`Server::run`] serves until its shutdown flag is set.
pub struct Server {
    listener: TcpListener,
    state: Arc<State>,
}

impl Server {
    /// Binds the address. Errors name it.
    pub fn bind(cfg: ServeConfig, model: SharedModel, meta: Metadata) -> io::Result<Self> {
        let listener = TcpListener::bind(&cfg.addr)
            .map_err(|e| io::Error::new(e.kind(), format!("cannot listen on {}: {e}", cfg.addr)))?;
        listener.set_nonblocking(true)?;
        let state = State {
            meta_frame: codec::encode(&meta.to_value()),
            spec: RequestSpec { meta },
            cfg,
            model: Mutex::new(model),
            clients: AtomicUsize::new(0),
            shutdown: Arc::new(AtomicBool::new(false)),
        };
        Ok(Self {
            listener,
            state: Arc::new(state),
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

    /// Serves until the shutdown flag is set, then waits for the client threads.
    pub fn run(self) -> io::Result<()> {
        let mut threads: Vec<JoinHandle<()>> = vec![];
        while !self.state.shutdown.load(Ordering::SeqCst) {
            match self.listener.accept() {
                Ok((stream, peer)) => {
                    threads.retain(|t| !t.is_finished());
                    let st = self.state.clone();
                    let spawned = std::thread::Builder::new()
                        .name(format!("client {peer}"))
                        .spawn(move || {
                            st.clients.fetch_add(1, Ordering::SeqCst);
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
                        Err(e) => log(peer, &format!("cannot start a thread: {e}")),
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
        Ok(())
    }
}

fn log(peer: SocketAddr, msg: &str) {
    eprintln!("haptic-twin serve: {peer}: {msg}");
}

/// Waits for a full HTTP request head without consuming it (the WebSocket layer
/// reads it again).
fn peek_head(stream: &TcpStream, shutdown: &AtomicBool) -> io::Result<String> {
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
                if start.elapsed() > HANDSHAKE_TIMEOUT || shutdown.load(Ordering::SeqCst) {
                    return Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        "no request head in time",
                    ));
                }
                continue;
            }
            Err(e) => return Err(e),
        };
        if let Some(end) = buf[..n].windows(4).position(|w| w == b"\r\n\r\n") {
            return Ok(String::from_utf8_lossy(&buf[..end]).into_owned());
        }
        if n == MAX_HEAD {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "request head over 16 KiB",
            ));
        }
        if start.elapsed() > HANDSHAKE_TIMEOUT || shutdown.load(Ordering::SeqCst) {
            return Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "no complete request head in time",
            ));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn plain_http(mut stream: TcpStream, status: &str, body: &str) {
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
    let _ = stream.set_write_timeout(Some(HANDSHAKE_TIMEOUT));
    let head = match peek_head(&stream, &st.shutdown) {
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
        return plain_http(stream, "200 OK", "ok\n");
    }
    if !upgrade {
        return plain_http(
            stream,
            "400 Bad Request",
            "this port speaks the openpi WebSocket protocol (msgpack frames); GET /healthz for health\n",
        );
    }
    if st.clients.load(Ordering::SeqCst) > st.cfg.max_clients {
        log(peer, "refused: too many clients");
        return plain_http(stream, "503 Service Unavailable", "too many clients\n");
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
    let deadline = Instant::now() + HANDSHAKE_TIMEOUT;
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
    loop {
        if st.shutdown.load(Ordering::SeqCst) {
            let _ = ws.close(None);
            let _ = ws.flush();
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
            }
            Ok(Message::Text(_)) => {
                let text =
                    "bad request: a text frame; requests are binary msgpack frames".to_string();
                log(peer, &text);
                if ws.send(Message::text(text)).is_err() {
                    break;
                }
            }
            Ok(_) => {}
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
    let mut model = st.model.lock().unwrap_or_else(|p| p.into_inner());
    let t0 = Instant::now();
    let chunk = std::panic::catch_unwind(AssertUnwindSafe(|| match &prefix {
        Some(p) => model.act_continuing(&obs, p),
        None => model.act(&obs),
    }))
    .map_err(|_| "inference failed: the model panicked".to_string())?
    .map_err(|e| format!("inference failed: {e}"))?;
    let infer_ms = t0.elapsed().as_secs_f64() * 1e3;
    drop(model);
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
