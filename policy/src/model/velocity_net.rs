//! The velocity network `v_θ(x_t, t | c)`: a small transformer over the chunk's `K`
//! per-step action tokens (SmolVLA's action expert at laptop scale).
//!
//! Why tokens: the first version flattened the 50 × 12 = 600-value chunk through a
//! 256-wide MLP; a field that must carry `x_t`'s 600 dimensions through 256 cannot,
//! so sampled chunks kept part of their initial noise and the loss floored (issue
//! #13). Here every step keeps its own `hidden_dim`-wide token, self-attention runs
//! over the horizon, and the context and flow time condition every token through
//! adaLN-Zero (DiT's per-block shift, scale and gate).

use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, Linear, VarBuilder};

use super::kernels;
use super::layers::linear_zero;
use crate::config::ModelConfig;

const LN_EPS: f64 = 1e-5;
/// Modulation vectors per block: shift, scale, gate for attention and for the MLP.
const MODS: usize = 6;

/// One transformer block with adaLN-Zero conditioning:
///
/// ```text
/// [s1, c1, g1, s2, c2, g2] = film_ctx(c) + film_time(φ(t))       (per sample)
/// h += g1 · attn(LN(h) · (1 + c1) + s1)
/// h += g2 · fc2(SiLU(fc1(LN(h) · (1 + c2) + s2)))
/// ```
///
/// `film_*` start at zero, so every block starts as the identity.
#[derive(Debug, Clone)]
struct Block {
    film_ctx: Linear,
    film_time: Linear,
    qkv: Linear,
    proj: Linear,
    fc1: Linear,
    fc2: Linear,
}

/// Transformer over `K` action tokens. Input `x_t` `[B, K · A]` (normalised actions,
/// step-major), flow time `t` (per sample) and context `c` `[B, ctx_dim]`; output the
/// velocity `[B, K · A]`.
///
/// `h_k = input(x_{t,k}) + pos_k + ctx_in(c) + time_in(φ(t))` for step `k`, then
/// `blocks` blocks (above, `heads` attention heads over the horizon), then
/// `output(LN(h) · (1 + c) + s)` with `[s, c] = final_ctx(c) + final_time(φ(t))`
/// (`output` zero-initialised). `φ` is the sinusoidal time embedding.
///
/// Weights (`H` = `hidden_dim`): `input` `[H, A]`, `pos` `[K, H]`, `ctx_in` `[H, ctx]`,
/// `time_in` `[H, time_dim]`, `blocks.{i}.film_ctx` `[6H, ctx]`,
/// `blocks.{i}.film_time` `[6H, time_dim]`, `blocks.{i}.qkv` `[3H, H]`,
/// `blocks.{i}.proj` `[H, H]`, `blocks.{i}.fc1` `[rH, H]`, `blocks.{i}.fc2` `[H, rH]`,
/// `final_ctx` `[2H, ctx]`, `final_time` `[2H, time_dim]`, `output` `[A, H]`.
#[derive(Debug, Clone)]
pub struct VelocityNet {
    input: Linear,
    pos: Tensor,
    ctx_in: Linear,
    time_in: Linear,
    blocks: Vec<Block>,
    final_ctx: Linear,
    final_time: Linear,
    output: Linear,
    hidden: usize,
    heads: usize,
    chunk_len: usize,
    action_dim: usize,
    time_dim: usize,
}

/// The context's share of the velocity network, computed once per chunk and reused
/// by every Euler step.
#[derive(Debug, Clone)]
pub struct PreparedContext {
    /// `ctx_in(c)`, `[B, 1, H]`.
    h_ctx: Tensor,
    /// `film_ctx(c)` per block, `[B, 1, 6H]`.
    film: Vec<Tensor>,
    /// `final_ctx(c)`, `[B, 1, 2H]`.
    final_film: Tensor,
}

/// `l` over the tokens of `x` `[B, K, in]` as one `[B·K, in]` matrix product (candle
/// would otherwise broadcast the weight to `B` small batched products), in one op
/// ([`kernels::linear`]).
fn per_token(l: &Linear, x: &Tensor) -> Result<Tensor> {
    match l.bias() {
        Some(bias) => kernels::linear(x, l.weight(), bias),
        None => {
            let (b, k, d) = x.dims3()?;
            let y = x.reshape((b * k, d))?.matmul(&l.weight().t()?)?;
            let o = y.dim(1)?;
            y.reshape((b, k, o))
        }
    }
}

impl VelocityNet {
    /// Builds the network for `cfg` under `vb` (`velocity.*`).
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let (h, c, td, k, a) = (
            cfg.hidden_dim,
            cfg.ctx_dim,
            cfg.time_dim,
            cfg.chunk_len,
            cfg.action_dim,
        );
        let blocks = (0..cfg.blocks)
            .map(|i| {
                let vb = vb.pp(format!("blocks.{i}"));
                Ok(Block {
                    film_ctx: linear_zero(c, MODS * h, vb.pp("film_ctx"))?,
                    film_time: linear_zero(td, MODS * h, vb.pp("film_time"))?,
                    qkv: candle_nn::linear(h, 3 * h, vb.pp("qkv"))?,
                    proj: candle_nn::linear(h, h, vb.pp("proj"))?,
                    fc1: candle_nn::linear(h, cfg.mlp_ratio * h, vb.pp("fc1"))?,
                    fc2: candle_nn::linear(cfg.mlp_ratio * h, h, vb.pp("fc2"))?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        // learned positional embedding, small so the action values dominate at first
        let pos = vb.get_with_hints(
            (k, h),
            "pos",
            Init::Randn {
                mean: 0.0,
                stdev: 0.02,
            },
        )?;
        Ok(Self {
            input: candle_nn::linear(a, h, vb.pp("input"))?,
            pos,
            ctx_in: candle_nn::linear(c, h, vb.pp("ctx_in"))?,
            time_in: candle_nn::linear(td, h, vb.pp("time_in"))?,
            blocks,
            final_ctx: linear_zero(c, 2 * h, vb.pp("final_ctx"))?,
            final_time: linear_zero(td, 2 * h, vb.pp("final_time"))?,
            output: linear_zero(h, a, vb.pp("output"))?,
            hidden: h,
            heads: cfg.heads,
            chunk_len: k,
            action_dim: a,
            time_dim: td,
        })
    }

    /// Width of the time embedding this network expects.
    pub fn time_dim(&self) -> usize {
        self.time_dim
    }

    /// Precomputes the context terms for `c` `[B, ctx_dim]`.
    pub fn prepare(&self, c: &Tensor) -> Result<PreparedContext> {
        Ok(PreparedContext {
            h_ctx: self.ctx_in.forward(c)?.unsqueeze(1)?,
            film: self
                .blocks
                .iter()
                .map(|b| b.film_ctx.forward(c)?.unsqueeze(1))
                .collect::<Result<Vec<_>>>()?,
            final_film: self.final_ctx.forward(c)?.unsqueeze(1)?,
        })
    }

    /// Multi-head self-attention over the `K` tokens of `y` `[B, K, H]`.
    fn attention(&self, block: &Block, y: &Tensor) -> Result<Tensor> {
        let qkv = per_token(&block.qkv, y)?;
        per_token(&block.proj, &kernels::attention(&qkv, self.heads)?)
    }

    /// Velocity `[B, K·A]` at `x_t` `[B, K·A]` for time embeddings `temb`
    /// `[B, time_dim]` (see [`super::layers::time_embedding`]).
    pub fn forward(&self, ctx: &PreparedContext, x_t: &Tensor, temb: &Tensor) -> Result<Tensor> {
        let b = x_t.dim(0)?;
        let (k, a, hd) = (self.chunk_len, self.action_dim, self.hidden);
        let tokens = x_t.reshape((b, k, a))?;
        let t_h = self.time_in.forward(temb)?.unsqueeze(1)?;
        let h = per_token(&self.input, &tokens)?;
        let h = kernels::add_broadcast(&h, &self.pos)?;
        let mut h = kernels::add_broadcast(&h, &(&ctx.h_ctx + t_h)?)?;
        debug_assert_eq!(h.dims(), [b, k, hd]);
        for (block, film_c) in self.blocks.iter().zip(&ctx.film) {
            let film = (film_c + block.film_time.forward(temb)?.unsqueeze(1)?)?;
            let m = |i: usize| film.narrow(2, i * hd, hd);
            let y = kernels::layer_norm_modulate(&h, &m(0)?, &m(1)?, LN_EPS)?;
            h = kernels::gated_residual(&h, &self.attention(block, &y)?, &m(2)?)?;
            let y = kernels::layer_norm_modulate(&h, &m(3)?, &m(4)?, LN_EPS)?;
            let y = per_token(&block.fc2, &kernels::silu(&per_token(&block.fc1, &y)?)?)?;
            h = kernels::gated_residual(&h, &y, &m(5)?)?;
        }
        let film = (&ctx.final_film + self.final_time.forward(temb)?.unsqueeze(1)?)?;
        let y = kernels::layer_norm_modulate(
            &h,
            &film.narrow(2, 0, hd)?,
            &film.narrow(2, hd, hd)?,
            LN_EPS,
        )?;
        per_token(&self.output, &y)?.reshape((b, k * a))
    }
}
