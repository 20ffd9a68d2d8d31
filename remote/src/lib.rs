//! `haptic-remote`: remote policies over openpi's WebSocket protocol: msgpack frames carrying numpy
//! arrays in openpi-client's encoding (never pickle), so a policy served here can be
//! used by openpi-client and any policy server that speaks the protocol can be scored
//! by `haptic-twin eval`.
//!
//! * [`codec`] — msgpack values and numpy arrays (`__ndarray__`, `data`, `dtype`,
//!   `shape`);
//! * [`protocol`] — the metadata, request and reply frames, keyed by LeRobot feature
//!   names;
//! * [`server`] — one inference thread, one thread per client, `/healthz`, API
//!   keys, frame limits, a connection cap and timeouts;
//! * [`client`] — [`RemotePolicy`], a [`haptic_policy::Policy`] served over the wire.
//!
//! Like `haptic-policy`, this crate never depends on the simulator.

#![warn(missing_docs)]

pub mod client;
pub mod codec;
pub mod protocol;
pub mod server;

pub use client::{ClientConfig, Connection, RemotePolicy};
pub use codec::ProtocolError;
pub use protocol::Metadata;
pub use server::{ServeConfig, Server};
