//! Multi-head softmax attention over a chunk's tokens as one op. Per head, its
//! matrix products are candle's (gemm) on strided views of `qkv` itself (no split,
//! transpose or copy of queries, keys and values); the softmax and its gradient are
//! one pass each. The forward pass keeps the softmax for the backward pass when
//! the input is differentiated (`B · heads · K²` values, 2.5 MB a block at batch 64).

use std::sync::Mutex;

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::{View, composed, dot, exp, fused, max, simd, sum, tensor};

/// `softmax(q kᵀ / sqrt(d)) v` per head over the `K` tokens of `qkv` `[B, K, 3H]`
/// (`q`, `k`, `v` side by side, `heads` heads of `d = H / heads` each) → `[B, K, H]`,
/// the heads concatenated (as [`composed::attention`]).
pub fn attention(qkv: &Tensor, heads: usize) -> Result<Tensor> {
    if !fused(qkv) {
        return composed::attention(qkv, heads);
    }
    let keep = qkv.track_op();
    qkv.contiguous()?.apply_op1(Attention {
        heads,
        keep,
        probs: Mutex::new(None),
    })
}

struct Attention {
    heads: usize,
    /// Whether the forward pass keeps the softmax for the backward pass.
    keep: bool,
    /// The softmax per head, `[B, K, K]` each, when kept.
    probs: Mutex<Option<Vec<CpuStorage>>>,
}

/// Sizes: batch, tokens, width, head width, heads.
#[derive(Clone, Copy)]
struct Dims {
    b: usize,
    k: usize,
    h: usize,
    d: usize,
}

impl Dims {
    fn of(qkv: &Shape, heads: usize) -> Result<Self> {
        let (b, k, h3) = qkv.dims3()?;
        if heads == 0 || h3 % (3 * heads) != 0 {
            candle_core::bail!(
                "attention: qkv {:?} does not split into q, k, v of {heads} heads",
                qkv.dims()
            );
        }
        Ok(Self {
            b,
            k,
            h: h3 / 3,
            d: h3 / 3 / heads,
        })
    }

    fn scale(&self) -> f32 {
        1.0 / (self.d as f32).sqrt()
    }

    /// One head's `[B, K, d]` block of a `[B, K, width]` tensor at column `col`
    /// (`offset`: the tensor's own start), transposed to `[B, d, K]` if `t`.
    fn block(&self, width: usize, offset: usize, col: usize, t: bool) -> Layout {
        let (k, d) = (self.k, self.d);
        let (shape, stride) = if t {
            ((self.b, d, k), vec![k * width, 1, width])
        } else {
            ((self.b, k, d), vec![k * width, width, 1])
        };
        Layout::new(Shape::from(shape), stride, offset + col)
    }

    /// A contiguous `[B, K, K]`, transposed per sample if `t`.
    fn square(&self, t: bool) -> Layout {
        let k = self.k;
        let stride = if t {
            vec![k * k, 1, k]
        } else {
            vec![k * k, k, 1]
        };
        Layout::new(Shape::from((self.b, k, k)), stride, 0)
    }
}

/// The batched product of two strided views, `[n, m, kk] × [n, kk, p]`.
fn bmm(a: &CpuStorage, la: &Layout, b: &CpuStorage, lb: &Layout) -> Result<Vec<f32>> {
    let (n, m, kk) = la.shape().dims3()?;
    let p = lb.shape().dims()[2];
    match a.matmul(b, (n, m, p, kk), la, lb)? {
        CpuStorage::F32(v) => Ok(v),
        _ => candle_core::bail!("attention: the product is not f32"),
    }
}

/// `S ← softmax(S · scale)` row by row, `s` `[.., K]`.
fn softmax_rows(s: &mut [f32], k: usize, scale: f32) {
    let pieces = super::min_pieces(s.len());
    s.par_chunks_mut(64 * k)
        .with_min_len(pieces)
        .for_each(|rows| {
            simd(
                #[inline(always)]
                || {
                    for row in rows.chunks_exact_mut(k) {
                        let m = max(row) * scale;
                        for v in row.iter_mut() {
                            *v = exp(*v * scale - m);
                        }
                        let den = sum(row);
                        for v in row.iter_mut() {
                            *v /= den;
                        }
                    }
                },
            )
        });
}

/// One head's `[B, K, d]` result into its columns of a `[B, K, width]` buffer.
fn scatter(dst: &mut [f32], width: usize, col: usize, d: usize, src: &[f32]) {
    for (row, s) in dst.chunks_exact_mut(width).zip(src.chunks_exact(d)) {
        row[col..col + d].copy_from_slice(s);
    }
}

impl Attention {
    /// Head `n`'s softmax `[B, K, K]` from `qkv` (its layout's start at `off`).
    fn softmax(&self, qkv: &CpuStorage, off: usize, dm: Dims, n: usize) -> Result<Vec<f32>> {
        let w = 3 * dm.h;
        let q = dm.block(w, off, n * dm.d, false);
        let kt = dm.block(w, off, dm.h + n * dm.d, true);
        let mut s = bmm(qkv, &q, qkv, &kt)?;
        softmax_rows(&mut s, dm.k, dm.scale());
        Ok(s)
    }
}

impl CustomOp1 for Attention {
    fn name(&self) -> &'static str {
        "attention"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let dm = Dims::of(l.shape(), self.heads)?;
        let shape = Shape::from((dm.b, dm.k, dm.h));
        let mut out = vec![0f32; dm.b * dm.k * dm.h];
        if out.is_empty() {
            return Ok((CpuStorage::F32(out), shape));
        }
        if !l.is_contiguous() {
            candle_core::bail!("attention: non-contiguous qkv");
        }
        let off = l.start_offset();
        let pieces = super::min_pieces(dm.b * self.heads * dm.k * dm.k);
        let heads = (0..self.heads)
            .into_par_iter()
            .with_min_len(pieces)
            .map(|n| {
                let p = CpuStorage::F32(self.softmax(s, off, dm, n)?);
                let v = dm.block(3 * dm.h, off, 2 * dm.h + n * dm.d, false);
                let o = bmm(&p, &dm.square(false), s, &v)?;
                Ok((p, o))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut kept = Vec::with_capacity(self.heads);
        for (n, (p, o)) in heads.into_iter().enumerate() {
            scatter(&mut out, dm.h, n * dm.d, dm.d, &o);
            kept.push(p);
        }
        if self.keep {
            let mut probs = self
                .probs
                .lock()
                .map_err(|_| candle_core::Error::Msg("attention: poisoned lock".into()))?;
            *probs = Some(kept);
        }
        Ok((CpuStorage::F32(out), shape))
    }

    /// Per head, with `P` the softmax and `dO` the output's gradient:
    /// `dV = Pᵀ dO`, `dP = dO Vᵀ`, `dS = P ∘ (dP − rowsum(P ∘ dP)) · scale`,
    /// `dQ = dS K`, `dK = dSᵀ Q`.
    fn bwd(&self, qkv: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let dm = Dims::of(qkv.shape(), self.heads)?;
        let (qkv, grad) = (qkv.contiguous()?, grad.contiguous()?);
        let mut dqkv = vec![0f32; dm.b * dm.k * 3 * dm.h];
        if !dqkv.is_empty() {
            let (qv, gv) = (View::of(&qkv)?, View::of(&grad)?);
            let (qs, gs) = (qv.cpu()?, gv.cpu()?);
            let (qoff, goff) = (qv.layout.start_offset(), gv.layout.start_offset());
            let kept = self
                .probs
                .lock()
                .map_err(|_| candle_core::Error::Msg("attention: poisoned lock".into()))?;
            let (w, d, k, scale) = (3 * dm.h, dm.d, dm.k, dm.scale());
            let pieces = super::min_pieces(dm.b * self.heads * dm.k * dm.k);
            let heads = (0..self.heads)
                .into_par_iter()
                .with_min_len(pieces)
                .map(|n| {
                    let recomputed;
                    let p = match kept.as_ref().and_then(|p| p.get(n)) {
                        Some(p) => p,
                        None => {
                            recomputed = CpuStorage::F32(self.softmax(qs, qoff, dm, n)?);
                            &recomputed
                        }
                    };
                    let go = dm.block(dm.h, goff, n * d, false);
                    let dv = bmm(p, &dm.square(true), gs, &go)?;
                    let mut ds = bmm(gs, &go, qs, &dm.block(w, qoff, 2 * dm.h + n * d, true))?;
                    let pv = match p {
                        CpuStorage::F32(v) => v,
                        _ => candle_core::bail!("attention: the softmax is not f32"),
                    };
                    let pieces = super::min_pieces(ds.len());
                    ds.par_chunks_mut(64 * k)
                        .zip(pv.par_chunks(64 * k))
                        .with_min_len(pieces)
                        .for_each(|(ds, p)| {
                            simd(
                                #[inline(always)]
                                || {
                                    for (ds, p) in ds.chunks_exact_mut(k).zip(p.chunks_exact(k)) {
                                        let row = dot(p, ds);
                                        for (g, p) in ds.iter_mut().zip(p) {
                                            *g = p * (*g - row) * scale;
                                        }
                                    }
                                },
                            )
                        });
                    let ds = CpuStorage::F32(ds);
                    let dq = bmm(
                        &ds,
                        &dm.square(false),
                        qs,
                        &dm.block(w, qoff, dm.h + n * d, false),
                    )?;
                    let dk = bmm(&ds, &dm.square(true), qs, &dm.block(w, qoff, n * d, false))?;
                    Ok((dq, dk, dv))
                })
                .collect::<Result<Vec<_>>>()?;
            for (n, (dq, dk, dv)) in heads.into_iter().enumerate() {
                scatter(&mut dqkv, w, n * d, d, &dq);
                scatter(&mut dqkv, w, dm.h + n * d, d, &dk);
                scatter(&mut dqkv, w, 2 * dm.h + n * d, d, &dv);
            }
        }
        Ok(Some(tensor(dqkv, &[dm.b, dm.k, 3 * dm.h])?))
    }
}
