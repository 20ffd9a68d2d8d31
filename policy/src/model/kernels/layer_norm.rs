//! Layer norm with adaLN modulation, `LN(x) · (1 + scale) + shift`, as one op.

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::{View, composed, dot, fused, simd, storage, sum, tensor, values};

/// `LN(x) · (1 + scale) + shift` over the last dimension of `x` `[B, K, H]`, with
/// per-sample `shift` and `scale` `[B, 1, H]` (DiT's adaLN), the normalisation without
/// learned scale or shift and with a biased variance (as
/// [`composed::layer_norm_modulate`]).
pub fn layer_norm_modulate(x: &Tensor, shift: &Tensor, scale: &Tensor, eps: f64) -> Result<Tensor> {
    if !(fused(x) && fused(shift) && fused(scale)) {
        return composed::layer_norm_modulate(x, shift, scale, eps);
    }
    x.contiguous()?.apply_op3(
        &shift.contiguous()?,
        &scale.contiguous()?,
        LnModulate { eps: eps as f32 },
    )
}

struct LnModulate {
    eps: f32,
}

/// Mean and `sqrt(var + eps)` of one row.
#[inline(always)]
fn moments(x: &[f32], eps: f32) -> (f32, f32) {
    let n = x.len() as f32;
    let mean = sum(x) / n;
    let mut acc = [0f32; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += (v - mean) * (v - mean);
        }
    }
    let mut ss = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for v in rest {
        ss += (v - mean) * (v - mean);
    }
    (mean, (ss / n + eps).sqrt())
}

/// `(b, k, h)` of `x` and a check that `shift` and `scale` are `[b, 1, h]`.
fn dims(x: &Shape, shift: &Shape, scale: &Shape) -> Result<(usize, usize, usize)> {
    let (b, k, h) = x.dims3()?;
    for (what, s) in [("shift", shift), ("scale", scale)] {
        if s.dims() != [b, 1, h] {
            candle_core::bail!(
                "layer-norm-modulate: {what} {:?}, expected [{b}, 1, {h}] for x {:?}",
                s.dims(),
                x.dims()
            );
        }
    }
    Ok((b, k, h))
}

impl CustomOp3 for LnModulate {
    fn name(&self) -> &'static str {
        "layer-norm-modulate"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, k, h) = dims(l1.shape(), l2.shape(), l3.shape())?;
        let (x, shift, scale) = (values(s1, l1)?, values(s2, l2)?, values(s3, l3)?);
        let mut out = vec![0f32; b * k * h];
        if out.is_empty() {
            return Ok((storage(out), l1.shape().clone()));
        }
        let eps = self.eps;
        let pieces = super::min_pieces(out.len());
        out.par_chunks_mut(k * h)
            .zip(x.par_chunks(k * h))
            .zip(shift.par_chunks(h))
            .zip(scale.par_chunks(h))
            .with_min_len(pieces)
            .for_each(|(((out, x), shift), scale)| {
                simd(
                    #[inline(always)]
                    || {
                        for (o, x) in out.chunks_exact_mut(h).zip(x.chunks_exact(h)) {
                            let (mean, std) = moments(x, eps);
                            for (((o, x), sh), sc) in o.iter_mut().zip(x).zip(shift).zip(scale) {
                                *o = (x - mean) / std * (sc + 1.0) + sh;
                            }
                        }
                    },
                )
            });
        Ok((storage(out), l1.shape().clone()))
    }

    /// With `x̂ = LN(x)`, `σ = sqrt(var + eps)` and `gx = g · (1 + scale)`:
    /// `dshift = Σ_k g`, `dscale = Σ_k g · x̂`,
    /// `dx = (gx − mean(gx) − x̂ · mean(gx · x̂)) / σ` (per row).
    fn bwd(
        &self,
        x: &Tensor,
        shift: &Tensor,
        scale: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, k, h) = dims(x.shape(), shift.shape(), scale.shape())?;
        let (x, scale, grad) = (x.contiguous()?, scale.contiguous()?, grad.contiguous()?);
        let (xv, sv, gv) = (View::of(&x)?, View::of(&scale)?, View::of(&grad)?);
        let (xs, scale, g) = (xv.values()?, sv.values()?, gv.values()?);
        let mut dx = vec![0f32; b * k * h];
        let mut dshift = vec![0f32; b * h];
        let mut dscale = vec![0f32; b * h];
        if !dx.is_empty() {
            let eps = self.eps;
            let inv_h = 1.0 / h as f32;
            let pieces = super::min_pieces(dx.len());
            dx.par_chunks_mut(k * h)
                .zip(dshift.par_chunks_mut(h))
                .zip(dscale.par_chunks_mut(h))
                .zip(xs.par_chunks(k * h))
                .zip(g.par_chunks(k * h))
                .zip(scale.par_chunks(h))
                .with_min_len(pieces)
                .for_each(|(((((dx, dshift), dscale), x), g), scale)| {
                    simd(
                        #[inline(always)]
                        || {
                            let mut xhat = vec![0f32; h];
                            let mut gx = vec![0f32; h];
                            let rows = dx.chunks_exact_mut(h).zip(x.chunks_exact(h));
                            for ((dx, x), g) in rows.zip(g.chunks_exact(h)) {
                                let (mean, std) = moments(x, eps);
                                for (xh, x) in xhat.iter_mut().zip(x) {
                                    *xh = (x - mean) / std;
                                }
                                for i in 0..h {
                                    dshift[i] += g[i];
                                    dscale[i] += g[i] * xhat[i];
                                    gx[i] = g[i] * (scale[i] + 1.0);
                                }
                                let m1 = sum(&gx) * inv_h;
                                let m2 = dot(&gx, &xhat) * inv_h;
                                for ((dx, gx), xh) in dx.iter_mut().zip(&gx).zip(&xhat) {
                                    *dx = (gx - m1 - xh * m2) / std;
                                }
                            }
                        },
                    )
                });
        }
        Ok((
            Some(tensor(dx, &[b, k, h])?),
            Some(tensor(dshift, &[b, 1, h])?),
            Some(tensor(dscale, &[b, 1, h])?),
        ))
    }
}
