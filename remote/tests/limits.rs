//! The server's limits and the protocol's endings: the connection cap answered at
//! once, handshake and idle timeouts that free their slots, closing handshakes
//! started by either side, and the client's close frame when a connection ends.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Read;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use haptic_policy::{HoldPolicy, Observation, Policy};
use haptic_remote::protocol::{STATE, TASK};
use haptic_remote::{ClientConfig, Connection, Metadata, RemotePolicy, ServeConfig, Server, codec};
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::{Message, WebSocket};

fn metadata() -> Metadata {
    Metadata {
        chunk_len: 4,
        action_dim: 12,
        state_dim: 12,
        joint_names: (0..12).map(|i| format!("j{i}")).collect(),
        observation_keys: vec![STATE.into(), TASK.into()],
        tasks: vec!["jar".into()],
        task_names: vec!["jar".into()],
        ..Metadata::default()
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

fn serve(cfg: ServeConfig) -> Running {
    let hold = HoldPolicy {
        chunk_len: 4,
        action_dim: 12,
    };
    let server = Server::bind(
        ServeConfig {
            addr: "127.0.0.1:0".into(),
            ..cfg
        },
        Box::new(hold),
        metadata(),
    )
    .unwrap();
    let addr = server.local_addr().unwrap();
    let stop = server.shutdown_flag();
    let thread = Some(std::thread::spawn(move || server.run()));
    Running { addr, stop, thread }
}

/// A client that has passed the handshake and read the metadata frame.
fn open(addr: SocketAddr) -> WebSocket<TcpStream> {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let (mut ws, _) = tungstenite::client::client(format!("ws://{addr}/"), s).unwrap();
    assert!(matches!(ws.read().unwrap(), Message::Binary(_)));
    ws
}

fn request() -> Vec<u8> {
    let q: Vec<f32> = (0..12).map(|i| i as f32).collect();
    codec::encode(&codec::map(vec![
        (STATE, codec::f32_array(&[12], &q)),
        (TASK, rmpv::Value::from("jar")),
    ]))
}

/// What a plain socket reads within `wait` (until EOF).
fn read_for(s: &mut TcpStream, wait: Duration) -> String {
    s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let (start, mut got, mut buf) = (Instant::now(), vec![], [0u8; 1024]);
    while start.elapsed() < wait {
        match s.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(_) => {}
        }
    }
    String::from_utf8_lossy(&got).into_owned()
}

#[test]
fn connections_over_the_cap_get_503_at_once_and_the_slots_come_back() {
    let srv = serve(ServeConfig {
        max_clients: 2,
        ..ServeConfig::default()
    });
    let mut a = open(srv.addr);
    // a socket that never sends its request head holds the second slot
    let _idle = TcpStream::connect(srv.addr).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let mut third = TcpStream::connect(srv.addr).unwrap();
    let t0 = Instant::now();
    let reply = read_for(&mut third, Duration::from_secs(3));
    assert!(reply.starts_with("HTTP/1.1 503"), "{reply:?}");
    assert!(reply.contains("serves 2 at once"), "{reply:?}");
    assert!(t0.elapsed() < Duration::from_secs(2), "the 503 came late");
    // the open client is still served
    a.send(Message::binary(request())).unwrap();
    assert!(matches!(a.read().unwrap(), Message::Binary(_)));
    // a clean close frees its slot: a new client gets in
    a.close(None).unwrap();
    while a.read().is_ok() {}
    std::thread::sleep(Duration::from_millis(300));
    let mut b = open(srv.addr);
    b.send(Message::binary(request())).unwrap();
    assert!(matches!(b.read().unwrap(), Message::Binary(_)));
}

#[test]
fn a_socket_that_never_handshakes_is_dropped_after_the_handshake_timeout() {
    let srv = serve(ServeConfig {
        max_clients: 1,
        handshake_timeout: Duration::from_millis(400),
        ..ServeConfig::default()
    });
    let mut silent = TcpStream::connect(srv.addr).unwrap();
    let t0 = Instant::now();
    let got = read_for(&mut silent, Duration::from_secs(5));
    let took = t0.elapsed();
    assert!(got.is_empty(), "{got:?}");
    assert!(
        took >= Duration::from_millis(350) && took < Duration::from_secs(3),
        "dropped after {took:?}"
    );
    // its slot is free again
    std::thread::sleep(Duration::from_millis(100));
    let mut ws = open(srv.addr);
    ws.send(Message::binary(request())).unwrap();
    assert!(matches!(ws.read().unwrap(), Message::Binary(_)));
}

#[test]
fn an_idle_connection_gets_a_close_frame_naming_the_timeout() {
    let srv = serve(ServeConfig {
        idle_timeout: Duration::from_millis(500),
        ..ServeConfig::default()
    });
    let mut ws = open(srv.addr);
    // requests keep it open past the timeout
    for _ in 0..4 {
        std::thread::sleep(Duration::from_millis(250));
        ws.send(Message::binary(request())).unwrap();
        assert!(matches!(ws.read().unwrap(), Message::Binary(_)));
    }
    let t0 = Instant::now();
    match ws.read().unwrap() {
        Message::Close(Some(f)) => {
            assert_eq!(f.code, CloseCode::Away);
            assert!(f.reason.contains("idle for 0.5 s"), "{}", f.reason);
        }
        m => panic!("expected a close frame, got {m:?}"),
    }
    assert!(t0.elapsed() < Duration::from_secs(3));
    // our answering close completes the handshake
    assert!(matches!(
        ws.read(),
        Err(tungstenite::Error::ConnectionClosed)
    ));
}

#[test]
fn the_server_answers_a_client_close_frame() {
    let srv = serve(ServeConfig::default());
    let mut ws = open(srv.addr);
    ws.close(Some(tungstenite::protocol::CloseFrame {
        code: CloseCode::Normal,
        reason: "trial over".into(),
    }))
    .unwrap();
    match ws.read().unwrap() {
        Message::Close(Some(f)) => assert_eq!(f.code, CloseCode::Normal),
        m => panic!("expected the answering close frame, got {m:?}"),
    }
    assert!(matches!(
        ws.read(),
        Err(tungstenite::Error::ConnectionClosed)
    ));
}

/// A one-connection server that records how the client ended it: the close frame's
/// code, or `None` for a dropped stream.
fn recording_server(reply: bool) -> (SocketAddr, std::thread::JoinHandle<Option<CloseCode>>) {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    let meta = codec::encode(&metadata().to_value());
    let t = std::thread::spawn(move || {
        let (s, _) = l.accept().unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let mut ws = tungstenite::accept(s).unwrap();
        ws.send(Message::binary(meta)).unwrap();
        loop {
            match ws.read() {
                Ok(Message::Binary(_)) if reply => {
                    let chunk = HoldPolicy {
                        chunk_len: 4,
                        action_dim: 12,
                    }
                    .act(&Observation::from_joint_state(vec![0.0; 12], 0))
                    .unwrap();
                    let r = haptic_remote::protocol::reply_value(&chunk, 0.0);
                    ws.send(Message::binary(codec::encode(&r))).unwrap();
                }
                Ok(Message::Binary(_)) => {
                    ws.send(Message::text("bad request: no")).unwrap();
                }
                Ok(Message::Close(f)) => {
                    // answered by the next read, then ConnectionClosed
                    let code = f.map(|f| f.code);
                    while ws.read().is_ok() {}
                    return code;
                }
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    });
    (addr, t)
}

#[test]
fn the_client_ends_each_connection_with_a_close_frame() {
    // a trial's end: the policy (and its connection) is dropped
    let (addr, server) = recording_server(true);
    let cfg = ClientConfig::new(&format!("ws://{addr}"));
    let mut p = RemotePolicy::with_metadata(&cfg, metadata());
    let mut obs = Observation::from_joint_state(vec![0.0; 12], 0);
    obs.instruction = "jar".into();
    assert!(p.act(&obs).is_ok());
    let t0 = Instant::now();
    drop(p);
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "closing took {:?}",
        t0.elapsed()
    );
    assert_eq!(server.join().unwrap(), Some(CloseCode::Normal));

    // an error that ends the connection: close code 1011 (internal error)
    let (addr, server) = recording_server(false);
    let cfg = ClientConfig::new(&format!("ws://{addr}"));
    let mut p = RemotePolicy::with_metadata(&cfg, metadata());
    assert!(p.act(&obs).is_err());
    assert_eq!(server.join().unwrap(), Some(CloseCode::Error));

    // a bare connection, dropped
    let (addr, server) = recording_server(true);
    let c = Connection::open(&cfg_for(addr)).unwrap();
    drop(c);
    assert_eq!(server.join().unwrap(), Some(CloseCode::Normal));
}

fn cfg_for(addr: SocketAddr) -> ClientConfig {
    ClientConfig::new(&format!("ws://{addr}"))
}
