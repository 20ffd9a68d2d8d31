//! AdamW with global-norm gradient clipping and a state that can be saved, so a
//! resumed run continues exactly where it stopped (candle's own AdamW keeps its
//! moments private).

use std::collections::HashMap;
use std::path::Path;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};
use crate::params::ParamStore;

/// Optimizer settings (defaults follow SmolVLA's fine-tuning recipe, with a
/// laptop-scale learning rate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdamWConfig {
    /// Learning rate after warm-up (1e-3).
    pub lr: f64,
    /// First-moment decay (0.9).
    pub beta1: f64,
    /// Second-moment decay (0.95).
    pub beta2: f64,
    /// Denominator `ε` (1e-8).
    pub eps: f64,
    /// Decoupled weight decay (0; decay towards zero would fight the anchor).
    pub weight_decay: f64,
    /// Clip the global gradient norm to this (10), `None` = no clipping.
    pub grad_clip_norm: Option<f64>,
    /// Linear learning-rate warm-up over this many steps (0 = none).
    pub lr_warmup_steps: u64,
    /// Cosine decay from `lr` to `min_lr` over this many steps after the warm-up
    /// (0 = constant `lr`), as SmolVLA's scheduler.
    pub decay_steps: u64,
    /// Learning rate at the end of the decay.
    pub min_lr: f64,
}

impl Default for AdamWConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.95,
            eps: 1e-8,
            weight_decay: 0.0,
            grad_clip_norm: Some(10.0),
            lr_warmup_steps: 0,
            decay_steps: 0,
            min_lr: 0.0,
        }
    }
}

impl AdamWConfig {
    /// Learning rate of optimizer step `step` (0-based): linear warm-up, then
    /// cosine decay (if set), then `min_lr`.
    pub fn lr_at(&self, step: u64) -> f64 {
        if step < self.lr_warmup_steps {
            return self.lr * (step + 1) as f64 / self.lr_warmup_steps as f64;
        }
        if self.decay_steps == 0 {
            return self.lr;
        }
        let p = ((step - self.lr_warmup_steps) as f64 / self.decay_steps as f64).min(1.0);
        self.min_lr + 0.5 * (self.lr - self.min_lr) * (1.0 + (std::f64::consts::PI * p).cos())
    }
}

#[derive(Debug)]
struct Slot {
    name: String,
    var: Var,
    m: Tensor,
    v: Tensor,
    /// Element-wise factor on this variable's step (`None`: 1), see
    /// [`AdamW::set_lr_scale`].
    lr_scale: Option<Tensor>,
}

/// AdamW over every variable of a [`ParamStore`].
#[derive(Debug)]
pub struct AdamW {
    cfg: AdamWConfig,
    slots: Vec<Slot>,
    step: u64,
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateInfo {
    /// Learning rate used.
    pub lr: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
}

impl AdamW {
    /// An optimizer with zero moments at step 0.
    pub fn new(params: &ParamStore, cfg: AdamWConfig) -> Result<Self> {
        let slots = params
            .vars()
            .into_iter()
            .map(|(name, var)| {
                let m = var.as_tensor().zeros_like()?;
                let v = var.as_tensor().zeros_like()?;
                Ok(Slot {
                    name,
                    var,
                    m,
                    v,
                    lr_scale: None,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            cfg,
            slots,
            step: 0,
        })
    }

    /// Updates done so far.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Scales the step of variable `name` element by element by `scale` (its shape;
    /// `None`: back to 1), so parts of one model can learn at different rates. The
    /// factor multiplies the whole decoupled update, weight decay included, and is not
    /// part of the saved state: whoever sets it sets it again on resuming.
    pub fn set_lr_scale(&mut self, name: &str, scale: Option<Tensor>) -> Result<()> {
        let slot = self
            .slots
            .iter_mut()
            .find(|s| s.name == name)
            .ok_or_else(|| {
                PolicyError::bad_input(
                    format!("lr_scale.{name}"),
                    "the optimizer has no variable of that name",
                )
            })?;
        if let Some(t) = &scale
            && t.dims() != slot.var.dims()
        {
            return Err(PolicyError::bad_input(
                format!("lr_scale.{name}"),
                format!(
                    "factor shape {:?} is not the variable's {:?}",
                    t.dims(),
                    slot.var.dims()
                ),
            ));
        }
        slot.lr_scale = scale;
        Ok(())
    }

    /// Sets the step count (resuming without saved moments).
    pub fn set_step_count(&mut self, step: u64) {
        self.step = step;
    }

    /// The settings.
    pub fn config(&self) -> &AdamWConfig {
        &self.cfg
    }

    /// One update from `grads`. Variables without a gradient are left alone.
    pub fn step(&mut self, grads: &GradStore) -> Result<UpdateInfo> {
        let lr = self.cfg.lr_at(self.step);
        // global gradient norm
        let mut sq = 0.0f64;
        for s in &self.slots {
            if let Some(g) = grads.get(s.var.as_tensor()) {
                sq += f64::from(g.sqr()?.sum_all()?.to_scalar::<f32>()?);
            }
        }
        let grad_norm = sq.sqrt();
        if !grad_norm.is_finite() {
            return Err(PolicyError::bad_input(
                "gradients",
                "non-finite gradient norm (diverged?)",
            ));
        }
        let clip = match self.cfg.grad_clip_norm {
            Some(max) if grad_norm > max => max / (grad_norm + 1e-6),
            _ => 1.0,
        };
        self.step += 1;
        let t = self.step as i32;
        let (b1, b2) = (self.cfg.beta1, self.cfg.beta2);
        let bc1 = 1.0 - b1.powi(t);
        let bc2 = 1.0 - b2.powi(t);
        for s in &mut self.slots {
            let Some(g) = grads.get(s.var.as_tensor()) else {
                continue;
            };
            let g = if clip < 1.0 { (g * clip)? } else { g.clone() };
            s.m = ((&s.m * b1)? + (&g * (1.0 - b1))?)?;
            s.v = ((&s.v * b2)? + (g.sqr()? * (1.0 - b2))?)?;
            let m_hat = (&s.m / bc1)?;
            let v_hat = (&s.v / bc2)?;
            let update = (m_hat / (v_hat.sqrt()? + self.cfg.eps)?)?;
            let theta = s.var.as_tensor();
            let mut delta = (update * lr)?;
            if self.cfg.weight_decay > 0.0 {
                delta = (delta + (theta * (lr * self.cfg.weight_decay))?)?;
            }
            if let Some(f) = &s.lr_scale {
                delta = (delta * f)?;
            }
            s.var.set(&(theta - delta)?)?;
        }
        Ok(UpdateInfo { lr, grad_norm })
    }

    /// Saves the moments (`m.<name>`, `v.<name>`) to a safetensors file; the step
    /// count goes in the checkpoint's JSON.
    pub fn save_state(&self, path: &Path) -> Result<()> {
        let mut map = HashMap::new();
        for s in &self.slots {
            map.insert(format!("m.{}", s.name), s.m.clone());
            map.insert(format!("v.{}", s.name), s.v.clone());
        }
        candle_core::safetensors::save(&map, path).map_err(|source| PolicyError::Safetensors {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Restores moments saved by [`AdamW::save_state`] and the step count `step`
    /// (errors name a missing or misshapen tensor).
    pub fn load_state(&mut self, path: &Path, step: u64) -> Result<()> {
        let device = self
            .slots
            .first()
            .map(|s| s.var.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        let map = candle_core::safetensors::load(path, &device).map_err(|source| {
            PolicyError::Safetensors {
                path: path.to_path_buf(),
                source,
            }
        })?;
        let mut restored = Vec::with_capacity(self.slots.len());
        for s in &self.slots {
            let get = |key: String| -> Result<Tensor> {
                let t = map.get(&key).ok_or_else(|| PolicyError::MissingTensor {
                    file: path.to_path_buf(),
                    name: key.clone(),
                    expected: s.var.dims().to_vec(),
                })?;
                if t.dims() != s.var.dims() {
                    return Err(PolicyError::ShapeMismatch {
                        file: path.to_path_buf(),
                        name: key,
                        expected: s.var.dims().to_vec(),
                        found: t.dims().to_vec(),
                    });
                }
                Ok(t.clone())
            };
            let m = get(format!("m.{}", s.name))?;
            let v = get(format!("v.{}", s.name))?;
            restored.push((m, v));
        }
        for (s, (m, v)) in self.slots.iter_mut().zip(restored) {
            s.m = m;
            s.v = v;
        }
        self.step = step;
        Ok(())
    }
}
