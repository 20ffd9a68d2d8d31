#!/usr/bin/env python3
"""Serve a LeRobot policy (ACT, SmolVLA, pi0, diffusion, ...) from a local checkpoint
folder over the openpi WebSocket protocol, so that `haptic-twin eval --policy
ws://HOST:PORT` scores it in the twin, like our own checkpoints.

The protocol is the one `haptic-twin serve` speaks: msgpack frames with numpy arrays
in openpi-client's encoding (never pickle). On connect the server sends a metadata map
(`chunk_len`, `action_dim`, `joint_names`, `observation_keys`, `cameras` name ->
[height, width], `tasks`, `model`); each request is a map keyed by LeRobot feature
names (`observation.state`, `observation.images.<camera>` (H, W, 3) uint8, `task`, ...)
and gets `{"actions": (K, D) float32, "server_timing": {"infer_ms": ...}}`, or a text
frame naming what was wrong. `GET /healthz` answers 200; with `--api-key-file`, a
client must send `Authorization: Api-Key <key>` or is refused with HTTP 401.

Needs, besides LeRobot (which brings torch, numpy and msgpack): `pip install
websockets`. The arrays' codec is the few lines below over `msgpack`, not
openpi-client, whose numpy<2 pin would downgrade a LeRobot environment. The
checkpoint folder is what LeRobot's training writes under
`outputs/train/<run>/checkpoints/<step>/pretrained_model/` (config.json,
model.safetensors and the policy's pre/post-processor files).

    python examples/lerobot_policy_server.py --checkpoint path/to/pretrained_model --port 8000
"""

from __future__ import annotations

import argparse
import http
import logging
import sys
import time
import traceback
from pathlib import Path

# The twin's joint order (left arm then right arm), for checkpoints trained on
# `haptic-twin generate` datasets (12 action values).
TWIN_JOINTS = [
    f"{arm}_{joint}"
    for arm in ("left", "right")
    for joint in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
]
IMAGE_PREFIX = "observation.images."

log = logging.getLogger("lerobot_policy_server")


# --- The codec: openpi-client's msgpack_numpy format over plain `msgpack` ------------
#
# A numpy array is the map {b"__ndarray__": True, b"data": raw bytes (C order),
# b"dtype": dtype.str ("<f4", "|u1", ...), b"shape": [...]}, a numpy scalar
# {b"__npgeneric__": True, b"data": value, b"dtype": dtype.str}; the keys are msgpack
# bin strings, other maps' keys plain strings (decoding takes either, as the twin's
# remote/src/codec.rs does). Only booleans, integers and floats are packed or read:
# object, void, complex, string and datetime dtypes are refused, so nothing in a frame
# is ever turned into an object.

PLAIN_KINDS = "biuf"


def _dtype(s, what: str):
    import numpy as np

    if isinstance(s, bytes):
        s = s.decode("ascii", "replace")
    if not isinstance(s, str) or len(s) < 3 or s[0] not in "<>=|" or s[1] not in PLAIN_KINDS or not s[2:].isdigit():
        raise ValueError(f"{what}: dtype {s!r} refused (plain bool, int or float dtypes only, such as '<f4' or '|u1')")
    try:
        return np.dtype(s)
    except TypeError:
        raise ValueError(f"{what}: dtype {s!r} is not a numpy dtype") from None


def _field(obj: dict, name: str):
    return obj[name.encode()] if name.encode() in obj else obj.get(name)


def pack_array(obj):
    """msgpack's `default` hook: numpy arrays and scalars in openpi-client's encoding."""
    import numpy as np

    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind not in PLAIN_KINDS:
        raise ValueError(f"dtype {obj.dtype} is not sent (plain bool, int or float dtypes only)")
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot encode {type(obj).__name__}")


def unpack_array(obj: dict):
    """msgpack's `object_hook`: a map in openpi-client's encoding back to numpy
    (read-only arrays over the frame's bytes), checked against its dtype and shape."""
    import numpy as np

    if _field(obj, "__ndarray__") is not None:
        dtype = _dtype(_field(obj, "dtype"), "numpy array")
        shape, data = _field(obj, "shape"), _field(obj, "data")
        if not isinstance(shape, (list, tuple)) or not all(isinstance(d, int) and d >= 0 for d in shape):
            raise ValueError(f"numpy array: shape {shape!r} is not a list of non-negative integers")
        if not isinstance(data, bytes):
            raise ValueError(f"numpy array: data is {type(data).__name__}, expected bytes")
        count = 1
        for d in shape:
            count *= d
        if len(data) != count * dtype.itemsize:
            raise ValueError(f"numpy array: {len(data)} data bytes for shape {list(shape)} of {dtype.str} (expected {count * dtype.itemsize})")
        return np.frombuffer(data, dtype=dtype).reshape(shape)
    if _field(obj, "__npgeneric__") is not None:
        dtype = _dtype(_field(obj, "dtype"), "numpy scalar")
        data = _field(obj, "data")
        if not isinstance(data, (bool, int, float)):
            raise ValueError(f"numpy scalar: data {data!r} is not a number")
        return dtype.type(data)
    return obj


def packb(obj) -> bytes:
    import msgpack

    return msgpack.packb(obj, default=pack_array, use_bin_type=True)


def unpackb(frame: bytes):
    import msgpack

    return msgpack.unpackb(frame, object_hook=unpack_array, raw=False)


class LeRobotModel:
    """A LeRobot policy with its pre- and post-processors: one observation map of numpy
    arrays in, one (K, D) float32 chunk out."""

    def __init__(self, checkpoint: Path, device: str):
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        self.torch = torch
        self.cfg = PreTrainedConfig.from_pretrained(str(checkpoint))
        self.cfg.device = device
        self.policy = get_policy_class(self.cfg.type).from_pretrained(str(checkpoint), config=self.cfg)
        self.policy.to(device)
        self.policy.eval()
        self.pre, self.post = make_pre_post_processors(self.cfg, pretrained_path=str(checkpoint))
        self.device = device
        self.inputs = dict(self.cfg.input_features)
        action = self.cfg.output_features["action"]
        self.action_dim = int(action.shape[0])
        # the chunk the policy plans: ACT/SmolVLA/pi0 name it chunk_size; diffusion
        # executes n_action_steps of its horizon
        self.chunk_len = int(getattr(self.cfg, "chunk_size", None) or getattr(self.cfg, "n_action_steps", 1))

    def metadata(self, tasks: list[str]) -> dict:
        cameras = {
            key[len(IMAGE_PREFIX):]: [int(f.shape[1]), int(f.shape[2])]
            for key, f in self.inputs.items()
            if key.startswith(IMAGE_PREFIX)
        }
        keys = list(self.inputs) + ["task"]
        meta = {
            "chunk_len": self.chunk_len,
            "action_dim": self.action_dim,
            "joint_names": TWIN_JOINTS if self.action_dim == len(TWIN_JOINTS) else [f"a{i}" for i in range(self.action_dim)],
            "observation_keys": keys,
            "cameras": cameras,
            "tasks": tasks,
            "model": {"kind": f"lerobot/{self.cfg.type}", "obs_mode": "images" if cameras else "state"},
        }
        state = self.inputs.get("observation.state")
        if state is not None:
            meta["state_dim"] = int(state.shape[0])
        env = self.inputs.get("observation.environment_state")
        if env is not None:
            meta["environment_dim"] = int(env.shape[0])
        return meta

    def check(self, obs: dict) -> None:
        """Names the first missing, misshapen or non-finite input (ValueError)."""
        import numpy as np

        for key, feature in self.inputs.items():
            if key not in obs:
                raise ValueError(f"`{key}`: missing (the policy needs it)")
            a = obs[key]
            if not isinstance(a, np.ndarray):
                raise ValueError(f"`{key}`: expected a numpy array, got {type(a).__name__}")
            if key.startswith(IMAGE_PREFIX):
                if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
                    raise ValueError(f"`{key}`: expected (H, W, 3) uint8, got {a.shape} {a.dtype}")
            else:
                if a.dtype.kind != "f" or tuple(a.shape) != tuple(feature.shape):
                    raise ValueError(f"`{key}`: expected {tuple(feature.shape)} float, got {a.shape} {a.dtype}")
                if not np.isfinite(a).all():
                    raise ValueError(f"`{key}`: values must be finite")
        if not isinstance(obs.get("task", ""), str):
            raise ValueError("`task`: expected a string (the instruction)")

    def infer(self, obs: dict):
        torch = self.torch
        batch = {}
        for key, feature in self.inputs.items():
            a = obs[key]
            if key.startswith(IMAGE_PREFIX):
                t = torch.from_numpy(a.copy()).permute(2, 0, 1).float().div(255.0).unsqueeze(0)
                h, w = int(feature.shape[1]), int(feature.shape[2])
                if tuple(t.shape[-2:]) != (h, w):
                    t = torch.nn.functional.interpolate(t, size=(h, w), mode="bilinear", align_corners=False)
                batch[key] = t
            else:
                batch[key] = torch.from_numpy(a.astype("float32")).unsqueeze(0)
        batch["task"] = [obs.get("task", "")]
        with torch.inference_mode():
            batch = self.pre(batch)
            chunk = self.policy.predict_action_chunk(batch)
            chunk = self.post(chunk)
        chunk = chunk.reshape(-1, self.action_dim)[: self.chunk_len]
        return chunk.detach().to("cpu").float().numpy()


def make_handler(model, meta: dict):
    """The connection handler: metadata, then one reply per request. A close from
    either side ends it with a close frame; a normal close (1000, 1001) is logged as a
    disconnect, any other end of the connection in one line, never as a traceback."""
    import numpy as np
    from websockets.exceptions import ConnectionClosed, ConnectionClosedOK

    meta_frame = packb(meta)

    def reply(frame):
        if isinstance(frame, str):
            return "bad request: a text frame; requests are binary msgpack frames"
        try:
            obs = unpackb(frame)
            if not isinstance(obs, dict):
                raise ValueError(f"expected a map, got {type(obs).__name__}")
            model.check(obs)
        except Exception as e:  # the protocol's error channel: one text frame
            return f"bad request: {e}"
        try:
            t0 = time.perf_counter()
            actions = model.infer(obs)
            infer_ms = (time.perf_counter() - t0) * 1e3
            if not np.isfinite(actions).all():
                raise ValueError("the policy returned non-finite actions")
        except Exception as e:
            log.warning("inference failed: %s: %s", type(e).__name__, e)
            return "inference failed:\n" + traceback.format_exc()
        return packb({"actions": np.asarray(actions, dtype=np.float32), "server_timing": {"infer_ms": infer_ms}})

    def handler(ws):
        peer = ws.remote_address
        log.info("%s connected", peer)
        try:
            ws.send(meta_frame)
            while True:
                ws.send(reply(ws.recv()))
        except ConnectionClosedOK as e:
            log.info("%s disconnected (%s)", peer, close_text(e))
        except ConnectionClosed as e:
            log.warning("%s: connection ended abnormally (%s)", peer, close_text(e))
        except Exception as e:  # a bug here: one line, and websockets closes with 1011
            log.error("%s: handler error: %s: %s", peer, type(e).__name__, e)
            ws.close(1011, "internal error")

    return handler


def close_text(e) -> str:
    """Who closed, with which code (a ConnectionClosed exception), for the log."""
    if e.rcvd is not None and (e.sent is None or e.rcvd_then_sent):
        return f"client sent {e.rcvd.code}{' ' + e.rcvd.reason if e.rcvd.reason else ''}"
    if e.sent is not None:
        return f"server sent {e.sent.code}{' ' + e.sent.reason if e.sent.reason else ''}"
    return "no close frame"


def make_process_request(api_key: str | None):
    def process_request(connection, request):
        if request.path.split("?")[0] == "/healthz":
            return connection.respond(http.HTTPStatus.OK, "ok\n")
        if api_key is not None:
            given = request.headers.get("Authorization", "")
            if given.strip() != f"Api-Key {api_key}":
                log.warning("%s refused (HTTP 401): wrong or missing API key", connection.remote_address)
                return connection.respond(http.HTTPStatus.UNAUTHORIZED, "wrong or missing API key\n")
        return None

    return process_request


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, type=Path, help="LeRobot pretrained_model folder (config.json, model.safetensors, processors)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, mps")
    p.add_argument("--api-key-file", type=Path, help="file whose first line is the key clients must send")
    p.add_argument("--max-frame-mib", type=int, default=16, help="largest request accepted (MiB)")
    p.add_argument(
        "--task",
        action="append",
        default=[],
        help="an instruction the policy was trained on (repeatable; listed in the metadata)",
    )
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if not (a.checkpoint / "config.json").is_file():
        p.error(f"--checkpoint {a.checkpoint}: no config.json there (give LeRobot's pretrained_model folder)")
    api_key = None
    if a.api_key_file is not None:
        api_key = a.api_key_file.read_text().splitlines()[0].strip() if a.api_key_file.is_file() else ""
        if not api_key:
            p.error(f"--api-key-file {a.api_key_file}: no key in that file")
    import websockets.sync.server

    model = LeRobotModel(a.checkpoint, a.device)
    meta = model.metadata(a.task)
    with websockets.sync.server.serve(
        make_handler(model, meta),
        a.host,
        a.port,
        compression=None,
        max_size=a.max_frame_mib << 20,
        process_request=make_process_request(api_key),
    ) as server:
        host, port = server.socket.getsockname()[:2]
        print(f"lerobot_policy_server: listening on ws://{host}:{port} ({meta['model']['kind']}, K = {meta['chunk_len']}); Ctrl-C stops", flush=True)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
