//! Fused CPU kernels of the velocity network, each a candle custom op with a
//! hand-written backward pass: layer norm with adaLN modulation, softmax attention
//! over the chunk's tokens, linear layers over the tokens, gated residuals, broadcast
//! adds (positions, contexts) and SiLU; and the tactile encoder's convolutions.
//!
//! Why: candle differentiates these as compositions of small ops. At batch 64 the
//! backward pass spent a quarter of its time summing gradients over the broadcast
//! dimensions of biases, modulations and gates (candle's sum over a dimension other
//! than the last takes two integer divisions per element), and much of the rest
//! allocating, zeroing and adding the gradients of the compositions' intermediate
//! tensors (docs/experiments/29-training-step-profile.md). Each kernel here is one
//! node of the graph: one pass forward, one pass backward.
//!
//! Every kernel runs on `f32` CPU tensors; on another device or dtype the public
//! functions fall back to the same maths built of candle's ops ([`composed`]), which
//! the tests also use as the reference. Work is split over the batch (rayon; a pass
//! over fewer than 32 Ki values (`PARALLEL_FROM`) stays on the calling thread), and no
//! value's sum depends on the split, so results are the same bits for any number of
//! threads.

mod attention;
mod broadcast;
pub mod composed;
mod conv;
mod layer_norm;
mod linear;
mod silu;

use std::sync::LazyLock;
use std::sync::atomic::{AtomicBool, Ordering};

use candle_core::{CpuStorage, DType, Device, Layout, Storage, StorageRef, Tensor};

pub use attention::attention;
pub use broadcast::{add_broadcast, gated_residual};
pub use conv::conv2d;
pub use layer_norm::layer_norm_modulate;
pub use linear::linear;
pub use silu::silu;

/// The environment variable that turns the fused kernels off for a whole process
/// (`HAPTIC_TWIN_KERNELS=off`): how `train` or `reproduce` runs the composed maths
/// for an A/B comparison of models or timings, with no rebuild.
pub const KERNELS_ENV: &str = "HAPTIC_TWIN_KERNELS";

/// Whether the fused kernels run where they can (see [`set_enabled`]): on unless
/// [`KERNELS_ENV`] says `off` (or `0`, `false`) when the first kernel runs.
static ENABLED: LazyLock<AtomicBool> = LazyLock::new(|| {
    let off = std::env::var(KERNELS_ENV)
        .map(|v| {
            matches!(
                v.trim().to_ascii_lowercase().as_str(),
                "off" | "0" | "false"
            )
        })
        .unwrap_or(false);
    AtomicBool::new(!off)
});

/// Turns the fused kernels off (every function then runs its [`composed`] maths,
/// op for op what the velocity network was before them) or back on, for the whole
/// process: how a benchmark or a test puts the two side by side. On by default.
pub fn set_enabled(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// Whether the fused kernels are on ([`set_enabled`]).
pub fn enabled() -> bool {
    ENABLED.load(Ordering::Relaxed)
}

/// The fewest `f32` values a kernel's pass hands to rayon: below, it runs on the
/// calling thread. Handing work to the pool from outside it (the main thread of an
/// inference) wakes a worker and puts the caller to sleep until it is done, even on a
/// pool of one thread: a one-chunk inference (batch 1, 50 tokens of 64) made 60 such
/// hand-offs (attention's heads and the SiLU, in each of 3 blocks and 10 Euler steps),
/// 3 of its 5.4 ms on the idle VM (experiment 31). 32 Ki lies between the velocity
/// network's passes at batch 1 (at most 10 Ki values) and a training shard's (32
/// samples: 100 Ki and more), which still split. The split never changes a value (see
/// above), so neither does this.
const PARALLEL_FROM: usize = 1 << 15;

/// `with_min_len` for a pass over `values` values: one piece (no split, no
/// hand-off) below [`PARALLEL_FROM`], rayon's own splitting above.
fn min_pieces(values: usize) -> usize {
    if values < PARALLEL_FROM {
        usize::MAX
    } else {
        1
    }
}

/// Whether the fused kernels run on `t` (an `f32` tensor on the CPU, kernels on).
fn fused(t: &Tensor) -> bool {
    t.device().is_cpu() && t.dtype() == DType::F32 && enabled()
}

/// The `f32` values of a contiguous CPU storage under `layout`.
fn values<'a>(storage: &'a CpuStorage, layout: &Layout) -> candle_core::Result<&'a [f32]> {
    let data = storage.as_slice::<f32>()?;
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg("fused kernel: non-contiguous input".into()))?;
    data.get(start..end)
        .ok_or_else(|| candle_core::Error::Msg("fused kernel: layout past its storage".into()))
}

/// A read view of a CPU tensor's values (for the backward passes, which see tensors).
struct View<'a> {
    guard: StorageRef<'a>,
    layout: &'a Layout,
}

impl<'a> View<'a> {
    /// `t` must be contiguous (call `contiguous()` first; that is free when it is).
    fn of(t: &'a Tensor) -> candle_core::Result<Self> {
        let (guard, layout) = t.storage_and_layout();
        Ok(Self { guard, layout })
    }

    fn values(&self) -> candle_core::Result<&[f32]> {
        values(self.cpu()?, self.layout)
    }

    fn cpu(&self) -> candle_core::Result<&CpuStorage> {
        match &*self.guard {
            Storage::Cpu(s) => Ok(s),
            _ => candle_core::bail!("fused kernel: the backward pass runs on the CPU only"),
        }
    }
}

/// A CPU tensor of `shape` holding `data`.
fn tensor(data: Vec<f32>, shape: &[usize]) -> candle_core::Result<Tensor> {
    Tensor::from_vec(data, shape, &Device::Cpu)
}

/// The `f32` storage of a kernel's output.
fn storage(data: Vec<f32>) -> CpuStorage {
    CpuStorage::F32(data)
}

/// Runs `f` inside a function compiled for AVX2 when the CPU has it, so that the
/// loops `f` inlines vectorise eight lanes wide instead of SSE2's four. The loops
/// keep their operations and order (no fused multiply-adds: Rust does not contract
/// `a * b + c`), so the results are the same bits either way.
#[inline(always)]
fn simd<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (detected just above), the one requirement of
            // calling a function compiled with `target_feature(enable = "avx2")`.
            return unsafe { avx2(f) };
        }
    }
    f()
}

/// The largest of `x`'s values (`−∞` for none), in eight lanes; NaNs are skipped
/// unless first in a lane, as `maxps` does.
#[inline(always)]
fn max(x: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a = if *v > *a { *v } else { *a };
        }
    }
    let mut m = f32::NEG_INFINITY;
    for v in acc.iter().chain(rest) {
        m = if *v > m { *v } else { m };
    }
    m
}

/// Sum of `x`'s values in eight interleaved lanes (so the compiler vectorises it);
/// the lanes' order is fixed, so the result does not depend on threads.
#[inline(always)]
fn sum(x: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += v;
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for v in rest {
        s += v;
    }
    s
}

/// `Σ x_i y_i`, in [`sum`]'s lanes.
#[inline(always)]
fn dot(x: &[f32], y: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let xs = x.chunks_exact(8);
    let ys = y.chunks_exact(8);
    let (xr, yr) = (xs.remainder(), ys.remainder());
    for (cx, cy) in xs.zip(ys) {
        for ((a, u), v) in acc.iter_mut().zip(cx).zip(cy) {
            *a += u * v;
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (u, v) in xr.iter().zip(yr) {
        s += u * v;
    }
    s
}

/// `e^x` in plain f32 arithmetic that the compiler vectorises (libm's `expf` is a
/// call per value, a third of the softmax's and SiLU's time): `x = n ln 2 + r`,
/// `|r| ≤ ln 2 / 2`, a degree-6 Taylor polynomial of `e^r` (truncation under 2e-8
/// relative) scaled by `2^n` through the exponent bits. Within 3e-7 relative of
/// `expf` (2 to 4 ulp) on `[−87, 88.3]`; below and above it saturates at `e^−87` and `e^88.3` (a
/// softmax's or a sigmoid's terms there are negligible against the others, where
/// `expf` gives 0 and `+∞`); NaN for NaN.
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split so that n · LN2_HI is exact for |n| < 2^9
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // adding and subtracting 1.5 · 2^23 rounds to the nearest integer
    const ROUND: f32 = 12_582_912.0;
    let x = if x < -87.0 { -87.0 } else { x };
    let x = if x > 88.3 { 88.3 } else { x };
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    // 2^n for n in [−126, 127], through the exponent field
    let scale = f32::from_bits(((n as i32 + 127).clamp(1, 254) as u32) << 23);
    p * scale
}

#[cfg(test)]
mod tests {
    use super::exp;

    #[test]
    fn exp_is_within_3e7_of_expf_and_saturates_outside_its_range() {
        let mut worst = 0f32;
        let mut x = -87.0f32;
        while x <= 88.3 {
            let (a, b) = (exp(x), x.exp());
            worst = worst.max((a - b).abs() / b);
            x += 0.0137;
        }
        // 2 to 4 ulp: one ulp is 6e-8 to 1.2e-7 of a value
        assert!(worst <= 3e-7, "relative error {worst:e}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(-1000.0) > 0.0 && exp(-1000.0) <= (-87.0f32).exp() * 1.000_001);
        assert!(exp(1000.0).is_finite() && exp(1000.0) >= (88.3f32).exp() * 0.999_999);
        assert!(exp(f32::NAN).is_nan());
    }
}
