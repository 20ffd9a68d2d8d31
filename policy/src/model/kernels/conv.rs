//! A 2-D convolution with bias (one group, no dilation), `x ⋆ W + b`, as one op: the
//! patches of `x` unrolled (im2col) and one matrix product (candle's gemm), forward
//! and backward. Candle's own convolution differentiates into a transposed
//! convolution (a scalar loop) and a convolution with the batch as channels; on the
//! tactile encoder's 10 × 10 maps at batch 64 that backward pass took 6.6 ms, four
//! times its forward pass.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::{View, composed, fused, storage, tensor, values};

/// `x` `[B, Ci, H, W]` convolved with `w` `[Co, Ci, kh, kw]` (zero `padding`,
/// `stride`), plus `b` `[Co]` per output channel → `[B, Co, Ho, Wo]` (as
/// [`composed::conv2d`], candle-nn's `Conv2d`).
pub fn conv2d(x: &Tensor, w: &Tensor, b: &Tensor, padding: usize, stride: usize) -> Result<Tensor> {
    if !(fused(x) && fused(w) && fused(b)) {
        return composed::conv2d(x, w, b, padding, stride);
    }
    x.contiguous()?
        .apply_op3(&w.contiguous()?, &b.contiguous()?, Conv { padding, stride })
}

struct Conv {
    padding: usize,
    stride: usize,
}

/// The sizes of one convolution.
#[derive(Clone, Copy)]
struct Dims {
    b: usize,
    ci: usize,
    h: usize,
    w: usize,
    co: usize,
    kh: usize,
    kw: usize,
    ho: usize,
    wo: usize,
}

impl Dims {
    /// Values of one patch (`Ci · kh · kw`).
    fn patch(&self) -> usize {
        self.ci * self.kh * self.kw
    }

    /// Output positions of one sample (`Ho · Wo`).
    fn positions(&self) -> usize {
        self.ho * self.wo
    }
}

impl Conv {
    fn dims(&self, x: &Shape, w: &Shape, b: &Shape) -> Result<Dims> {
        let (bn, ci, h, wd) = x.dims4()?;
        let (co, wci, kh, kw) = w.dims4()?;
        let (p, s) = (self.padding, self.stride);
        if wci != ci || b.dims() != [co] || s == 0 || h + 2 * p < kh || wd + 2 * p < kw {
            candle_core::bail!(
                "conv2d: x {:?}, weight {:?}, bias {:?}, padding {p}, stride {s}",
                x.dims(),
                w.dims(),
                b.dims()
            );
        }
        Ok(Dims {
            b: bn,
            ci,
            h,
            w: wd,
            co,
            kh,
            kw,
            ho: (h + 2 * p - kh) / s + 1,
            wo: (wd + 2 * p - kw) / s + 1,
        })
    }

    /// Calls `f(c, i)` for each tap of output position `pos` that falls inside the
    /// input: `c` the tap's index in the patch row (`(ci · kh + ky) · kw + kx`), `i` the
    /// input value's index in the sample (`(ci · H + iy) · W + ix`), in that order.
    fn taps(&self, d: Dims, pos: usize, mut f: impl FnMut(usize, usize)) {
        let (oy, ox) = (pos / d.wo, pos % d.wo);
        for ci in 0..d.ci {
            for ky in 0..d.kh {
                let iy = (oy * self.stride + ky).wrapping_sub(self.padding);
                if iy >= d.h {
                    continue;
                }
                for kx in 0..d.kw {
                    let ix = (ox * self.stride + kx).wrapping_sub(self.padding);
                    if ix < d.w {
                        f((ci * d.kh + ky) * d.kw + kx, (ci * d.h + iy) * d.w + ix);
                    }
                }
            }
        }
    }

    /// The patches of `x` as rows `[B · Ho · Wo, Ci · kh · kw]` (zeros where a patch
    /// reaches into the padding).
    fn im2col(&self, d: Dims, x: &[f32]) -> Vec<f32> {
        let (pk, np) = (d.patch(), d.positions());
        let mut cols = vec![0f32; d.b * np * pk];
        let pieces = super::min_pieces(cols.len());
        cols.par_chunks_mut(np * pk)
            .zip(x.par_chunks(d.ci * d.h * d.w))
            .with_min_len(pieces)
            .for_each(|(cols, x)| {
                for (pos, row) in cols.chunks_exact_mut(pk).enumerate() {
                    self.taps(d, pos, |c, i| row[c] = x[i]);
                }
            });
        cols
    }
}

impl CustomOp3 for Conv {
    fn name(&self) -> &'static str {
        "conv2d"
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
        let d = self.dims(l1.shape(), l2.shape(), l3.shape())?;
        let (pk, np) = (d.patch(), d.positions());
        let cols = CpuStorage::F32(self.im2col(d, values(s1, l1)?));
        let rows = d.b * np;
        // [rows, pk] · Wᵀ, W seen as [pk, co]
        let lc = Layout::contiguous((rows, pk));
        let lw = Layout::contiguous_with_offset((d.co, pk), l2.start_offset()).transpose(0, 1)?;
        let y = match cols.matmul(s2, (1, rows, d.co, pk), &lc, &lw)? {
            CpuStorage::F32(v) => v,
            _ => candle_core::bail!("conv2d: the product is not f32"),
        };
        let bias = values(s3, l3)?;
        // [B, positions, Co] → [B, Co, positions], the bias added
        let mut out = vec![0f32; d.b * d.co * np];
        let pieces = super::min_pieces(out.len());
        out.par_chunks_mut(d.co * np)
            .zip(y.par_chunks(np * d.co))
            .with_min_len(pieces)
            .for_each(|(out, y)| {
                for (c, (o, bc)) in out.chunks_exact_mut(np).zip(bias).enumerate() {
                    for (pos, v) in o.iter_mut().enumerate() {
                        *v = y[pos * d.co + c] + bc;
                    }
                }
            });
        Ok((storage(out), Shape::from((d.b, d.co, d.ho, d.wo))))
    }

    /// `dW = Gᵀ · cols`, `db = Σ G` (rows in order), `dx` the patches of `G · W`
    /// added back into place (per sample, in a fixed order), `G` the output's
    /// gradient as rows `[B · Ho · Wo, Co]`.
    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = self.dims(x.shape(), w.shape(), b.shape())?;
        let (pk, np) = (d.patch(), d.positions());
        let rows = d.b * np;
        let (x, grad) = (x.contiguous()?, grad.contiguous()?);
        let (xv, gv) = (View::of(&x)?, View::of(&grad)?);
        let cols = tensor(self.im2col(d, xv.values()?), &[rows, pk])?;
        // [B, Co, positions] → [B, positions, Co]
        let g = gv.values()?;
        let mut gr = vec![0f32; rows * d.co];
        let pieces = super::min_pieces(gr.len());
        gr.par_chunks_mut(np * d.co)
            .zip(g.par_chunks(d.co * np))
            .with_min_len(pieces)
            .for_each(|(gr, g)| {
                for (c, gc) in g.chunks_exact(np).enumerate() {
                    for (pos, v) in gc.iter().enumerate() {
                        gr[pos * d.co + c] = *v;
                    }
                }
            });
        let mut db = vec![0f32; d.co];
        for row in gr.chunks_exact(d.co) {
            for (s, v) in db.iter_mut().zip(row) {
                *s += v;
            }
        }
        let gr = tensor(gr, &[rows, d.co])?;
        let w2 = w.detach().reshape((d.co, pk))?;
        let dw = gr.t()?.matmul(&cols)?.reshape(w.dims())?;
        let dcols = gr.matmul(&w2)?;
        let dv = View::of(&dcols)?;
        let dc = dv.values()?;
        let mut dx = vec![0f32; d.b * d.ci * d.h * d.w];
        let pieces = super::min_pieces(dx.len());
        dx.par_chunks_mut(d.ci * d.h * d.w)
            .zip(dc.par_chunks(np * pk))
            .with_min_len(pieces)
            .for_each(|(dx, dc)| {
                for (pos, row) in dc.chunks_exact(pk).enumerate() {
                    self.taps(d, pos, |c, i| dx[i] += row[c]);
                }
            });
        Ok((
            Some(tensor(dx, x.dims())?),
            Some(dw),
            Some(tensor(db, &[d.co])?),
        ))
    }
}
