//! The fused kernels' maths built of candle's differentiable ops: what runs on a
//! device or dtype without a fused kernel, and the reference the kernels are tested
//! against (forward values and candle's autograd gradients).

use candle_core::{D, Result, Tensor};

/// Layer normalisation over the last dimension without learned scale or shift:
/// `(x − mean) / sqrt(var + eps)`, the variance biased.
pub fn layer_norm(xs: &Tensor, eps: f64) -> Result<Tensor> {
    let mean = xs.mean_keepdim(D::Minus1)?;
    let xc = xs.broadcast_sub(&mean)?;
    let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
    xc.broadcast_div(&(var + eps)?.sqrt()?)
}

/// `LN(x) · (1 + scale) + shift`, `x` `[B, K, H]`, `shift` and `scale` `[B, 1, H]`.
pub fn layer_norm_modulate(x: &Tensor, shift: &Tensor, scale: &Tensor, eps: f64) -> Result<Tensor> {
    layer_norm(x, eps)?
        .broadcast_mul(&(scale + 1.0)?)?
        .broadcast_add(shift)
}

/// Multi-head softmax attention over the `K` tokens of `qkv` `[B, K, 3H]` (queries,
/// keys, values side by side, `heads` heads of `H / heads` each) → `[B, K, H]`.
pub fn attention(qkv: &Tensor, heads: usize) -> Result<Tensor> {
    let (b, k, h3) = qkv.dims3()?;
    let h = h3 / 3;
    let dh = h / heads;
    let split = |i: usize| -> Result<Tensor> {
        qkv.narrow(2, i * h, h)?
            .reshape((b, k, heads, dh))?
            .transpose(1, 2)?
            .contiguous()
    };
    let (q, kk, v) = (split(0)?, split(1)?, split(2)?);
    let att = (q.matmul(&kk.t()?.contiguous()?)? / (dh as f64).sqrt())?;
    let att = candle_nn::ops::softmax(&att, D::Minus1)?;
    att.matmul(&v)?.transpose(1, 2)?.reshape((b, k, h))
}

/// `h + y · gate`, `h` and `y` `[B, K, H]`, `gate` `[B, 1, H]`.
pub fn gated_residual(h: &Tensor, y: &Tensor, gate: &Tensor) -> Result<Tensor> {
    h + y.broadcast_mul(gate)?
}

/// `x + y`, `y` broadcast to `x`'s shape.
pub fn add_broadcast(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    x.broadcast_add(y)
}

/// `x Wᵀ + b` over the last dimension of `x` `[.., in]` (candle's `Linear`, its rows
/// as one matrix).
pub fn linear(x: &Tensor, w: &Tensor, b: &Tensor) -> Result<Tensor> {
    let (out, inp) = w.dims2()?;
    let y = x.reshape(((), inp))?.matmul(&w.t()?)?.broadcast_add(b)?;
    let mut dims = x.dims().to_vec();
    if let Some(last) = dims.last_mut() {
        *last = out;
    }
    y.reshape(dims)
}

/// `x · sigmoid(x)`.
pub fn silu(x: &Tensor) -> Result<Tensor> {
    x.silu()
}

/// `x` `[B, Ci, H, W]` convolved with `w` `[Co, Ci, kh, kw]` (zero `padding`,
/// `stride`) plus `b` `[Co]` per channel (candle-nn's `Conv2d`).
pub fn conv2d(x: &Tensor, w: &Tensor, b: &Tensor, padding: usize, stride: usize) -> Result<Tensor> {
    let co = b.dims1()?;
    x.conv2d(w, padding, stride, 1, 1)?
        .broadcast_add(&b.reshape((1, co, 1, 1))?)
}
