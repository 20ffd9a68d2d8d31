//! The client: a [`Policy`] whose chunks come from a server over the protocol.
//!
//! Every failure is a [`PolicyError::Remote`] with a short reason: `connect`,
//! `refused` (HTTP 401 and other handshake refusals), `timeout` (no reply within the
//! per-request timeout), `closed` (the server went away), `server_error` (a text
//! frame), `bad_reply` (not msgpack, not a map), `bad_actions` (missing, misshapen
//! or mistyped `actions`).
//!
//! A connection ends with a WebSocket closing handshake: dropping a [`Connection`]
//! (a trial's end, or an error that makes the stream unusable) sends a close frame
//! and waits briefly for the server's answering one, so the server sees a clean end
//! rather than a dropped TCP stream.

use std::io;
use std::net::{TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use haptic_policy::{ActionChunk, ChunkPrefix, InputSpec, Observation, Policy, PolicyError};
use tungstenite::client::IntoClientRequest;
use tungstenite::http::HeaderValue;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::protocol::frame::CloseFrame;
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::{Message, WebSocket};

use crate::codec;
use crate::protocol::{self, Metadata};

/// Where and how to reach a server.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// `ws://HOST:PORT[/PATH]`.
    pub url: String,
    /// Sent as `Authorization: Api-Key <key>`.
    pub api_key: Option<String>,
    /// Per request (and for connecting): no reply by then ends it as `timeout`.
    pub timeout: Duration,
    /// Largest reply accepted (bytes).
    pub max_message_bytes: usize,
}

impl ClientConfig {
    /// A config with a 5 s timeout and a 64 MiB reply limit.
    pub fn new(url: &str) -> Self {
        Self {
            url: url.into(),
            api_key: None,
            timeout: Duration::from_millis(5000),
            max_message_bytes: 64 << 20,
        }
    }
}

fn remote(reason: &str, message: impl Into<String>) -> PolicyError {
    PolicyError::Remote {
        reason: reason.into(),
        message: message.into(),
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
    )
}

/// An open connection with the server's metadata.
pub struct Connection {
    ws: WebSocket<TcpStream>,
    cfg: ClientConfig,
    /// What the server sent on connect.
    pub meta: Metadata,
}

impl Connection {
    /// Connects, passes the handshake and reads the metadata frame.
    pub fn open(cfg: &ClientConfig) -> Result<Self, PolicyError> {
        let url = &cfg.url;
        if url.starts_with("wss://") {
            return Err(remote(
                "connect",
                format!(
                    "{url}: wss:// (TLS) is not supported; use ws:// on a trusted network or through a tunnel"
                ),
            ));
        }
        let mut req = url.as_str().into_client_request().map_err(|e| {
            remote(
                "connect",
                format!("{url}: not a ws://HOST:PORT address: {e}"),
            )
        })?;
        let host = req
            .uri()
            .host()
            .ok_or_else(|| remote("connect", format!("{url}: no host")))?
            .trim_matches(['[', ']'])
            .to_string();
        let port = req.uri().port_u16().unwrap_or(80);
        if let Some(key) = &cfg.api_key {
            let v = HeaderValue::from_str(&format!("Api-Key {key}")).map_err(|_| {
                remote(
                    "connect",
                    "the API key holds characters an HTTP header cannot",
                )
            })?;
            req.headers_mut().insert("authorization", v);
        }
        let addr = (host.as_str(), port)
            .to_socket_addrs()
            .map_err(|e| remote("connect", format!("{url}: cannot resolve {host}: {e}")))?
            .next()
            .ok_or_else(|| remote("connect", format!("{url}: {host} resolves to no address")))?;
        let stream = TcpStream::connect_timeout(&addr, cfg.timeout)
            .map_err(|e| remote("connect", format!("{url}: {e}")))?;
        let _ = stream.set_nodelay(true);
        stream
            .set_read_timeout(Some(cfg.timeout))
            .and_then(|_| stream.set_write_timeout(Some(cfg.timeout)))
            .map_err(|e| remote("connect", format!("{url}: {e}")))?;
        let config = WebSocketConfig::default()
            .max_message_size(Some(cfg.max_message_bytes))
            .max_frame_size(Some(cfg.max_message_bytes));
        let (ws, _) = tungstenite::client::client_with_config(req, stream, Some(config)).map_err(
            |e| match e {
                tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r)) => {
                    let body = r
                        .body()
                        .as_deref()
                        .map(|b| String::from_utf8_lossy(b).trim().to_string())
                        .unwrap_or_default();
                    remote("refused", format!("{url}: HTTP {}: {body}", r.status()))
                }
                tungstenite::HandshakeError::Interrupted(_) => remote(
                    "timeout",
                    format!("{url}: no handshake reply within {:?}", cfg.timeout),
                ),
                tungstenite::HandshakeError::Failure(tungstenite::Error::Io(e))
                    if is_timeout(&e) =>
                {
                    remote(
                        "timeout",
                        format!("{url}: no handshake reply within {:?}", cfg.timeout),
                    )
                }
                e => remote("connect", format!("{url}: WebSocket handshake failed: {e}")),
            },
        )?;
        let mut c = Self {
            ws,
            cfg: cfg.clone(),
            meta: Metadata::default(),
        };
        let frame = c.receive("the metadata frame")?;
        let v = codec::decode(&frame)
            .map_err(|e| remote("bad_reply", format!("{url}: metadata: {e}")))?;
        c.meta = Metadata::from_value(&v)
            .map_err(|e| remote("bad_reply", format!("{url}: metadata: {e}")))?;
        Ok(c)
    }

    /// Ends the connection with a closing handshake: a close frame with `code` and
    /// `reason`, then the server's answering close frame, waited for at most a
    /// second (or the request timeout, if shorter). Later calls do nothing.
    pub fn close(&mut self, code: CloseCode, reason: &str) {
        if !self.ws.can_write() {
            return;
        }
        let frame = CloseFrame {
            code,
            reason: reason.chars().take(120).collect::<String>().into(),
        };
        if self.ws.close(Some(frame)).is_err() {
            return;
        }
        let wait = self.cfg.timeout.min(Duration::from_secs(1));
        let deadline = Instant::now() + wait;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return;
            }
            let _ = self.ws.get_mut().set_read_timeout(Some(left));
            match self.ws.read() {
                Ok(_) => {}
                Err(tungstenite::Error::Io(e)) if is_timeout(&e) => {}
                Err(_) => return,
            }
        }
    }

    /// Waits for the next binary frame, at most the timeout.
    fn receive(&mut self, what: &str) -> Result<Vec<u8>, PolicyError> {
        let url = self.cfg.url.clone();
        let deadline = Instant::now() + self.cfg.timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(remote(
                    "timeout",
                    format!(
                        "{url}: no {what} within {} ms",
                        self.cfg.timeout.as_millis()
                    ),
                ));
            }
            let _ = self.ws.get_mut().set_read_timeout(Some(left));
            match self.ws.read() {
                Ok(Message::Binary(b)) => return Ok(b.to_vec()),
                Ok(Message::Text(t)) => {
                    return Err(remote(
                        "server_error",
                        format!("{url}: {}", t.as_str().trim()),
                    ));
                }
                Ok(Message::Close(f)) => {
                    let why = f.map(|f| f.reason.to_string()).unwrap_or_default();
                    return Err(remote(
                        "closed",
                        format!("{url}: the server closed the connection {why}")
                            .trim_end()
                            .to_string(),
                    ));
                }
                Ok(_) => {}
                Err(tungstenite::Error::Io(e)) if is_timeout(&e) => {}
                Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                    return Err(remote("closed", format!("{url}: the connection is closed")));
                }
                Err(tungstenite::Error::Io(e)) => {
                    return Err(remote("closed", format!("{url}: {e}")));
                }
                Err(tungstenite::Error::Protocol(e)) => {
                    return Err(remote("closed", format!("{url}: {e}")));
                }
                Err(e) => return Err(remote("bad_reply", format!("{url}: {e}"))),
            }
        }
    }

    /// Sends one request frame and waits for the reply frame.
    pub fn round_trip(&mut self, frame: Vec<u8>) -> Result<Vec<u8>, PolicyError> {
        let url = self.cfg.url.clone();
        self.ws.send(Message::binary(frame)).map_err(|e| match e {
            tungstenite::Error::Io(e) if is_timeout(&e) => remote(
                "timeout",
                format!(
                    "{url}: the request could not be sent within {} ms",
                    self.cfg.timeout.as_millis()
                ),
            ),
            e => remote("closed", format!("{url}: cannot send the request: {e}")),
        })?;
        self.receive("reply")
    }

    /// One observation → one chunk of the metadata's shape. With a `prefix` (real-time
    /// chunking) the request carries it for the server to continue.
    pub fn infer(
        &mut self,
        obs: &Observation,
        prefix: Option<&ChunkPrefix>,
    ) -> Result<ActionChunk, PolicyError> {
        let inputs = self.meta.inputs();
        let frame = codec::encode(&match prefix {
            Some(p) => protocol::continuing_value(obs, inputs, p),
            None => protocol::observation_value(obs, inputs),
        });
        let reply = self.round_trip(frame)?;
        let url = &self.cfg.url;
        let v = codec::decode(&reply).map_err(|e| remote("bad_reply", format!("{url}: {e}")))?;
        protocol::reply_chunk(&v, self.meta.chunk_len, self.meta.action_dim)
            .map_err(|e| remote("bad_actions", format!("{url}: {e}")))
    }
}

impl Drop for Connection {
    fn drop(&mut self) {
        self.close(CloseCode::Normal, "done");
    }
}

/// A remote policy. It connects on the first [`Policy::act`] (so a server that is
/// down fails that trial, not the evaluation) and checks that the server's
/// metadata still has the chunk shape it was made with.
pub struct RemotePolicy {
    cfg: ClientConfig,
    meta: Metadata,
    conn: Option<Connection>,
}

impl RemotePolicy {
    /// Probes the server once (connect, metadata) and returns a policy that will
    /// open its own connection when first asked.
    pub fn probe(cfg: &ClientConfig) -> Result<Self, PolicyError> {
        let c = Connection::open(cfg)?;
        Ok(Self::with_metadata(cfg, c.meta.clone()))
    }

    /// A policy for a server whose metadata is known.
    pub fn with_metadata(cfg: &ClientConfig, meta: Metadata) -> Self {
        Self {
            cfg: cfg.clone(),
            meta,
            conn: None,
        }
    }

    /// The server's metadata.
    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }
}

impl Policy for RemotePolicy {
    fn inputs(&self) -> InputSpec {
        self.meta.inputs()
    }

    fn chunk_shape(&self) -> (usize, usize) {
        (self.meta.chunk_len, self.meta.action_dim)
    }

    fn act(&mut self, obs: &Observation) -> Result<ActionChunk, PolicyError> {
        self.ask(obs, None)
    }

    /// Servers whose metadata says `real_time_chunking: true` continue a prefix.
    fn continues_prefix(&self) -> bool {
        self.meta.real_time_chunking
    }

    fn act_continuing(
        &mut self,
        obs: &Observation,
        prefix: &ChunkPrefix,
    ) -> Result<ActionChunk, PolicyError> {
        self.ask(obs, self.meta.real_time_chunking.then_some(prefix))
    }

    fn reset(&mut self) {}
}

impl RemotePolicy {
    /// One request on this policy's connection (opened on first use).
    fn ask(
        &mut self,
        obs: &Observation,
        prefix: Option<&ChunkPrefix>,
    ) -> Result<ActionChunk, PolicyError> {
        if self.conn.is_none() {
            let c = Connection::open(&self.cfg)?;
            if (c.meta.chunk_len, c.meta.action_dim) != (self.meta.chunk_len, self.meta.action_dim)
            {
                return Err(remote(
                    "bad_reply",
                    format!(
                        "{}: the server now sends {}x{} chunks, it sent {}x{} before",
                        self.cfg.url,
                        c.meta.chunk_len,
                        c.meta.action_dim,
                        self.meta.chunk_len,
                        self.meta.action_dim
                    ),
                ));
            }
            self.conn = Some(c);
        }
        let Some(c) = self.conn.as_mut() else {
            return Err(remote("closed", "no connection"));
        };
        let r = c.infer(obs, prefix);
        if let Err(e) = &r {
            // the stream may be mid-frame: never reuse it
            if let Some(mut c) = self.conn.take() {
                c.close(CloseCode::Error, &format!("client error: {e}"));
            }
        }
        r
    }
}
