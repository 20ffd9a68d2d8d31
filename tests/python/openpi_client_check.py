"""openpi-client's WebsocketClientPolicy against `haptic-twin serve`.

Usage: openpi_client_check.py HOST PORT KEY

Reads the metadata, builds an observation from it (the keys it lists, cameras at
their height x width), asks for a chunk and checks it is finite (chunk_len, 12);
then checks that a client without the key, or with a wrong one, is refused at the
handshake with HTTP 401. Prints one line per check; exits non-zero on a failure.
"""

import sys

import numpy as np
import websockets.exceptions
from openpi_client import websocket_client_policy


def observation(meta):
    obs = {}
    for key in meta["observation_keys"]:
        if key == "observation.state":
            obs[key] = np.zeros(meta["state_dim"], dtype=np.float32)
            obs[key][5] = obs[key][11] = 50.0  # grippers half open (LeRobot 0..100)
        elif key == "observation.environment_state":
            obs[key] = np.zeros(meta["environment_dim"], dtype=np.float32)
            obs[key][:7] = [0.3, -0.05, 0.05, 1, 0, 0, 0]  # object pose; no carton lid
        elif key == "observation.tactile":
            obs[key] = np.zeros((2, 10, 10), dtype=np.float32)
        elif key.startswith("observation.images."):
            h, w = meta["cameras"][key[len("observation.images."):]]
            obs[key] = np.full((h, w, 3), 128, dtype=np.uint8)
        elif key == "task":
            obs[key] = meta["tasks"][0]
    return obs


def refused(host, port, key):
    try:
        websocket_client_policy.WebsocketClientPolicy(host, port, api_key=key)
    except websockets.exceptions.InvalidStatus as e:
        return e.response.status_code
    return None


def main():
    host, port, key = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    client = websocket_client_policy.WebsocketClientPolicy(host, port, api_key=key)
    meta = client.get_server_metadata()
    for k in ("chunk_len", "action_dim", "joint_names", "observation_keys", "cameras", "tasks", "model"):
        assert k in meta, f"metadata lacks {k}: {sorted(meta)}"
    assert meta["action_dim"] == 12 and len(meta["joint_names"]) == 12, meta
    print(f"metadata: K={meta['chunk_len']} keys={meta['observation_keys']} model={meta['model']}")
    for i in range(2):
        out = client.infer(observation(meta))
        actions = out["actions"]
        assert isinstance(actions, np.ndarray), type(actions)
        assert actions.shape == (meta["chunk_len"], 12), actions.shape
        assert actions.dtype == np.float32, actions.dtype
        assert np.isfinite(actions).all(), actions
        assert out["server_timing"]["infer_ms"] > 0, out
        print(f"infer {i}: actions {actions.shape} {actions.dtype}, infer_ms {out['server_timing']['infer_ms']:.2f}")
    try:
        bad = observation(meta)
        bad["observation.state"] = bad["observation.state"][:5]
        client.infer(bad)
        raise AssertionError("a (5,) state was answered")
    except RuntimeError as e:
        assert "observation.state" in str(e), e
        print(f"bad request answered with an error: {str(e).splitlines()[-1]}")
    out = client.infer(observation(meta))
    assert out["actions"].shape == (meta["chunk_len"], 12)
    # real-time chunking: the queued actions under LeRobot's RTC names
    assert meta["real_time_chunking"] is True, meta
    rtc = observation(meta)
    rtc["prev_chunk_left_over"] = out["actions"][10:30]
    rtc["inference_delay"] = 3
    rtc["max_guidance_weight"] = 10.0
    cont = client.infer(rtc)["actions"]
    assert cont.shape == (meta["chunk_len"], 12) and np.isfinite(cont).all(), cont
    print(f"real-time chunking: a chunk continuing {len(rtc['prev_chunk_left_over'])} queued actions")
    for k in (None, key + "x"):
        status = refused(host, port, k)
        assert status == 401, f"key {k!r}: expected HTTP 401, got {status}"
        print(f"key {k!r}: refused with HTTP {status}")
    print("openpi-client check: ok")


if __name__ == "__main__":
    main()
