//! The parameter store: named `Var`s, seeded initialisation, strict safetensors I/O.
//!
//! A model is built with `Model::new(cfg, store.var_builder(&device))`. The first
//! time a name is asked for, the store creates it from candle's initialisation hint
//! (Kaiming, uniform, constant) with a generator seeded by `(seed, name)`, so the
//! same seed gives the same weights whatever the construction order. Loading checks
//! every name and shape against the built model and names the tensor at fault.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard};

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder};

use crate::error::{PolicyError, Result};
use haptic_common::SeededRng;

#[derive(Debug)]
struct Inner {
    seed: u64,
    vars: BTreeMap<String, Var>,
    /// Values new variables may still take (`None`: no limit); see
    /// [`ParamStore::with_budget`].
    budget: Option<usize>,
}

/// Named trainable tensors, sorted by name. Cloning shares the same variables.
#[derive(Debug, Clone)]
pub struct ParamStore {
    inner: Arc<Mutex<Inner>>,
}

impl ParamStore {
    /// An empty store whose new variables are drawn with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            inner: Arc::new(Mutex::new(Inner {
                seed,
                vars: BTreeMap::new(),
                budget: None,
            })),
        }
    }

    /// The same store, refusing to create variables of more than `values` scalars in
    /// all: a model built from a checkpoint's config (outside input) may not ask for
    /// more weights than its weights file holds, so a config edited to huge sizes is
    /// an error instead of gigabytes of freshly drawn weights.
    pub fn with_budget(self, values: usize) -> Self {
        self.lock().budget = Some(values);
        self
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // a panic while holding the lock cannot leave the map half-written
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A `VarBuilder` (f32) that creates its variables in this store.
    pub fn var_builder(&self, device: &Device) -> VarBuilder<'static> {
        VarBuilder::from_backend(Box::new(self.clone()), DType::F32, device.clone())
    }

    /// The initialisation seed.
    pub fn seed(&self) -> u64 {
        self.lock().seed
    }

    /// Parameter names, sorted.
    pub fn names(&self) -> Vec<String> {
        self.lock().vars.keys().cloned().collect()
    }

    /// The variable `name`.
    pub fn var(&self, name: &str) -> Option<Var> {
        self.lock().vars.get(name).cloned()
    }

    /// All `(name, variable)` pairs, sorted by name.
    pub fn vars(&self) -> Vec<(String, Var)> {
        self.lock()
            .vars
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect()
    }

    /// A snapshot (copy) of every tensor, sorted by name.
    pub fn snapshot(&self) -> Result<BTreeMap<String, Tensor>> {
        let mut out = BTreeMap::new();
        for (k, v) in self.vars() {
            out.insert(k, v.as_tensor().copy()?.detach());
        }
        Ok(out)
    }

    /// Scalar parameters in all tensors.
    pub fn num_params(&self) -> usize {
        self.lock().vars.values().map(|v| v.elem_count()).sum()
    }

    /// Saves every tensor to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let map: HashMap<String, Tensor> = self
            .vars()
            .into_iter()
            .map(|(k, v)| (k, v.as_tensor().clone()))
            .collect();
        candle_core::safetensors::save(&map, path).map_err(|source| PolicyError::Safetensors {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Overwrites every variable from a safetensors file. The file must hold exactly
    /// the store's names with the same shapes (f32); otherwise nothing is changed
    /// and the error names the tensor.
    pub fn load(&self, path: &Path) -> Result<()> {
        let device = self.device()?;
        let tensors = candle_core::safetensors::load(path, &device).map_err(|source| {
            PolicyError::Safetensors {
                path: path.to_path_buf(),
                source,
            }
        })?;
        self.assign(&tensors, path)
    }

    /// Overwrites every variable from `tensors` after checking names, shapes and
    /// dtypes (errors cite `source` as the file).
    pub fn assign(&self, tensors: &HashMap<String, Tensor>, source: &Path) -> Result<()> {
        let vars = self.vars();
        for (name, var) in &vars {
            let Some(t) = tensors.get(name) else {
                return Err(PolicyError::MissingTensor {
                    file: source.to_path_buf(),
                    name: name.clone(),
                    expected: var.dims().to_vec(),
                });
            };
            if t.dims() != var.dims() {
                return Err(PolicyError::ShapeMismatch {
                    file: source.to_path_buf(),
                    name: name.clone(),
                    expected: var.dims().to_vec(),
                    found: t.dims().to_vec(),
                });
            }
            if t.dtype() != DType::F32 {
                return Err(PolicyError::DTypeMismatch {
                    file: source.to_path_buf(),
                    name: name.clone(),
                    expected: "f32".into(),
                    found: format!("{:?}", t.dtype()),
                });
            }
        }
        let mut extra: Vec<&String> = tensors
            .keys()
            .filter(|k| !vars.iter().any(|(n, _)| n == *k))
            .collect();
        extra.sort();
        if let Some(name) = extra.first() {
            return Err(PolicyError::UnexpectedTensor {
                file: source.to_path_buf(),
                name: (*name).clone(),
            });
        }
        for (name, var) in &vars {
            if let Some(t) = tensors.get(name) {
                var.set(t)?;
            }
        }
        Ok(())
    }

    fn device(&self) -> Result<Device> {
        Ok(self
            .lock()
            .vars
            .values()
            .next()
            .map(|v| v.device().clone())
            .unwrap_or(Device::Cpu))
    }
}

/// Draws a tensor of `shape` from candle's initialisation hint with `rng`.
fn sample_init(
    init: Init,
    shape: &Shape,
    rng: &mut SeededRng,
    device: &Device,
) -> candle_core::Result<Tensor> {
    let n = shape.elem_count();
    let mut data = vec![0.0f32; n];
    match init {
        Init::Const(c) => data.iter_mut().for_each(|v| *v = c as f32),
        Init::Randn { mean, stdev } => rng.fill_normal(&mut data, mean, stdev),
        Init::Uniform { lo, up } => rng.fill_uniform(&mut data, lo, up),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let fan = fan.for_shape(shape).max(1);
            let std = non_linearity.gain() / (fan as f64).sqrt();
            match dist {
                candle_nn::init::NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    rng.fill_uniform(&mut data, -bound, bound)
                }
                candle_nn::init::NormalOrUniform::Normal => rng.fill_normal(&mut data, 0.0, std),
            }
        }
    }
    Tensor::from_vec(data, shape.clone(), device)
}

impl SimpleBackend for ParamStore {
    fn get(
        &self,
        s: Shape,
        name: &str,
        h: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut inner = self.lock();
        if let Some(v) = inner.vars.get(name) {
            if v.shape() != &s {
                candle_core::bail!(
                    "parameter `{name}` asked for with shape {:?}, it has {:?}",
                    s.dims(),
                    v.dims()
                );
            }
            return Ok(v.as_tensor().clone());
        }
        // the shape comes from a config: its product may overflow, or exceed the budget
        let Some(n) = s.dims().iter().try_fold(1usize, |n, &d| n.checked_mul(d)) else {
            candle_core::bail!("parameter `{name}`: shape {:?} overflows", s.dims());
        };
        if let Some(left) = inner.budget {
            if n > left {
                candle_core::bail!(
                    "parameter `{name}` of shape {:?} ({n} values): the model's config asks \
                     for more weights than its weights file holds",
                    s.dims()
                );
            }
            inner.budget = Some(left - n);
        }
        let mut rng = SeededRng::for_stream(inner.seed, name);
        let t = sample_init(h, &s, &mut rng, dev)?.to_dtype(dtype)?;
        let var = Var::from_tensor(&t)?;
        let out = var.as_tensor().clone();
        inner.vars.insert(name.to_string(), var);
        Ok(out)
    }

    fn get_unchecked(
        &self,
        name: &str,
        _dtype: DType,
        _dev: &Device,
    ) -> candle_core::Result<Tensor> {
        match self.lock().vars.get(name) {
            Some(v) => Ok(v.as_tensor().clone()),
            None => candle_core::bail!("parameter `{name}` is not in the store"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.lock().vars.contains_key(name)
    }
}
