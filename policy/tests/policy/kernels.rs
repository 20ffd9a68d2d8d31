//! The fused kernels (`haptic_policy::model::kernels`) against the same maths built
//! of candle's ops: forward values and candle's autograd gradients on random inputs,
//! the same bits for any number of threads, and a finite-difference check of the
//! hand-written gradients.
//!
//! Tolerance: `max |fused − composed| ≤ 2e-5 · max |composed|` per tensor. Both
//! sides compute in f32 (ε = 1.2e-7) and differ only in the order of their sums
//! (rows of up to 64 values, softmax rows of 50): a reordered sum of n terms moves
//! by up to about n·ε of the terms' magnitudes, 64 · 1.2e-7 ≈ 8e-6. Measured
//! differences are 0 (element-wise ops) to 4e-7 (attention's gradient).

use candle_core::{Device, Tensor, Var};
use haptic_policy::SeededRng;
use haptic_policy::model::kernels::{self, composed};

use crate::common::on_threads;

const TOL: f32 = 2e-5;

fn randn(rng: &mut SeededRng, dims: &[usize], std: f32) -> Var {
    let n = dims.iter().product();
    let v: Vec<f32> = rng.normal_vec(n).iter().map(|x| x * std).collect();
    Var::from_tensor(&Tensor::from_vec(v, dims, &Device::Cpu).unwrap()).unwrap()
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1().unwrap()
}

/// `max |a − b| / max |b|`, and a check that the two are the same shape.
fn rel_err(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims());
    let (a, b) = (values(a), values(b));
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(scale > 0.0, "an all-zero reference proves nothing");
    let diff = a
        .iter()
        .zip(&b)
        .fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    diff / scale
}

/// Runs `f` on `inputs` twice, fused and composed; compares the outputs and the
/// gradients of `Σ out · w` (random `w`) with respect to every input.
fn check(
    what: &str,
    inputs: &[Var],
    fused: impl Fn(&[Tensor]) -> candle_core::Result<Tensor>,
    composed: impl Fn(&[Tensor]) -> candle_core::Result<Tensor>,
    seed: u64,
) {
    let ts: Vec<Tensor> = inputs.iter().map(|v| v.as_tensor().clone()).collect();
    let out_f = fused(&ts).unwrap();
    let out_c = composed(&ts).unwrap();
    let e = rel_err(&out_f, &out_c);
    assert!(e <= TOL, "{what}: forward differs by {e:e}");
    let w = randn(&mut SeededRng::new(seed), out_c.dims(), 1.0);
    let gf = (out_f * w.as_tensor())
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let gc = (out_c * w.as_tensor())
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    for (i, t) in ts.iter().enumerate() {
        let (a, b) = (gf.get(t).unwrap(), gc.get(t).unwrap());
        let e = rel_err(a, b);
        assert!(e <= TOL, "{what}: gradient of input {i} differs by {e:e}");
    }
}

#[test]
fn layer_norm_modulate_matches_candle_forward_and_backward() {
    let mut rng = SeededRng::new(1);
    // film-like [B, 1, 6H] of which shift and scale are narrowed (non-contiguous)
    let (b, k, h) = (3, 7, 24);
    let x = randn(&mut rng, &[b, k, h], 2.0);
    let film = randn(&mut rng, &[b, 1, 6 * h], 0.5);
    let shift = |t: &Tensor| t.narrow(2, 3 * h, h);
    let scale = |t: &Tensor| t.narrow(2, 4 * h, h);
    check(
        "layer_norm_modulate",
        &[x, film],
        |t| kernels::layer_norm_modulate(&t[0], &shift(&t[1])?, &scale(&t[1])?, 1e-5),
        |t| composed::layer_norm_modulate(&t[0], &shift(&t[1])?, &scale(&t[1])?, 1e-5),
        2,
    );
}

#[test]
fn attention_matches_candle_forward_and_backward() {
    let mut rng = SeededRng::new(3);
    for (b, k, h, heads) in [(2, 50, 64, 4), (3, 5, 12, 3), (1, 1, 8, 2)] {
        let qkv = randn(&mut rng, &[b, k, 3 * h], 1.5);
        check(
            &format!("attention b{b} k{k} h{h}/{heads}"),
            &[qkv],
            |t| kernels::attention(&t[0], heads),
            |t| composed::attention(&t[0], heads),
            4,
        );
    }
}

#[test]
fn linear_matches_candle_forward_and_backward() {
    let mut rng = SeededRng::new(14);
    for (x_dims, out) in [(vec![3, 5, 16], 24), (vec![7, 9], 4), (vec![2, 1, 1, 3], 5)] {
        let inp = *x_dims.last().unwrap();
        let x = randn(&mut rng, &x_dims, 1.0);
        let w = randn(&mut rng, &[out, inp], 0.3);
        let b = randn(&mut rng, &[out], 1.0);
        check(
            &format!("linear {x_dims:?} -> {out}"),
            &[x, w, b],
            |t| kernels::linear(&t[0], &t[1], &t[2]),
            |t| composed::linear(&t[0], &t[1], &t[2]),
            15,
        );
    }
}

#[test]
fn gated_residual_matches_candle_forward_and_backward() {
    let mut rng = SeededRng::new(5);
    let (b, k, h) = (4, 6, 16);
    let hh = randn(&mut rng, &[b, k, h], 1.0);
    let y = randn(&mut rng, &[b, k, h], 1.0);
    let gate = randn(&mut rng, &[b, 1, h], 1.0);
    check(
        "gated_residual",
        &[hh, y, gate],
        |t| kernels::gated_residual(&t[0], &t[1], &t[2]),
        |t| composed::gated_residual(&t[0], &t[1], &t[2]),
        6,
    );
}

#[test]
fn add_broadcast_matches_candle_for_biases_positions_and_contexts() {
    let mut rng = SeededRng::new(7);
    let (b, k, h) = (3, 5, 8);
    for (x_dims, y_dims) in [
        (vec![b * k, h], vec![h]),      // a bias over the tokens' rows
        (vec![b, k, h], vec![k, h]),    // positions over the batch
        (vec![b, k, h], vec![b, 1, h]), // a per-sample context over the tokens
        (vec![b, k, h], vec![b, k, 1]), // one value per row
        (vec![b, k, h], vec![1, k, 1]), // mixed
        (vec![b, k, h], vec![b, k, h]), // nothing broadcast
    ] {
        let x = randn(&mut rng, &x_dims, 1.0);
        let y = randn(&mut rng, &y_dims, 1.0);
        check(
            &format!("add_broadcast {x_dims:?} + {y_dims:?}"),
            &[x, y],
            |t| kernels::add_broadcast(&t[0], &t[1]),
            |t| composed::add_broadcast(&t[0], &t[1]),
            8,
        );
    }
}

#[test]
fn add_broadcast_refuses_shapes_that_do_not_broadcast() {
    let mut rng = SeededRng::new(8);
    let x = randn(&mut rng, &[3, 4], 1.0);
    for dims in [vec![4, 1], vec![2, 3, 4], vec![3]] {
        let y = randn(&mut rng, &dims, 1.0);
        assert!(
            kernels::add_broadcast(x.as_tensor(), y.as_tensor()).is_err(),
            "{dims:?} onto [3, 4]"
        );
    }
}

#[test]
fn silu_matches_candle_forward_and_backward() {
    let mut rng = SeededRng::new(9);
    let x = randn(&mut rng, &[5000, 3], 3.0);
    check(
        "silu",
        &[x],
        |t| kernels::silu(&t[0]),
        |t| composed::silu(&t[0]),
        10,
    );
}

/// The convolution (im2col and one product) against candle's `conv2d` plus the
/// bias: the tactile encoder's two (1 → 8 at stride 1, 8 → 16 at stride 2, padding 1,
/// 10 × 10 maps), one without padding on an odd, non-square input, and a 5 × 5
/// kernel; the same bits on 1 and 3 threads.
#[test]
fn conv2d_matches_candle_forward_and_backward() {
    let mut rng = SeededRng::new(21);
    // (batch, in, out, h, w, k, padding, stride)
    for (i, &(b, ci, co, h, w, k, p, s)) in [
        (5, 1, 8, 10, 10, 3, 1, 1),
        (5, 8, 16, 10, 10, 3, 1, 2),
        (3, 2, 4, 7, 9, 3, 0, 2),
        (2, 3, 5, 8, 6, 5, 2, 1),
        // every pass above the size from which the kernel splits its work over rayon
        (64, 8, 16, 10, 10, 3, 1, 1),
    ]
    .iter()
    .enumerate()
    {
        let x = randn(&mut rng, &[b, ci, h, w], 1.0);
        let wt = randn(&mut rng, &[co, ci, k, k], 0.4);
        let bias = randn(&mut rng, &[co], 1.0);
        check(
            &format!("conv2d {i}"),
            &[x.clone(), wt.clone(), bias.clone()],
            |t| kernels::conv2d(&t[0], &t[1], &t[2], p, s),
            |t| composed::conv2d(&t[0], &t[1], &t[2], p, s),
            30 + i as u64,
        );
        let run = || {
            let out =
                kernels::conv2d(x.as_tensor(), wt.as_tensor(), bias.as_tensor(), p, s).unwrap();
            let g = out.sqr().unwrap().sum_all().unwrap().backward().unwrap();
            let mut v = vec![values(&out)];
            for t in [x.as_tensor(), wt.as_tensor(), bias.as_tensor()] {
                v.push(values(g.get(t).unwrap()));
            }
            v.into_iter()
                .map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        };
        let on = |n: usize| on_threads(n, run);
        assert!(on(1) == on(3), "conv2d {i}: 1 and 3 threads differ");
    }
}

/// The hand-written gradients against central differences in f64 of the composed
/// forward (independent of candle's autograd): `d/dε Σ out(x + ε e_i) · w`.
#[test]
fn fused_gradients_match_finite_differences() {
    let mut rng = SeededRng::new(11);
    let (b, k, h, heads) = (2, 4, 8, 2);
    let qkv = randn(&mut rng, &[b, k, 3 * h], 1.0);
    let film = randn(&mut rng, &[b, 1, 2 * h], 0.5);
    let w = randn(&mut rng, &[b, k, h], 1.0);
    // attention then a modulated layer norm, fused end to end
    let f = |qkv: &Tensor, film: &Tensor| -> Tensor {
        let a = kernels::attention(qkv, heads).unwrap();
        let y = kernels::layer_norm_modulate(
            &a,
            &film.narrow(2, 0, h).unwrap(),
            &film.narrow(2, h, h).unwrap(),
            1e-5,
        )
        .unwrap();
        (kernels::silu(&y).unwrap() * w.as_tensor())
            .unwrap()
            .sum_all()
            .unwrap()
    };
    let grads = f(qkv.as_tensor(), film.as_tensor()).backward().unwrap();
    let g_qkv = values(grads.get(qkv.as_tensor()).unwrap());
    let g_film = values(grads.get(film.as_tensor()).unwrap());
    // the composed forward in f64
    let f64_loss = |qkv: &Tensor, film: &Tensor| -> f64 {
        let (qkv, film, w) = (
            qkv.to_dtype(candle_core::DType::F64).unwrap(),
            film.to_dtype(candle_core::DType::F64).unwrap(),
            w.as_tensor().to_dtype(candle_core::DType::F64).unwrap(),
        );
        let a = composed::attention(&qkv, heads).unwrap();
        let y = composed::layer_norm_modulate(
            &a,
            &film.narrow(2, 0, h).unwrap(),
            &film.narrow(2, h, h).unwrap(),
            1e-5,
        )
        .unwrap();
        (y.silu().unwrap() * w)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f64>()
            .unwrap()
    };
    let eps = 1e-3f32;
    for (input, grad, other_first) in [(&qkv, &g_qkv, true), (&film, &g_film, false)] {
        let base = values(input.as_tensor());
        let gmax = grad.iter().fold(0f32, |m, v| m.max(v.abs()));
        for i in (0..base.len()).step_by(7) {
            let shifted = |d: f32| {
                let mut v = base.clone();
                v[i] += d;
                let t = Tensor::from_vec(v, input.dims(), &Device::Cpu).unwrap();
                if other_first {
                    f64_loss(&t, film.as_tensor())
                } else {
                    f64_loss(qkv.as_tensor(), &t)
                }
            };
            let fd = ((shifted(eps) - shifted(-eps)) / (2.0 * f64::from(eps))) as f32;
            // central differences on f32 inputs: O(ε²) truncation plus the inputs'
            // rounding, well under 1e-3 of the largest gradient
            assert!(
                (fd - grad[i]).abs() <= 1e-3 * gmax.max(1.0),
                "element {i}: finite difference {fd}, fused gradient {}",
                grad[i]
            );
        }
    }
}

/// The kernels split the batch over rayon's threads; no value may depend on it.
/// Batch 16 of the model's 50 tokens of 64 puts every pass, forward and backward,
/// above the size from which a kernel hands work to rayon (32 Ki values); batch 1
/// (an inference) below it, on the calling thread.
#[test]
fn fused_kernels_give_the_same_bits_on_any_number_of_threads() {
    for b in [16, 1] {
        same_bits_on_any_number_of_threads(b);
    }
}

fn same_bits_on_any_number_of_threads(batch: usize) {
    let mut rng = SeededRng::new(13);
    let (b, k, h, heads) = (batch, 50, 64, 4);
    let x = randn(&mut rng, &[b, k, 3 * h], 1.0);
    let film = randn(&mut rng, &[b, 1, 3 * h], 0.5);
    let pos = randn(&mut rng, &[k, h], 1.0);
    let (w, bias) = (randn(&mut rng, &[h, h], 0.3), randn(&mut rng, &[h], 1.0));
    let (w, bias) = (w.as_tensor().clone(), bias.as_tensor().clone());
    let run = || -> Vec<Vec<f32>> {
        let a = kernels::attention(x.as_tensor(), heads).unwrap();
        let a = kernels::add_broadcast(&a, pos.as_tensor()).unwrap();
        let a = kernels::linear(&a, &w, &bias).unwrap();
        let y = kernels::layer_norm_modulate(
            &a,
            &film.narrow(2, 0, h).unwrap(),
            &film.narrow(2, h, h).unwrap(),
            1e-5,
        )
        .unwrap();
        let y = kernels::silu(&y).unwrap();
        let out = kernels::gated_residual(&a, &y, &film.narrow(2, 2 * h, h).unwrap()).unwrap();
        let grads = out.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        let mut v = vec![values(&out)];
        for t in [x.as_tensor(), film.as_tensor(), pos.as_tensor()] {
            v.push(values(grads.get(t).unwrap()));
        }
        v
    };
    let on = |threads: usize| on_threads(threads, run);
    let one = on(1);
    for threads in [2, 3, 8] {
        let many = on(threads);
        for (i, (a, b)) in one.iter().zip(&many).enumerate() {
            let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(
                same,
                "batch {batch}, output {i}: 1 and {threads} threads differ"
            );
        }
    }
}
