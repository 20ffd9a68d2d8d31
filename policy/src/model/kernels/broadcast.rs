//! Ops whose second operand broadcasts: `x + y` (biases, positions, a per-sample
//! context) and the gated residual `h + y · gate`. Their backward passes sum the
//! gradient over the broadcast dimensions in one pass (candle's sum over a middle
//! or leading dimension costs two integer divisions per element).

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::{View, composed, fused, simd, storage, sum, tensor, values};

/// Rows of `x` per parallel task.
const ROWS: usize = 64;

/// `x + y`, `y` broadcast to `x`'s shape: `y` has `x`'s rank or fewer dimensions
/// (missing ones on the left), each of `x`'s size or 1 (as
/// [`composed::add_broadcast`], which also broadcasts `x`).
pub fn add_broadcast(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    if !(fused(x) && fused(y)) {
        return composed::add_broadcast(x, y);
    }
    x.contiguous()?.apply_op2(&y.contiguous()?, AddBroadcast)
}

/// `h + y · gate`, `h` and `y` `[B, K, H]`, `gate` `[B, 1, H]` (as
/// [`composed::gated_residual`]).
pub fn gated_residual(h: &Tensor, y: &Tensor, gate: &Tensor) -> Result<Tensor> {
    if !(fused(h) && fused(y) && fused(gate)) {
        return composed::gated_residual(h, y, gate);
    }
    h.contiguous()?
        .apply_op3(&y.contiguous()?, &gate.contiguous()?, GatedResidual)
}

/// Where `y`'s values sit for each row of `x`'s last dimension.
struct Broadcast {
    /// Length of `x`'s last dimension.
    row: usize,
    /// Whether `y` has the last dimension (else one value per row).
    y_row: bool,
    /// Per dimension of `x` but the last: its size and `y`'s stride (0 when broadcast).
    outer: Vec<(usize, usize)>,
}

impl Broadcast {
    fn new(x: &Shape, y: &Shape) -> Result<Self> {
        let (xd, yd) = (x.dims(), y.dims());
        let fail = || {
            candle_core::Error::Msg(format!(
                "add-broadcast: {yd:?} does not broadcast to {xd:?}"
            ))
        };
        if xd.is_empty() || yd.len() > xd.len() {
            return Err(fail());
        }
        let pad = xd.len() - yd.len();
        let ys: Vec<usize> = (0..xd.len())
            .map(|i| if i < pad { 1 } else { yd[i - pad] })
            .collect();
        if xd.iter().zip(&ys).any(|(&a, &b)| b != a && b != 1) {
            return Err(fail());
        }
        // y's contiguous strides, 0 on its broadcast dimensions
        let mut stride = vec![0; xd.len()];
        let mut s = 1;
        for i in (0..xd.len()).rev() {
            stride[i] = if ys[i] == 1 && xd[i] != 1 { 0 } else { s };
            s *= ys[i];
        }
        let last = xd.len() - 1;
        Ok(Self {
            row: xd[last],
            y_row: ys[last] == xd[last],
            outer: xd[..last]
                .iter()
                .copied()
                .zip(stride[..last].iter().copied())
                .collect(),
        })
    }

    /// Offset in `y` of row `r` of `x`.
    fn offset(&self, mut r: usize) -> usize {
        let mut off = 0;
        for &(n, s) in self.outer.iter().rev() {
            off += (r % n) * s;
            r /= n;
        }
        off
    }

    /// `Σ` of `g` (`x`'s shape) over the broadcast dimensions, in `y`'s shape (`len`
    /// values), row by row in order.
    fn sum_to(&self, g: &[f32], len: usize) -> Vec<f32> {
        simd(
            #[inline(always)]
            || self.sum_rows(g, len),
        )
    }

    #[inline(always)]
    fn sum_rows(&self, g: &[f32], len: usize) -> Vec<f32> {
        let mut out = vec![0f32; len];
        for (r, row) in g.chunks_exact(self.row).enumerate() {
            let off = self.offset(r);
            if self.y_row {
                for (o, v) in out[off..off + self.row].iter_mut().zip(row) {
                    *o += v;
                }
            } else {
                out[off] += sum(row);
            }
        }
        out
    }
}

struct AddBroadcast;

impl CustomOp2 for AddBroadcast {
    fn name(&self) -> &'static str {
        "add-broadcast"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let bc = Broadcast::new(l1.shape(), l2.shape())?;
        let (x, y) = (values(s1, l1)?, values(s2, l2)?);
        let mut out = x.to_vec();
        if bc.row > 0 {
            let pieces = super::min_pieces(out.len());
            out.par_chunks_mut(ROWS * bc.row)
                .enumerate()
                .with_min_len(pieces)
                .for_each(|(block, rows)| {
                    simd(
                        #[inline(always)]
                        || {
                            for (i, row) in rows.chunks_exact_mut(bc.row).enumerate() {
                                let off = bc.offset(block * ROWS + i);
                                if bc.y_row {
                                    for (o, v) in row.iter_mut().zip(&y[off..off + bc.row]) {
                                        *o += v;
                                    }
                                } else {
                                    for o in row.iter_mut() {
                                        *o += y[off];
                                    }
                                }
                            }
                        },
                    )
                });
        }
        Ok((storage(out), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        y: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let bc = Broadcast::new(x.shape(), y.shape())?;
        let grad = grad.contiguous()?;
        let dy = if bc.row == 0 {
            vec![0f32; y.elem_count()]
        } else {
            bc.sum_to(View::of(&grad)?.values()?, y.elem_count())
        };
        Ok((Some(grad), Some(tensor(dy, y.dims())?)))
    }
}

/// `(b, k, h)` of `h` and a check that `y` is `[b, k, h]` and `gate` `[b, 1, h]`.
fn gated_dims(h: &Shape, y: &Shape, gate: &Shape) -> Result<(usize, usize, usize)> {
    let (b, k, w) = h.dims3()?;
    if y.dims() != h.dims() || gate.dims() != [b, 1, w] {
        candle_core::bail!(
            "gated-residual: h {:?}, y {:?}, gate {:?}",
            h.dims(),
            y.dims(),
            gate.dims()
        );
    }
    Ok((b, k, w))
}

struct GatedResidual;

impl CustomOp3 for GatedResidual {
    fn name(&self) -> &'static str {
        "gated-residual"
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
        let (_, k, w) = gated_dims(l1.shape(), l2.shape(), l3.shape())?;
        let (h, y, gate) = (values(s1, l1)?, values(s2, l2)?, values(s3, l3)?);
        let mut out = h.to_vec();
        if !out.is_empty() {
            let pieces = super::min_pieces(out.len());
            out.par_chunks_mut(k * w)
                .zip(y.par_chunks(k * w))
                .zip(gate.par_chunks(w))
                .with_min_len(pieces)
                .for_each(|((out, y), gate)| {
                    simd(
                        #[inline(always)]
                        || {
                            for (o, y) in out.chunks_exact_mut(w).zip(y.chunks_exact(w)) {
                                for ((o, y), g) in o.iter_mut().zip(y).zip(gate) {
                                    *o += y * g;
                                }
                            }
                        },
                    )
                });
        }
        Ok((storage(out), l1.shape().clone()))
    }

    /// `dh = g`, `dy = g · gate`, `dgate = Σ_k g · y`.
    fn bwd(
        &self,
        h: &Tensor,
        y: &Tensor,
        gate: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, k, w) = gated_dims(h.shape(), y.shape(), gate.shape())?;
        let (y, gate, grad) = (y.contiguous()?, gate.contiguous()?, grad.contiguous()?);
        let mut dy = vec![0f32; b * k * w];
        let mut dgate = vec![0f32; b * w];
        if !dy.is_empty() {
            let (yv, gtv, gv) = (View::of(&y)?, View::of(&gate)?, View::of(&grad)?);
            let (ys, gates, g) = (yv.values()?, gtv.values()?, gv.values()?);
            let pieces = super::min_pieces(dy.len());
            dy.par_chunks_mut(k * w)
                .zip(dgate.par_chunks_mut(w))
                .zip(ys.par_chunks(k * w))
                .zip(gates.par_chunks(w))
                .zip(g.par_chunks(k * w))
                .with_min_len(pieces)
                .for_each(|((((dy, dgate), y), gate), g)| {
                    simd(
                        #[inline(always)]
                        || {
                            let rows = dy.chunks_exact_mut(w).zip(y.chunks_exact(w));
                            for ((dy, y), g) in rows.zip(g.chunks_exact(w)) {
                                for ((((dy, dg), y), gt), g) in
                                    dy.iter_mut().zip(dgate.iter_mut()).zip(y).zip(gate).zip(g)
                                {
                                    *dy = g * gt;
                                    *dg += g * y;
                                }
                            }
                        },
                    )
                });
        }
        Ok((
            Some(grad),
            Some(tensor(dy, &[b, k, w])?),
            Some(tensor(dgate, &[b, 1, w])?),
        ))
    }
}
