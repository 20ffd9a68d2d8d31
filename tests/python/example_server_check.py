"""The wire side of examples/lerobot_policy_server.py, with a stand-in for the LeRobot
model (LeRobot itself is not installed here): metadata, a chunk, the error channel,
/healthz and the API key, through openpi-client. Prints `example server check: ok`.
"""

import sys
import threading
import urllib.error
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import websockets.exceptions
import websockets.sync.server
from openpi_client import websocket_client_policy

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
import lerobot_policy_server as example  # noqa: E402


class StandIn(example.LeRobotModel):
    """LeRobotModel's checks and metadata over a fake config; infer holds the state."""

    def __init__(self):
        feat = SimpleNamespace
        self.inputs = {
            "observation.state": feat(shape=(12,)),
            "observation.images.top": feat(shape=(3, 48, 64)),
        }
        self.cfg = SimpleNamespace(type="act")
        self.action_dim, self.chunk_len = 12, 4

    def infer(self, obs):
        return np.tile(obs["observation.state"].astype(np.float32), (self.chunk_len, 1))


def main():
    model = StandIn()
    meta = model.metadata(["Pick a jar of marmalade and place it into the box"])
    server = websockets.sync.server.serve(
        example.make_handler(model, meta), "127.0.0.1", 0, compression=None,
        process_request=example.make_process_request("key-1"),
    )
    threading.Thread(target=server.serve_forever, daemon=True).start()
    port = server.socket.getsockname()[1]
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz") as r:
        assert r.status == 200
    c = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port, api_key="key-1")
    m = c.get_server_metadata()
    assert m["cameras"] == {"top": [48, 64]} and m["chunk_len"] == 4, m
    obs = {
        "observation.state": np.arange(12, dtype=np.float32),
        "observation.images.top": np.zeros((96, 128, 3), np.uint8),
        "task": m["tasks"][0],
    }
    a = c.infer(obs)["actions"]
    assert a.shape == (4, 12) and (a[3] == np.arange(12)).all(), a
    try:
        c.infer({"task": "x"})
        raise AssertionError("a request without observation.state was answered")
    except RuntimeError as e:
        assert "observation.state" in str(e), e
    assert c.infer(obs)["actions"].shape == (4, 12)
    try:
        websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port, api_key="wrong")
        raise AssertionError("a wrong key was let in")
    except websockets.exceptions.InvalidStatus as e:
        assert e.response.status_code == 401
    server.shutdown()
    print("example server check: ok")


if __name__ == "__main__":
    main()
