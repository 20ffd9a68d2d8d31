//! A linear layer over the rows of `x`, `x Wᵀ + b`, as one op: the matrix product is
//! candle's (gemm), the bias is added in place, and the backward pass returns the
//! three gradients at once (candle's composition adds four nodes, the reshapes'
//! and the transpose's, each with a zero-filled gradient of its own).

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::{View, composed, fused, simd, tensor};

/// `x Wᵀ + b` over the last dimension of `x` `[.., in]`, `w` `[out, in]`, `b` `[out]`
/// → `[.., out]` (as [`composed::linear`], candle's `Linear`).
pub fn linear(x: &Tensor, w: &Tensor, b: &Tensor) -> Result<Tensor> {
    if !(fused(x) && fused(w) && fused(b)) {
        return composed::linear(x, w, b);
    }
    x.contiguous()?
        .apply_op3(&w.contiguous()?, &b.contiguous()?, Linear)
}

struct Linear;

/// `(rows, in, out)` and the output's shape, checked.
fn dims(x: &Shape, w: &Shape, b: &Shape) -> Result<(usize, usize, usize, Shape)> {
    let xd = x.dims();
    let (out, inp) = w.dims2()?;
    if xd.last() != Some(&inp) || b.dims() != [out] {
        candle_core::bail!(
            "linear: x {xd:?}, weight {:?}, bias {:?}",
            w.dims(),
            b.dims()
        );
    }
    let rows = xd[..xd.len() - 1].iter().product();
    let mut od = xd.to_vec();
    od[xd.len() - 1] = out;
    Ok((rows, inp, out, Shape::from(od)))
}

impl CustomOp3 for Linear {
    fn name(&self) -> &'static str {
        "linear"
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
        let (rows, inp, out, shape) = dims(l1.shape(), l2.shape(), l3.shape())?;
        if !(l1.is_contiguous() && l2.is_contiguous() && l3.is_contiguous()) {
            candle_core::bail!("linear: non-contiguous input");
        }
        let lx = Layout::contiguous_with_offset((rows, inp), l1.start_offset());
        let lw = Layout::contiguous_with_offset((out, inp), l2.start_offset()).transpose(0, 1)?;
        let y = s1.matmul(s2, (1, rows, out, inp), &lx, &lw)?;
        let mut y = match y {
            CpuStorage::F32(v) => v,
            _ => candle_core::bail!("linear: the product is not f32"),
        };
        let bias = super::values(s3, l3)?;
        if out > 0 {
            let pieces = super::min_pieces(y.len());
            y.par_chunks_mut(64 * out)
                .with_min_len(pieces)
                .for_each(|rows| {
                    simd(
                        #[inline(always)]
                        || {
                            for row in rows.chunks_exact_mut(out) {
                                for (v, b) in row.iter_mut().zip(bias) {
                                    *v += b;
                                }
                            }
                        },
                    )
                });
        }
        Ok((CpuStorage::F32(y), shape))
    }

    /// `dx = g W`, `dW = gᵀ x`, `db = Σ_rows g` (rows summed in order).
    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (rows, inp, out, _) = dims(x.shape(), w.shape(), b.shape())?;
        let g = grad.contiguous()?.reshape((rows, out))?;
        let x2 = x.detach().reshape((rows, inp))?;
        let dx = g.matmul(&w.detach())?.reshape(x.dims())?;
        let dw = g.t()?.matmul(&x2)?;
        let mut db = vec![0f32; out];
        if out > 0 {
            let gv = View::of(&g)?;
            let g = gv.values()?;
            simd(
                #[inline(always)]
                || {
                    for row in g.chunks_exact(out) {
                        for (d, v) in db.iter_mut().zip(row) {
                            *d += v;
                        }
                    }
                },
            );
        }
        Ok((Some(dx), Some(dw), Some(tensor(db, &[out])?)))
    }
}
