//! SiLU, `x · sigmoid(x)`, with its derivative in one backward pass (candle's takes
//! seven element-wise ops), `e^x` vectorised ([`super::exp`]).

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::{View, composed, exp, fused, simd, storage, tensor, values};

/// Elements per parallel task.
const CHUNK: usize = 4096;

/// `x · sigmoid(x)` element-wise (as [`composed::silu`], candle's `silu`, to 3e-7 relative).
pub fn silu(x: &Tensor) -> Result<Tensor> {
    if !fused(x) {
        return composed::silu(x);
    }
    x.contiguous()?.apply_op1(Silu)
}

struct Silu;

impl CustomOp1 for Silu {
    fn name(&self) -> &'static str {
        "silu"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = values(s, l)?;
        let mut out = vec![0f32; x.len()];
        let pieces = super::min_pieces(out.len());
        out.par_chunks_mut(CHUNK)
            .zip(x.par_chunks(CHUNK))
            .with_min_len(pieces)
            .for_each(|(out, x)| {
                simd(
                    #[inline(always)]
                    || {
                        for (o, v) in out.iter_mut().zip(x) {
                            *o = v / (1.0 + exp(-v));
                        }
                    },
                )
            });
        Ok((storage(out), l.shape().clone()))
    }

    /// `d silu / dx = s + silu(x) · (1 − s)` with `s = sigmoid(x)` (candle's form).
    fn bwd(&self, x: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let (x, res, grad) = (x.contiguous()?, res.contiguous()?, grad.contiguous()?);
        let (xv, rv, gv) = (View::of(&x)?, View::of(&res)?, View::of(&grad)?);
        let (xs, ys, g) = (xv.values()?, rv.values()?, gv.values()?);
        let mut dx = vec![0f32; xs.len()];
        let pieces = super::min_pieces(dx.len());
        dx.par_chunks_mut(CHUNK)
            .zip(xs.par_chunks(CHUNK))
            .zip(ys.par_chunks(CHUNK).zip(g.par_chunks(CHUNK)))
            .with_min_len(pieces)
            .for_each(|((dx, x), (y, g))| {
                simd(
                    #[inline(always)]
                    || {
                        for (((d, x), y), g) in dx.iter_mut().zip(x).zip(y).zip(g) {
                            let s = 1.0 / (exp(-x) + 1.0);
                            *d = g * (s * (1.0 - y) + y);
                        }
                    },
                )
            });
        Ok(Some(tensor(dx, x.dims())?))
    }
}
