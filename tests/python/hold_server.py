"""A minimal policy server of the openpi protocol, written with openpi-client's
msgpack helpers and `websockets`: every chunk holds the current joint state (the
arms stay still). Prints `PORT <n>` once listening; serves until killed.

Usage: hold_server.py [PORT] [CHUNK_LEN]
"""

import sys

import numpy as np
import websockets.sync.server
from openpi_client import msgpack_numpy

CHUNK = int(sys.argv[2]) if len(sys.argv) > 2 else 10


def handler(ws):
    ws.send(msgpack_numpy.packb({
        "chunk_len": CHUNK,
        "action_dim": 12,
        "state_dim": 12,
        "joint_names": [f"{a}_{j}" for a in ("left", "right") for j in
                        ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")],
        "observation_keys": ["observation.state", "task"],
        "cameras": {},
        "tasks": [],
        "model": {"kind": "hold-still"},
    }))
    for frame in ws:
        try:
            obs = msgpack_numpy.unpackb(frame)
            state = np.asarray(obs["observation.state"], dtype=np.float32)
            assert state.shape == (12,), state.shape
            assert isinstance(obs["task"], str)
        except Exception as e:  # the protocol's error channel: a text frame
            ws.send(f"bad request: {e!r}")
            continue
        ws.send(msgpack_numpy.packb({
            "actions": np.tile(state, (CHUNK, 1)),
            "server_timing": {"infer_ms": 0.01},
        }))


def main():
    port = int(sys.argv[1]) if len(sys.argv) > 1 else 0
    with websockets.sync.server.serve(handler, "127.0.0.1", port, compression=None, max_size=None) as server:
        print(f"PORT {server.socket.getsockname()[1]}", flush=True)
        server.serve_forever()


if __name__ == "__main__":
    main()
