//! The velocity network `v_θ(x_t, t | c)` over a flattened action chunk.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder};

use super::layers::{layer_norm, linear_zero};
use crate::config::ModelConfig;

const LN_EPS: f64 = 1e-5;

/// One residual block: `h += fc2(SiLU(fc1(LN(h) · (1 + scale) + shift)))`, with
/// `[scale; shift] = film_ctx(c) + film_time(φ(t))`. `film_*` and `fc2` start at
/// zero, so every block starts as the identity (adaLN-Zero).
#[derive(Debug, Clone)]
struct Block {
    film_ctx: Linear,
    film_time: Linear,
    fc1: Linear,
    fc2: Linear,
}

/// FiLM-conditioned residual MLP over the chunk, SmolVLA's action expert at laptop
/// scale. Input `x_t` `[B, K · A]` (normalised actions), flow time `t` (per sample)
/// and context `c` `[B, ctx_dim]`; output the velocity `[B, K · A]`.
///
/// `h = input(x_t) + ctx_in(c) + time_in(φ(t))`, then `blocks` residual blocks (above), then
/// `output(LN(h))` (zero-initialised). `φ` is the sinusoidal time embedding.
/// Weights: `input` `[H, K·A]`, `ctx_in` `[H, ctx]`, `time_in` `[H, time_dim]`,
/// `blocks.{i}.film_ctx` `[2H, ctx]`, `blocks.{i}.film_time` `[2H, time_dim]`,
/// `blocks.{i}.fc1` `[rH, H]`, `blocks.{i}.fc2` `[H, rH]`, `output` `[K·A, H]`.
#[derive(Debug, Clone)]
pub struct VelocityNet {
    input: Linear,
    ctx_in: Linear,
    time_in: Linear,
    blocks: Vec<Block>,
    output: Linear,
    hidden: usize,
    time_dim: usize,
}

/// The context's share of the velocity network, computed once per chunk and reused
/// by every Euler step.
#[derive(Debug, Clone)]
pub struct PreparedContext {
    /// `ctx_in(c)`, `[B, H]`.
    h_ctx: Tensor,
    /// `film_ctx(c)` per block, `[B, 2H]`.
    film: Vec<Tensor>,
}

impl VelocityNet {
    /// Builds the network for `cfg` under `vb` (`velocity.*`).
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let (h, n, c, td) = (
            cfg.hidden_dim,
            cfg.chunk_values(),
            cfg.ctx_dim,
            cfg.time_dim,
        );
        let blocks = (0..cfg.blocks)
            .map(|i| {
                let vb = vb.pp(format!("blocks.{i}"));
                Ok(Block {
                    film_ctx: linear_zero(c, 2 * h, vb.pp("film_ctx"))?,
                    film_time: linear_zero(td, 2 * h, vb.pp("film_time"))?,
                    fc1: candle_nn::linear(h, cfg.mlp_ratio * h, vb.pp("fc1"))?,
                    fc2: linear_zero(cfg.mlp_ratio * h, h, vb.pp("fc2"))?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            input: candle_nn::linear(n, h, vb.pp("input"))?,
            ctx_in: candle_nn::linear(c, h, vb.pp("ctx_in"))?,
            time_in: candle_nn::linear(td, h, vb.pp("time_in"))?,
            blocks,
            output: linear_zero(h, n, vb.pp("output"))?,
            hidden: h,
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
            h_ctx: self.ctx_in.forward(c)?,
            film: self
                .blocks
                .iter()
                .map(|b| b.film_ctx.forward(c))
                .collect::<Result<Vec<_>>>()?,
        })
    }

    /// Velocity `[B, K·A]` at `x_t` `[B, K·A]` for time embeddings `temb`
    /// `[B, time_dim]` (see [`super::layers::time_embedding`]).
    pub fn forward(&self, ctx: &PreparedContext, x_t: &Tensor, temb: &Tensor) -> Result<Tensor> {
        let h_dim = self.hidden;
        let mut h = ((self.input.forward(x_t)? + &ctx.h_ctx)? + self.time_in.forward(temb)?)?;
        for (block, film_c) in self.blocks.iter().zip(&ctx.film) {
            let film = (film_c + block.film_time.forward(temb)?)?;
            let scale = (film.narrow(1, 0, h_dim)? + 1.0)?;
            let shift = film.narrow(1, h_dim, h_dim)?;
            let y = ((layer_norm(&h, LN_EPS)? * scale)? + shift)?;
            let y = block.fc2.forward(&block.fc1.forward(&y)?.silu()?)?;
            h = (h + y)?;
        }
        self.output.forward(&layer_norm(&h, LN_EPS)?)
    }
}
