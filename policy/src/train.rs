//! Training: one optimizer step at a time, for the CLI's `train` and `distill`.
//!
//! * baseline — plain flow matching: [`Trainer::train_step`] with no weights;
//! * teacher — SA-RWFM (Algorithm 1): [`Trainer::rwfm_step`], with an [`Anchor`] to
//!   the baseline's weights ([`crate::distill::teacher_from_baseline`] makes both);
//! * student — blended targets: [`Trainer::distill_step`].
//!
//! ```no_run
//! # use haptic_policy::*;
//! # fn batches() -> Vec<Batch> { vec![] }
//! # fn main() -> Result<()> {
//! let cfg = ModelConfig::so101(PolicyKind::Baseline, ObsMode::State);
//! let (model, params) = FlowModel::init(&cfg, 0)?;
//! let mut trainer = Trainer::new(model, params, TrainConfig::default())?;
//! let mut log = LossCsv::create(std::path::Path::new("loss.csv"))?;
//! for batch in batches() {
//!     let stats = trainer.train_step(&batch, None)?;
//!     log.write(&stats, None)?;
//! }
//! trainer.save(std::path::Path::new("out/baseline"))?;
//! # Ok(()) }
//! ```

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Tensor};

use crate::batch::Batch;
use crate::checkpoint::{self, CheckpointPaths, TrainState};
use crate::distill::{AlphaD, blend_targets};
use crate::error::{PolicyError, Result};
use crate::flow_matching::{FlowDraw, draw_flow};
use crate::model::FlowModel;
use crate::optim::AdamW;
use crate::params::ParamStore;
use crate::sarwfm::{
    Anchor, RewardScores, SampleWeights, check_weights, sample_weights, weighted_loss,
};
pub use crate::train_config::TrainConfig;
use haptic_common::SeededRng;

mod shard;
pub use shard::prefer_unpooled_elementwise;

/// What one step did (one CSV row of [`crate::LossCsv`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StepStats {
    /// Optimizer steps done, this one included (1 after the first).
    pub step: u64,
    /// `L_total = L_weighted + λ_anchor · L_anchor` (the minimised loss).
    pub loss_total: f32,
    /// Unweighted mean of the masked per-sample losses `L_i` (plain FM).
    pub loss_fm: f32,
    /// `Σ w L / Σ w` (equals `loss_fm` when all weights are 1).
    pub loss_weighted: f32,
    /// `L_anchor`, when an anchor is set.
    pub loss_anchor: Option<f32>,
    /// The tactile-token head's mean squared error against the teacher's tokens,
    /// when it is fitted ([`Trainer::distill_token_step`]; part of `loss_total`).
    pub loss_token: Option<f32>,
    /// `α` used for the weights (0 when no rewards were given).
    pub alpha: f64,
    /// `λ_anchor` used (0 without anchor).
    pub lambda_anchor: f64,
    /// Learning rate used.
    pub lr: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// Smallest per-sample weight.
    pub weight_min: f32,
    /// Largest per-sample weight.
    pub weight_max: f32,
}

/// A model, its parameters, the optimizer and the noise generator.
#[derive(Debug)]
pub struct Trainer {
    model: FlowModel,
    params: ParamStore,
    opt: AdamW,
    rng: SeededRng,
    cfg: TrainConfig,
    anchor: Option<(Anchor, BTreeMap<String, Tensor>)>,
    /// The weights' moving average (when `cfg.ema_decay > 0`), by name.
    ema: Option<BTreeMap<String, Tensor>>,
    /// Shards a step splits its batch into (see [`shard`]).
    shards: usize,
}

impl Trainer {
    /// A trainer at step 0.
    pub fn new(model: FlowModel, params: ParamStore, cfg: TrainConfig) -> Result<Self> {
        cfg.rwfm.validate()?;
        if !(cfg.gripper_loss_weight.is_finite() && cfg.gripper_loss_weight > 0.0) {
            return Err(PolicyError::bad_config(
                "train.gripper_loss_weight",
                format!("{} is not a positive number", cfg.gripper_loss_weight),
            ));
        }
        if !(cfg.anchored_lr_scale.is_finite() && cfg.anchored_lr_scale > 0.0) {
            return Err(PolicyError::bad_config(
                "train.anchored_lr_scale",
                format!("{} is not a positive number", cfg.anchored_lr_scale),
            ));
        }
        if !(0.0..1.0).contains(&cfg.ema_decay) {
            return Err(PolicyError::bad_config(
                "train.ema_decay",
                format!("{} is not in [0, 1)", cfg.ema_decay),
            ));
        }
        let opt = AdamW::new(&params, cfg.optimizer.clone())?;
        let ema = (cfg.ema_decay > 0.0)
            .then(|| params.snapshot())
            .transpose()?;
        Ok(Self {
            rng: SeededRng::new(cfg.seed),
            model,
            params,
            opt,
            cfg,
            anchor: None,
            ema,
            shards: shard::DEFAULT_SHARDS,
        })
    }

    /// One update of the moving average after optimizer step `k` (1-based).
    fn update_ema(&mut self, k: u64) -> Result<()> {
        let Some(ema) = &mut self.ema else {
            return Ok(());
        };
        let d = self.cfg.ema_decay.min((1.0 + k as f64) / (10.0 + k as f64));
        for (name, var) in self.params.vars() {
            if let Some(avg) = ema.get_mut(&name) {
                *avg = ((&*avg * d)? + (var.as_tensor() * (1.0 - d))?)?.detach();
            }
        }
        Ok(())
    }

    /// The weights a checkpoint saves as the model: the moving average when one
    /// is kept, else the optimizer's.
    pub fn model_weights(&self) -> Result<BTreeMap<String, Tensor>> {
        match &self.ema {
            Some(ema) => Ok(ema.clone()),
            None => self.params.snapshot(),
        }
    }

    /// Sets (or clears) the anchor reference θ0: name → tensor, e.g. the baseline's
    /// weights (see [`Anchor`]).
    /// With `anchored_lr_scale` ≠ 1 the anchored blocks learn at that fraction of the
    /// rate from then on.
    pub fn set_anchor(&mut self, reference: Option<BTreeMap<String, Tensor>>) -> Result<()> {
        if let Some((old, _)) = &self.anchor {
            for (name, _, _) in old.blocks() {
                self.opt.set_lr_scale(name, None)?;
            }
        }
        self.anchor = match reference {
            Some(r) => Some((Anchor::new(&self.params, &r)?, r)),
            None => None,
        };
        let s = self.cfg.anchored_lr_scale;
        if s != 1.0
            && let Some((anchor, _)) = &self.anchor
        {
            let device = self.model.device().clone();
            for (name, dims, block) in anchor.blocks() {
                // 1 everywhere, s on the block θ0 covers
                let mut f = (Tensor::ones(block, DType::F32, &device)? * (s - 1.0))?;
                for (d, (&n, &b)) in dims.iter().zip(block).enumerate() {
                    if n > b {
                        f = f.pad_with_zeros(d, 0, n - b)?;
                    }
                }
                self.opt.set_lr_scale(name, Some((f + 1.0)?))?;
            }
        }
        Ok(())
    }

    /// The anchor, if set.
    pub fn anchor(&self) -> Option<&Anchor> {
        self.anchor.as_ref().map(|(a, _)| a)
    }

    /// Optimizer steps done.
    pub fn step(&self) -> u64 {
        self.opt.step_count()
    }

    /// The model being trained (it reads the live parameters).
    pub fn model(&self) -> &FlowModel {
        &self.model
    }

    /// The parameters.
    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// The settings.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// Noise and flow times for `b` samples from `rng`.
    fn draw(&self, b: usize, rng: &mut SeededRng) -> Result<FlowDraw> {
        draw_flow(
            rng,
            b,
            self.model.config().chunk_values(),
            self.cfg.time_sampling,
            self.model.device(),
        )
    }

    /// Masked per-sample losses `L_i` `[B]` with fresh noise and times from `rng`.
    fn per_sample_loss(&self, batch: &Batch, rng: &mut SeededRng) -> Result<Tensor> {
        let draw = self.draw(batch.len(), rng)?;
        shard::per_sample_loss(&self.model, &self.cfg, batch, &draw.noise, &draw.t)
    }

    /// Sets how many shards a step splits its batch into (default 2; 1 = one pass
    /// over the whole batch). For tests and A/B timings; not saved.
    #[doc(hidden)]
    pub fn set_batch_shards(&mut self, shards: usize) {
        self.shards = shards.max(1);
    }

    /// The gradients the next plain or weighted step (`weights` as for
    /// [`Self::train_step`], `teacher_tokens` as for [`Self::distill_token_step`],
    /// anchor term included) would take, by parameter name, over `shards` shards;
    /// nothing changes. For the sharding's tests.
    #[doc(hidden)]
    pub fn step_gradients(
        &self,
        batch: &Batch,
        weights: Option<&[f32]>,
        teacher_tokens: Option<&Tensor>,
        shards: usize,
    ) -> Result<BTreeMap<String, Tensor>> {
        let ones = vec![1.0f32; batch.len()];
        let w = weights.unwrap_or(&ones);
        let mut rng = self.rng.clone();
        let (g, _) = self.gradients(batch, w, teacher_tokens, &mut rng, shards)?;
        let mut out = BTreeMap::new();
        for (name, var) in self.params.vars() {
            if let Some(t) = g.grads.get(var.as_tensor()) {
                out.insert(name, t.clone());
            }
        }
        Ok(out)
    }

    /// The step's gradients from a fresh draw of `rng`, and the anchor's
    /// `(L_anchor, λ)` when one is set.
    fn gradients(
        &self,
        batch: &Batch,
        w: &[f32],
        teacher_tokens: Option<&Tensor>,
        rng: &mut SeededRng,
        shards: usize,
    ) -> Result<(shard::StepGradients, Option<(Tensor, f64)>)> {
        if batch.is_empty() {
            return Err(PolicyError::bad_input("batch", "no sample"));
        }
        check_weights(w, batch.len())?;
        let draw = self.draw(batch.len(), rng)?;
        let anchor = match &self.anchor {
            Some((a, _)) => Some((a.loss()?, self.cfg.rwfm.lambda_at(self.opt.step_count()))),
            None => None,
        };
        let term = anchor
            .as_ref()
            .map(|(la, lambda)| la * *lambda)
            .transpose()?;
        let inputs = shard::StepInputs {
            model: &self.model,
            cfg: &self.cfg,
            batch,
            draw: &draw,
            weights: w,
            anchor_term: term.as_ref(),
            teacher_tokens,
        };
        Ok((shard::gradients(&inputs, shards)?, anchor))
    }

    /// One optimizer step on `L = Σ w_i L_i / Σ w_i (+ λ_anchor(step) · L_anchor)`.
    /// `weights` are per sample (> 0); `None` means all 1, i.e. plain flow matching.
    pub fn train_step(&mut self, batch: &Batch, weights: Option<&[f32]>) -> Result<StepStats> {
        if batch.is_empty() {
            return Err(PolicyError::bad_input("batch", "no sample"));
        }
        self.weighted_step(batch, weights, 0.0, None)
    }

    /// `teacher_tokens` `[B, proj_dim]`: the teacher's tactile tokens of the batch,
    /// which the model's token head is fitted to (mean squared error, added to the
    /// loss; the head's inputs and output are detached elsewhere, so this term
    /// trains the head alone).
    fn weighted_step(
        &mut self,
        batch: &Batch,
        weights: Option<&[f32]>,
        alpha: f64,
        teacher_tokens: Option<&Tensor>,
    ) -> Result<StepStats> {
        let mut rng = self.rng.clone();
        let ones;
        let w = match weights {
            Some(w) => w,
            None => {
                ones = vec![1.0f32; batch.len()];
                &ones
            }
        };
        let (g, anchor) = self.gradients(batch, w, teacher_tokens, &mut rng, self.shards)?;
        let info = self.opt.step(&g.grads)?;
        self.update_ema(self.opt.step_count())?;
        self.rng = rng;
        let per = g.per;
        let l_token = g.token;
        let l_w = weighted_loss(&per, w)?;
        let (total, l_anchor, lambda) = match anchor {
            Some((la, lambda)) => (((&l_w + (&la * lambda)?)?), Some(la), lambda),
            None => (l_w.clone(), None, 0.0),
        };
        let total = match &l_token {
            Some(l) => (total + l)?,
            None => total,
        };
        let scalar = |t: &Tensor| -> Result<f32> { Ok(t.to_scalar::<f32>()?) };
        Ok(StepStats {
            step: self.opt.step_count(),
            loss_total: scalar(&total)?,
            loss_fm: per.mean_all()?.to_scalar::<f32>()?,
            loss_weighted: scalar(&l_w)?,
            loss_anchor: l_anchor.as_ref().map(scalar).transpose()?,
            loss_token: l_token.as_ref().map(scalar).transpose()?,
            alpha,
            lambda_anchor: lambda,
            lr: info.lr,
            grad_norm: info.grad_norm,
            weight_min: w.iter().copied().fold(f32::INFINITY, f32::min),
            weight_max: w.iter().copied().fold(f32::NEG_INFINITY, f32::max),
        })
    }

    /// One SA-RWFM step (Algorithm 1): weights from the batch's chunk and episode
    /// scores at the warm-up's current `α`, then the weighted, anchored update.
    pub fn rwfm_step(
        &mut self,
        batch: &Batch,
        scores: &RewardScores,
    ) -> Result<(StepStats, SampleWeights)> {
        if scores.chunk.len() != batch.len() {
            return Err(PolicyError::bad_input(
                "scores",
                format!("{} scores for {} samples", scores.chunk.len(), batch.len()),
            ));
        }
        let alpha = self.cfg.rwfm.alpha_at(self.step());
        let sw = sample_weights(scores, alpha, &self.cfg.rwfm)?;
        let stats = self.weighted_step(batch, Some(&sw.weights), alpha, None)?;
        Ok((stats, sw))
    }

    /// One distillation step (Stage 3) on blended targets
    /// `(1 − α_d)·a^GT + α_d·â^T` (`α_d` per value, see [`AlphaD`]); `teacher_actions`
    /// `[B, K, A]` raw units.
    pub fn distill_step(
        &mut self,
        batch: &Batch,
        teacher_actions: &Tensor,
        alpha_d: impl Into<AlphaD>,
    ) -> Result<StepStats> {
        self.blended_step(batch, teacher_actions, alpha_d, None)
    }

    /// [`Self::distill_step`] for a student with a tactile-token head, which is
    /// fitted in the same step to `teacher_tokens` `[B, proj_dim]`, the teacher's
    /// tactile tokens of the batch's frames ([`FlowModel::tactile_token`]).
    pub fn distill_token_step(
        &mut self,
        batch: &Batch,
        teacher_actions: &Tensor,
        alpha_d: impl Into<AlphaD>,
        teacher_tokens: &Tensor,
    ) -> Result<StepStats> {
        self.blended_step(batch, teacher_actions, alpha_d, Some(teacher_tokens))
    }

    /// One step on Stage 3's blended targets, the token head fitted too when
    /// `teacher_tokens` are given.
    fn blended_step(
        &mut self,
        batch: &Batch,
        teacher_actions: &Tensor,
        alpha_d: impl Into<AlphaD>,
        teacher_tokens: Option<&Tensor>,
    ) -> Result<StepStats> {
        if batch.is_empty() {
            return Err(PolicyError::bad_input("batch", "no sample"));
        }
        let blended = blend_targets(&batch.actions, teacher_actions, alpha_d)?;
        self.weighted_step(&batch.with_actions(blended)?, None, 0.0, teacher_tokens)
    }

    /// Multiplies the learning rate of every parameter whose name starts with
    /// `prefix` by `scale` (> 0), e.g. a freshly drawn head inside a model that is
    /// fine-tuned slowly. Not saved: whoever sets it sets it again on resuming.
    pub fn set_lr_scale_of(&mut self, prefix: &str, scale: f64) -> Result<()> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(PolicyError::bad_input(
                format!("lr_scale.{prefix}"),
                format!("{scale} is not a positive number"),
            ));
        }
        let device = self.model.device().clone();
        for (name, var) in self.params.vars() {
            if name.starts_with(prefix) {
                let f = (Tensor::ones(var.dims(), DType::F32, &device)? * scale)?;
                self.opt.set_lr_scale(&name, Some(f))?;
            }
        }
        Ok(())
    }

    /// Mean masked flow-matching loss on `batch` with noise from `seed` (the same
    /// seed gives comparable numbers across evaluations); no update. For the
    /// distillation's validation use the demonstrations as targets (`α_d = 0`).
    pub fn eval_loss(&self, batch: &Batch, seed: u64) -> Result<f32> {
        let mut rng = SeededRng::new(seed);
        let per = self.per_sample_loss(batch, &mut rng)?.detach();
        Ok(per.mean_all()?.to_scalar::<f32>()?)
    }

    /// Saves a resumable checkpoint into `dir`: weights (the moving average, when
    /// kept; the optimizer's own then go to `live.safetensors`), config and train
    /// state (`model.json`: step count, generator state, settings), optimizer
    /// moments and the anchor reference.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let paths = CheckpointPaths::of(dir);
        paths.create_dir()?;
        self.opt.save_state(&paths.optimizer)?;
        if self.ema.is_some() {
            let live: HashMap<String, Tensor> = self.params.snapshot()?.into_iter().collect();
            checkpoint::save_tensors_atomic(&live, &paths.live)?;
        }
        if let Some((_, reference)) = &self.anchor {
            let map: HashMap<String, Tensor> = reference
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect();
            checkpoint::save_tensors_atomic(&map, &paths.anchor)?;
        }
        let state = TrainState {
            step: self.opt.step_count(),
            rng_state: self.rng.state(),
            config: self.cfg.clone(),
            optimizer_state: true,
            anchor: self.anchor.is_some(),
            live_weights: self.ema.is_some(),
        };
        checkpoint::save_model_weights(
            dir,
            &self.model,
            &self.params,
            &self.model_weights()?,
            Some(state),
        )
    }

    /// Resumes from a checkpoint saved by [`Trainer::save`]: same weights, optimizer
    /// moments, step count, generator state and anchor, so the next step is the one
    /// the saved run would have taken. A plain model checkpoint (no train state)
    /// starts at step 0 with `TrainConfig::default()`.
    pub fn resume(dir: &Path) -> Result<Self> {
        let (model, params, meta) = checkpoint::load_model(dir)?;
        let state = meta.train;
        let cfg = state.as_ref().map(|s| s.config.clone()).unwrap_or_default();
        let mut trainer = Self::new(model, params, cfg)?;
        if let Some(s) = state {
            if s.live_weights {
                // the model file holds the average (Self::new just copied it); the
                // optimizer continues from its own weights
                let path = CheckpointPaths::of(dir).live;
                trainer.params.load(&path)?;
            }
            if s.optimizer_state {
                trainer
                    .opt
                    .load_state(&CheckpointPaths::of(dir).optimizer, s.step)?;
            } else {
                trainer.opt.set_step_count(s.step);
            }
            trainer.rng = SeededRng::from_state(s.rng_state);
            if s.anchor {
                let path = CheckpointPaths::of(dir).anchor;
                let map = candle_core::safetensors::load(&path, trainer.model.device())
                    .map_err(|source| PolicyError::Safetensors { path, source })?;
                trainer.set_anchor(Some(map.into_iter().collect()))?;
            }
        }
        Ok(trainer)
    }
}
