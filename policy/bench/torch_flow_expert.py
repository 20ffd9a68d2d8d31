#!/usr/bin/env python3
"""PyTorch (CPU, eager) mirror of haptic-policy's flow-matching action expert, for timing
one-chunk inference side by side with the candle version
(`cargo run --release -p haptic-policy --example bench_inference`).

What one timed "chunk" is, as in `policy/src/bench.rs::time_policy` and
`FlowPolicy::act`: build the batch-1 observation tensors from plain values, draw the
noise (600 standard normals), encode the observation once (context + the velocity net's
context terms), 10 Euler steps of the velocity net (a transformer over the K=50 per-step
action tokens), clamp to [-1, 1] and denormalise (min-max), hold the DoF-masked values at
the joint state and hand the actions back as plain floats.
Warm-up: `clamp(iters, 3, 20)` calls, then `iters` timed calls; median / min / mean.

The architecture (layers, sizes, activations, zero-initialised adaLN-Zero layers, the
per-arm shared state projection, the sinusoidal time embedding) follows
`policy/src/model/*.rs` and `ModelConfig::so101` (`policy/src/config.rs`); parameter
names follow ours too (`velocity.blocks.0.film_ctx.weight`, ...). Weights are random:
they do not change the cost.

Parameter counts: `expected_params()` below recomputes the count from the config with
the shapes read off the Rust constructors, independently of the torch modules, and the
script refuses to run when `sum(p.numel())` differs. For the defaults that gives
(checked by hand from the same shapes; candle's `ParamStore::num_params` sums the
element counts of every variable the constructors create, norm statistics are plain
tensors and not counted):

    obs_encoder (state)  27*128+128 + 128*128+128                       =    20,096
    obs_encoder (images) 3*16*25+16 + 16*32*9+32 + 32*32*9+32 + 96*128+128 = 27,520
    task_embedding       3*32                                           =        96
    state_proj           6*32+32 (teacher: 134*32+32)                   =  224 (4,320)
    context              224*256+256 + 256*256+256                      =   123,392
    velocity             input 12*64+64, pos 50*64, ctx_in 256*64+64, time_in 64*64+64,
                         3 x (film_ctx 256*384+384, film_time 64*384+384,
                              qkv 64*192+192, proj 64*64+64,
                              fc1 64*128+128, fc2 128*64+64),
                         final_ctx 256*128+128, final_time 64*128+128, output 64*12+12
                                                                        =   537,228
    tactile_encoder      2 x (8*9+8 + 16*8*9+16 + 400*64+64) + 128*128+128 = 70,336

    Baseline/State = Student/State = 681,036      Teacher/State  = 755,468
    Baseline/Images = Student/Images = 688,460    Teacher/Images = 762,892

Usage: torch_flow_expert.py [--threads 1] [--iters 100] [--modes state,images]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass, field


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    p.add_argument("--iters", type=int, default=100, help="timed chunks per model (default 100)")
    p.add_argument("--steps", type=int, default=10, help="Euler steps per chunk (default 10)")
    p.add_argument(
        "--kinds",
        default="baseline,teacher,student",
        help="comma-separated policy kinds (default all three)",
    )
    p.add_argument(
        "--modes",
        default="state,images",
        help="comma-separated observation modes (default state,images, as our example)",
    )
    p.add_argument(
        "--manual-layer-norm",
        action="store_true",
        help="layer norm from primitive ops (mean, sub, sqr, mean, sqrt, div) as ours "
        "is written, instead of torch's fused F.layer_norm (same maths)",
    )
    p.add_argument(
        "--train-batch",
        type=int,
        default=0,
        help="time optimizer steps (flow-matching loss, backward, AdamW) of the state "
        "models at this batch instead of inference, as our bench_train example does",
    )
    args = p.parse_args(argv)
    if args.threads < 1 or args.iters < 1 or args.steps < 1:
        p.error("--threads, --iters and --steps must be at least 1")
    return args


ARGS = parse_args()
# Before torch loads its OpenMP / MKL runtimes.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = str(ARGS.threads)

import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch import nn  # noqa: E402

# ---------------------------------------------------------------------------------------
# Configuration: ModelConfig::so101 (policy/src/config.rs) and the observation constants
# (policy/src/observation.rs).

ARM_DOF = 6
ARMS = 2
CHUNK_LEN = 50
TACTILE_PADS = 2
TAXEL_ROWS = 10
TAXEL_COLS = 10
TACTILE_ARM = 1
CNN_CHANNELS = (16, 32, 32)  # obs_encoder.rs
LN_EPS = 1e-5  # velocity_net.rs
KINDS = {"baseline": "Baseline", "teacher": "Teacher", "student": "Student"}
MODES = {"state": "State", "images": "Images"}


def arm_dof_mask(left: bool, right: bool) -> list[float]:
    return [1.0 if left else 0.0] * ARM_DOF + [1.0 if right else 0.0] * ARM_DOF


def joint_norm(n: int) -> tuple[list[float], list[float]]:
    mean, std = [], []
    for j in range(n):
        if j % ARM_DOF == ARM_DOF - 1:
            mean.append(50.0)
            std.append(50.0)
        else:
            mean.append(0.0)
            std.append(90.0)
    return mean, std


@dataclass
class ModelConfig:
    kind: str  # "Baseline" | "Teacher" | "Student"
    obs_mode: str  # "State" | "Images"
    arms: int = ARMS
    arm_dof: int = ARM_DOF
    tactile_arm: int = TACTILE_ARM
    action_dim: int = ARMS * ARM_DOF
    chunk_len: int = CHUNK_LEN
    object_dim: int = 15
    cameras: list[str] = field(default_factory=lambda: ["top", "wrist_left", "wrist_right"])
    image_height: int = 48
    image_width: int = 64
    task_masks: list[list[float]] = field(
        default_factory=lambda: [
            arm_dof_mask(True, True),  # egg
            arm_dof_mask(False, True),  # jar
            arm_dof_mask(False, True),  # waffles
        ]
    )
    task_dim: int = 32
    obs_dim: int = 128
    proj_dim: int = 32
    tactile_dim: int = 128
    ctx_dim: int = 256
    hidden_dim: int = 64
    blocks: int = 3
    heads: int = 4
    mlp_ratio: int = 2
    time_dim: int = 64
    euler_steps: int = 10
    tactile_scale_n: float = 9.0

    @property
    def uses_tactile(self) -> bool:
        return self.kind == "Teacher"

    @property
    def state_dim(self) -> int:
        return self.arms * self.arm_dof

    @property
    def chunk_values(self) -> int:
        return self.chunk_len * self.action_dim


def expected_params(cfg: ModelConfig) -> int:
    """The parameter count from the config alone, shape by shape as the Rust
    constructors create them (independent of the torch modules below)."""

    def lin(i, o):
        return i * o + o

    def conv(ci, co, k):
        return ci * co * k * k + co

    if cfg.obs_mode == "State":
        obs = lin(cfg.state_dim + cfg.object_dim, cfg.obs_dim) + lin(cfg.obs_dim, cfg.obs_dim)
    else:
        obs, cin = 0, 3
        for i, cout in enumerate(CNN_CHANNELS):
            obs += conv(cin, cout, 5 if i == 0 else 3)
            cin = cout
        obs += lin(cin * len(cfg.cameras), cfg.obs_dim)
    task = len(cfg.task_masks) * cfg.task_dim
    proj = lin(cfg.arm_dof + (cfg.tactile_dim if cfg.uses_tactile else 0), cfg.proj_dim)
    ctx_in = cfg.obs_dim + cfg.task_dim + cfg.arms * cfg.proj_dim
    context = lin(ctx_in, cfg.ctx_dim) + lin(cfg.ctx_dim, cfg.ctx_dim)
    h, n, c, td, rh = cfg.hidden_dim, cfg.chunk_values, cfg.ctx_dim, cfg.time_dim, cfg.mlp_ratio * cfg.hidden_dim
    k, a = cfg.chunk_len, cfg.action_dim
    block = lin(c, 6 * h) + lin(td, 6 * h) + lin(h, 3 * h) + lin(h, h) + lin(h, rh) + lin(rh, h)
    velocity = (
        lin(a, h) + k * h + lin(c, h) + lin(td, h) + cfg.blocks * block
        + lin(c, 2 * h) + lin(td, 2 * h) + lin(h, a)
    )
    tactile = 0
    if cfg.uses_tactile:
        half = cfg.tactile_dim // 2
        h2, w2 = -(-TAXEL_ROWS // 2), -(-TAXEL_COLS // 2)
        pad = conv(1, 8, 3) + conv(8, 16, 3) + lin(16 * h2 * w2, half)
        tactile = TACTILE_PADS * pad + lin(half * TACTILE_PADS, cfg.tactile_dim)
    return obs + task + proj + context + velocity + tactile


# ---------------------------------------------------------------------------------------
# Layers (policy/src/model/layers.rs).


def zero_linear(in_dim: int, out_dim: int) -> nn.Linear:
    """`linear_zero`: weight and bias start at zero (adaLN-Zero)."""
    lin = nn.Linear(in_dim, out_dim)
    nn.init.zeros_(lin.weight)
    nn.init.zeros_(lin.bias)
    return lin


def layer_norm(x: torch.Tensor) -> torch.Tensor:
    """Layer norm over the last dimension, no learned scale or shift."""
    if ARGS.manual_layer_norm:
        mean = x.mean(-1, keepdim=True)
        xc = x - mean
        var = xc.square().mean(-1, keepdim=True)
        return xc / (var + LN_EPS).sqrt()
    return F.layer_norm(x, (x.shape[-1],), eps=LN_EPS)


class Mlp2(nn.Module):
    """`fc2(SiLU(fc1(x)))`."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int):
        super().__init__()
        self.fc1 = nn.Linear(in_dim, hidden)
        self.fc2 = nn.Linear(hidden, out_dim)

    def forward(self, x):
        return self.fc2(F.silu(self.fc1(x)))


class TimeEmbedding(nn.Module):
    """`time_embedding`: sin then cos of `2 pi t / p`, periods geometric 4e-3 .. 4.
    Ours computes it on the host in f64 each step; here the same f64 maths in torch."""

    def __init__(self, dim: int):
        super().__init__()
        half = dim // 2
        min_p, max_p = 4e-3, 4.0
        periods = [
            min_p * (max_p / min_p) ** ((j / (half - 1)) if half > 1 else 0.0) for j in range(half)
        ]
        self.register_buffer(
            "freq", torch.tensor([math.tau / p for p in periods], dtype=torch.float64), persistent=False
        )

    def forward(self, t: torch.Tensor) -> torch.Tensor:  # t: [B] f32
        arg = t.to(torch.float64)[:, None] * self.freq[None, :]
        return torch.cat([arg.sin(), arg.cos()], dim=1).to(torch.float32)


# ---------------------------------------------------------------------------------------
# Encoders (obs_encoder.rs, tactile_encoder.rs, state_proj.rs).


class StateObsEncoder(Mlp2):
    """`ObsEncoder::State`: MLP over [normalised state; normalised object pose]."""


class ImageEncoder(nn.Module):
    """conv 5x5/2 (16) -> conv 3x3/2 (32) -> conv 3x3/2 (32), SiLU after each, spatial
    mean per camera, cameras concatenated, `fc` to obs_dim, SiLU."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        cin = 3
        for i, cout in enumerate(CNN_CHANNELS):
            k = 5 if i == 0 else 3
            setattr(self, f"conv{i + 1}", nn.Conv2d(cin, cout, k, stride=2, padding=k // 2))
            cin = cout
        self.fc = nn.Linear(cin * len(cfg.cameras), cfg.obs_dim)

    def forward(self, images):  # [B, cams, 3, H, W] in [0, 1]
        b, nc, c, h, w = images.shape
        x = images.reshape(b * nc, c, h, w) - 0.5
        for conv in (self.conv1, self.conv2, self.conv3):
            x = F.silu(conv(x))
        feat = x.mean((2, 3)).reshape(b, -1)
        return F.silu(self.fc(feat))


class PadBranch(nn.Module):
    """1x10x10 -> conv 3x3 (8) -> conv 3x3/2 (16, 5x5) -> flatten (400) -> linear, SiLU
    after each."""

    def __init__(self, out: int):
        super().__init__()
        h2, w2 = -(-TAXEL_ROWS // 2), -(-TAXEL_COLS // 2)
        self.conv1 = nn.Conv2d(1, 8, 3, padding=1)
        self.conv2 = nn.Conv2d(8, 16, 3, stride=2, padding=1)
        self.fc = nn.Linear(16 * h2 * w2, out)

    def forward(self, x):
        x = F.silu(self.conv1(x))
        x = F.silu(self.conv2(x))
        return F.silu(self.fc(x.reshape(x.shape[0], -1)))


class DualTactileEncoder(nn.Module):
    """Two pad branches (`pad0`, `pad1`), concatenated, fused by `fuse` (no activation)."""

    def __init__(self, tactile_dim: int):
        super().__init__()
        half = tactile_dim // 2
        self.pads = TACTILE_PADS
        for p in range(TACTILE_PADS):
            setattr(self, f"pad{p}", PadBranch(half))
        self.fuse = nn.Linear(half * TACTILE_PADS, tactile_dim)

    def forward(self, maps):  # [B, 2, 10, 10], normalised
        feats = [
            getattr(self, f"pad{p}")(maps.narrow(1, p, 1).contiguous()) for p in range(self.pads)
        ]
        return self.fuse(torch.cat(feats, 1))


class StateProjection(nn.Linear):
    """Per-arm shared projection `W [proj, arm_dof (+ tactile)]`: `[q_arm; f]` on the
    tactile arm and `[q_arm; 0]` on the others (teacher), `q_arm` otherwise; the arms'
    tokens concatenated. Parameters `state_proj.{weight,bias}`."""

    def __init__(self, arms, arm_dof, proj_dim, tactile_arm, tactile_dim):
        super().__init__(arm_dof + (tactile_dim or 0), proj_dim)
        self.arms, self.arm_dof = arms, arm_dof
        self.tactile_arm, self.tactile_dim = tactile_arm, tactile_dim

    def forward(self, q, f=None):
        b = q.shape[0]
        q3 = q.reshape(b, self.arms, self.arm_dof)
        if self.tactile_dim is not None:
            if f is None:
                raise ValueError("the teacher's state projection needs the tactile embedding")
            zeros = torch.zeros(b, self.tactile_dim, dtype=f.dtype)
            f3 = torch.stack([f if a == self.tactile_arm else zeros for a in range(self.arms)], 1)
            s = torch.cat([q3, f3], 2)
        else:
            s = q3
        return super().forward(s).reshape(b, -1)


# ---------------------------------------------------------------------------------------
# Velocity network (velocity_net.rs).


class Block(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        h, rh = cfg.hidden_dim, cfg.mlp_ratio * cfg.hidden_dim
        self.film_ctx = zero_linear(cfg.ctx_dim, 6 * h)
        self.film_time = zero_linear(cfg.time_dim, 6 * h)
        self.qkv = nn.Linear(h, 3 * h)
        self.proj = nn.Linear(h, h)
        self.fc1 = nn.Linear(h, rh)
        self.fc2 = nn.Linear(rh, h)


def modulate(x, shift, scale):
    return x * (1.0 + scale) + shift


class VelocityNet(nn.Module):
    """Transformer over the K action tokens: `h_k = input(x_k) + pos_k + ctx_in(c) +
    time_in(phi(t))`; per block (adaLN-Zero) `h += g1 * attn(mod(LN(h), s1, c1))`,
    `h += g2 * fc2(SiLU(fc1(mod(LN(h), s2, c2))))` with the six vectors from
    `film_ctx(c) + film_time(phi(t))`; then `output(mod(LN(h), s, c))`."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        h, c, td = cfg.hidden_dim, cfg.ctx_dim, cfg.time_dim
        self.input = nn.Linear(cfg.action_dim, h)
        self.pos = nn.Parameter(torch.randn(cfg.chunk_len, h) * 0.02)
        self.ctx_in = nn.Linear(c, h)
        self.time_in = nn.Linear(td, h)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.blocks))
        self.final_ctx = zero_linear(c, 2 * h)
        self.final_time = zero_linear(td, 2 * h)
        self.output = zero_linear(h, cfg.action_dim)
        self.hidden, self.heads = h, cfg.heads
        self.k, self.a = cfg.chunk_len, cfg.action_dim

    def prepare(self, c):
        """`PreparedContext`: `ctx_in(c)`, each block's `film_ctx(c)` and `final_ctx(c)`."""
        return (
            self.ctx_in(c)[:, None],
            [blk.film_ctx(c)[:, None] for blk in self.blocks],
            self.final_ctx(c)[:, None],
        )

    def attention(self, blk, y):
        b, k, h = y.shape
        nh, dh = self.heads, h // self.heads
        q, kk, v = (
            t.reshape(b, k, nh, dh).transpose(1, 2) for t in blk.qkv(y).split(h, dim=2)
        )
        att = torch.softmax(q @ kk.transpose(-1, -2) / math.sqrt(dh), dim=-1)
        return blk.proj((att @ v).transpose(1, 2).reshape(b, k, h))

    def forward(self, prepared, x_t, temb):
        h_ctx, films, final = prepared
        b, hd = x_t.shape[0], self.hidden
        h = self.input(x_t.reshape(b, self.k, self.a)) + self.pos + h_ctx + self.time_in(temb)[:, None]
        for blk, film_c in zip(self.blocks, films):
            m = (film_c + blk.film_time(temb)[:, None]).split(hd, dim=2)
            h = h + m[2] * self.attention(blk, modulate(layer_norm(h), m[0], m[1]))
            y = blk.fc2(F.silu(blk.fc1(modulate(layer_norm(h), m[3], m[4]))))
            h = h + m[5] * y
        f = (final + self.final_time(temb)[:, None]).split(hd, dim=2)
        return self.output(modulate(layer_norm(h), f[0], f[1])).reshape(b, -1)


# ---------------------------------------------------------------------------------------
# The model (flow_model.rs) and the policy around it (flow_policy.rs).


class FlowModel(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.obs_encoder = StateObsEncoder(
            cfg.state_dim + cfg.object_dim, cfg.obs_dim, cfg.obs_dim
        ) if cfg.obs_mode == "State" else ImageEncoder(cfg)
        self.task_embedding = nn.Embedding(len(cfg.task_masks), cfg.task_dim)
        self.state_proj = StateProjection(
            cfg.arms,
            cfg.arm_dof,
            cfg.proj_dim,
            cfg.tactile_arm,
            cfg.tactile_dim if cfg.uses_tactile else None,
        )
        self.tactile_encoder = DualTactileEncoder(cfg.tactile_dim) if cfg.uses_tactile else None
        ctx_in = cfg.obs_dim + cfg.task_dim + cfg.arms * cfg.proj_dim
        self.context_mlp = Mlp2(ctx_in, cfg.ctx_dim, cfg.ctx_dim)
        self.velocity = VelocityNet(cfg)
        self.time_embedding = TimeEmbedding(cfg.time_dim)
        sm, ss = joint_norm(cfg.state_dim)
        am, ast = joint_norm(cfg.action_dim)
        for name, vals in (
            ("state_mean", sm),
            ("state_std", ss),
            ("action_mean", am),
            ("action_std", ast),
            ("object_mean", [0.0] * cfg.object_dim),
            ("object_std", [1.0] * cfg.object_dim),
        ):
            self.register_buffer(name, torch.tensor([vals], dtype=torch.float32), persistent=False)

    def named_params_as_ours(self):
        """Parameter names as the Rust model names them (`context.*` is `context_mlp`
        here only because `context` is the method)."""
        for name, p in self.named_parameters():
            yield name.replace("context_mlp.", "context.", 1), p

    def context(self, obs):
        q = (obs["state"] - self.state_mean) / self.state_std
        if self.cfg.obs_mode == "State":
            p = (obs["object_pose"] - self.object_mean) / self.object_std
            obs_feat = self.obs_encoder(torch.cat([q, p], 1))
        else:
            obs_feat = self.obs_encoder(obs["images"])
        task = self.task_embedding(obs["task"])
        f = None
        if self.tactile_encoder is not None and obs.get("tactile") is not None:
            f = self.tactile_encoder(obs["tactile"] / self.cfg.tactile_scale_n)
        tokens = self.state_proj(q, f)
        return self.context_mlp(torch.cat([obs_feat, task, tokens], 1))

    def sample(self, obs, noise, steps):
        b = noise.shape[0]
        k, a = self.cfg.chunk_len, self.cfg.action_dim
        prepared = self.velocity.prepare(self.context(obs))
        dt = 1.0 / steps
        x = noise
        for i in range(steps):
            t = torch.full((b,), float(i * dt), dtype=torch.float32)
            v = self.velocity(prepared, x, self.time_embedding(t))
            x = x + v * dt
        return x.clamp(-1.0, 1.0).reshape(b, k, a) * self.action_std + self.action_mean


def frame_chw(rgb: bytes, width: int, height: int, h: int, w: int) -> torch.Tensor:
    """`batch.rs::frame_chw`: RGB bytes -> `[3, h, w]` in [0, 1], box-filtered down
    (adaptive average pooling is the same box filter when the sizes divide evenly, as
    in the benchmark, where frames come at the model's resolution)."""
    x = torch.frombuffer(bytearray(rgb), dtype=torch.uint8).reshape(height, width, 3)
    x = x.permute(2, 0, 1).to(torch.float32)
    if (height, width) != (h, w):
        x = F.adaptive_avg_pool2d(x, (h, w))
    return x / 255.0


class FlowPolicy:
    """`FlowPolicy::act`: one chunk per call, noise from a seeded generator."""

    def __init__(self, model: FlowModel, seed: int = 0):
        self.model = model
        self.gen = torch.Generator().manual_seed(seed)
        self.euler_steps = model.cfg.euler_steps

    def obs_tensors(self, o):
        """`ObsTensors::from_observations` for one observation."""
        cfg = self.model.cfg
        if len(o["joint_state"]) != cfg.state_dim or o["task_index"] >= len(cfg.task_masks):
            raise ValueError("bad observation")
        t = {
            "state": torch.tensor([o["joint_state"]], dtype=torch.float32),
            "task": torch.tensor([o["task_index"]], dtype=torch.long),
        }
        if cfg.obs_mode == "State":
            t["object_pose"] = torch.tensor([o["object_pose"]], dtype=torch.float32)
        else:
            frames = {f["camera"]: f for f in o["images"]}
            t["images"] = torch.stack(
                [
                    frame_chw(frames[c]["rgb"], frames[c]["width"], frames[c]["height"],
                              cfg.image_height, cfg.image_width)
                    for c in cfg.cameras
                ]
            )[None]
        if cfg.uses_tactile:
            t["tactile"] = torch.tensor([o["tactile"]], dtype=torch.float32)
        return t

    def act(self, o) -> list[float]:
        cfg = self.model.cfg
        if cfg.uses_tactile and o.get("tactile") is None:
            raise ValueError("observation.tactile missing")
        obs = self.obs_tensors(o)
        noise = torch.randn(1, cfg.chunk_values, generator=self.gen)
        chunk = self.model.sample(obs, noise, self.euler_steps)[0]  # [K, A]
        mask = torch.tensor(cfg.task_masks[o["task_index"]])
        if len(o["joint_state"]) == cfg.action_dim:
            chunk = torch.where(mask == 0.0, obs["state"], chunk)
        return chunk.reshape(-1).tolist()


def synthetic_observation(cfg: ModelConfig):
    """`bench.rs::synthetic_observation`: arms at zero, grippers at 50, an object pose,
    mid-grey frames at the model's resolution, a light 1.5 N touch, task 0."""
    js = [50.0 if j % cfg.arm_dof == cfg.arm_dof - 1 else 0.0 for j in range(cfg.state_dim)]
    pose = [0.0] * cfg.object_dim
    if cfg.object_dim > 3:
        pose[3] = 1.0
    images = None
    if cfg.obs_mode == "Images":
        images = [
            {"camera": c, "width": cfg.image_width, "height": cfg.image_height,
             "rgb": bytes([128]) * (cfg.image_width * cfg.image_height * 3)}
            for c in cfg.cameras
        ]
    return {
        "joint_state": js,
        "object_pose": pose,
        "images": images,
        "tactile": [[[1.5] * TAXEL_COLS for _ in range(TAXEL_ROWS)] for _ in range(TACTILE_PADS)],
        "task_index": 0,
    }


def time_policy(policy: FlowPolicy, obs, iters: int):
    """`bench.rs::time_policy`: clamp(iters, 3, 20) warm-up calls, then `iters` timed."""
    for _ in range(min(max(iters, 3), 20)):
        policy.act(obs)
    ms = []
    for _ in range(iters):
        t0 = time.perf_counter()
        policy.act(obs)
        ms.append((time.perf_counter() - t0) * 1e3)
    ms.sort()
    n = len(ms)
    median = ms[n // 2] if n % 2 == 1 else 0.5 * (ms[n // 2 - 1] + ms[n // 2])
    return median, ms[0], sum(ms) / n


def time_training(cfg: ModelConfig, b: int, iters: int):
    """`examples/bench_train.rs`: one optimizer step on a synthetic batch (the cost does
    not depend on the values): SmolVLA flow times, x_t = t a + (1 - t) x_0, loss the
    mean squared velocity error, backward, AdamW. Returns the mean ms of forward,
    backward and the update over `iters` steps after 2 warm-up steps."""
    model = FlowModel(cfg).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    o = synthetic_observation(cfg)
    obs = {
        "state": torch.tensor([o["joint_state"]] * b, dtype=torch.float32),
        "object_pose": torch.tensor([o["object_pose"]] * b, dtype=torch.float32),
        "task": torch.zeros(b, dtype=torch.long),
    }
    if cfg.uses_tactile:
        obs["tactile"] = torch.tensor([o["tactile"]] * b, dtype=torch.float32)
    a = torch.zeros(b, cfg.chunk_values)
    fwd = bwd = upd = 0.0
    for i in range(iters + 2):
        t0 = time.perf_counter()
        x0 = torch.randn(b, cfg.chunk_values)
        t = 1.0 - (0.999 * torch.rand(b) ** (2.0 / 3.0) + 0.001)
        xt = t[:, None] * a + (1.0 - t[:, None]) * x0
        v = model.velocity(model.velocity.prepare(model.context(obs)), xt, model.time_embedding(t))
        loss = ((v - (a - x0)) ** 2).mean()
        t1 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t2 = time.perf_counter()
        opt.step()
        t3 = time.perf_counter()
        if i >= 2:
            fwd += t1 - t0
            bwd += t2 - t1
            upd += t3 - t2
    return 1e3 * fwd / iters, 1e3 * bwd / iters, 1e3 * upd / iters


def main_training():
    for kind in ("Baseline", "Teacher", "Student"):
        cfg = ModelConfig(kind, "State", euler_steps=ARGS.steps)
        f, bk, u = time_training(cfg, ARGS.train_batch, ARGS.iters)
        step = f + bk + u
        print(
            f"{kind}/State, batch {ARGS.train_batch}: {1e3 / step:.1f} steps/s "
            f"({step:.1f} ms a step: forward {f:.1f}, backward {bk:.1f}, AdamW {u:.1f})",
            flush=True,
        )


def main():
    torch.set_num_threads(ARGS.threads)
    try:
        torch.set_num_interop_threads(ARGS.threads)
    except RuntimeError:
        pass
    torch.manual_seed(0)
    kinds = [KINDS[k.strip().lower()] for k in ARGS.kinds.split(",") if k.strip()]
    modes = [MODES[m.strip().lower()] for m in ARGS.modes.split(",") if m.strip()]
    print(f"threads: {torch.get_num_threads()}")
    print(
        f"torch {torch.__version__} (eager, CPU, inference_mode, float32"
        f"{', manual layer norm' if ARGS.manual_layer_norm else ''})"
    )
    sys.stdout.flush()
    if ARGS.train_batch > 0:
        main_training()
        return
    with torch.inference_mode():
        for kind in kinds:
            for mode in modes:
                cfg = ModelConfig(kind, mode, euler_steps=ARGS.steps)
                model = FlowModel(cfg).eval()
                n = sum(p.numel() for _, p in model.named_params_as_ours())
                want = expected_params(cfg)
                if n != want:
                    sys.exit(f"{kind}/{mode}: {n} parameters in torch, {want} from the config")
                policy = FlowPolicy(model, seed=0)
                med, lo, mean = time_policy(policy, synthetic_observation(cfg), ARGS.iters)
                print(
                    f"{kind}/{mode}: {n} parameters, {med:.2f} ms median "
                    f"({lo:.2f} min, {mean:.2f} mean) per chunk",
                    flush=True,
                )


if __name__ == "__main__":
    main()
