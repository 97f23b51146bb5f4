//! The project's own AdamW step (PyTorch `torch.optim.AdamW` semantics) with a learning rate
//! **and** a weight decay chosen per step, as the official schedule rewrites both every batch.
//!
//! burn's `AdamW` computes the same update (its ε is settable too, `with_epsilon`), but takes its
//! weight decay once, at construction, while the official schedule (`CyclicLRWithRestarts`)
//! sets a new one for every batch; so the project owns this step. Per parameter, with `t` the
//! step count:
//!
//! ```text
//! p ← p · (1 − lr · wd)
//! m ← β₁ m + (1 − β₁) g          v ← β₂ v + (1 − β₂) g²
//! p ← p − (lr / (1 − β₁ᵗ)) · m / (√v / √(1 − β₂ᵗ) + ε)
//! ```
//!
//! Three steps with changing lr and weight decay agree with `torch.optim.AdamW` to 1e-7 (test
//! `matches_torch_adamw_with_per_step_lr_and_wd`). Moments are keyed by the parameter's module
//! path (`head.0.weight`), which is stable across processes, unlike burn's `ParamId`;
//! [`AdamW::snapshot`] turns them into host vectors for a checkpoint. Parameters without a
//! gradient (e.g. frozen ones) are left untouched and keep no state, like PyTorch. Each
//! parameter's update is `grouprec_kernels::adamw`: one pass in place on burn-flex, burn's
//! operations on other devices, bit for bit the same values.

use std::collections::BTreeMap;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use grouprec_kernels::{AdamWMoments, AdamWUpdate};

use crate::schedule::StepParams;

/// Fixed AdamW hyper-parameters (lr and weight decay come per step).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamWConfig {
    /// β₁.
    pub beta_1: f64,
    /// β₂.
    pub beta_2: f64,
    /// ε, added after the bias-corrected root.
    pub epsilon: f64,
    /// Clip the global L2 norm of all gradients to this value before the step (PyTorch
    /// `clip_grad_norm_` with its 1e-6 guard); `None` = no clipping (the official setting).
    pub clip_grad_norm: Option<f64>,
}

impl Default for AdamWConfig {
    /// The official betas (0.9, 0.999), ε 1e-8, no clipping.
    fn default() -> Self {
        Self { beta_1: 0.9, beta_2: 0.999, epsilon: 1e-8, clip_grad_norm: None }
    }
}

struct Moments {
    m: Tensor<1>,
    v: Tensor<1>,
    /// Steps this parameter took (PyTorch's per-parameter `state['step']`).
    step: u64,
    shape: Vec<usize>,
}

/// AdamW with its per-parameter moments and step count.
pub struct AdamW {
    config: AdamWConfig,
    step: u64,
    moments: BTreeMap<String, Moments>,
}

impl std::fmt::Debug for AdamW {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AdamW")
            .field("config", &self.config)
            .field("step", &self.step)
            .field("params", &self.moments.len())
            .finish()
    }
}

/// One parameter's moments on the host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MomentSnapshot {
    /// The parameter's shape.
    pub shape: Vec<usize>,
    /// Steps this parameter took (its bias-correction count).
    pub step: u64,
    /// First moment, row-major.
    pub m: Vec<f32>,
    /// Second moment, row-major.
    pub v: Vec<f32>,
}

/// The whole optimizer state on the host, for a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamWSnapshot {
    /// The fixed hyper-parameters.
    pub config: AdamWConfig,
    /// Optimizer steps taken.
    pub step: u64,
    /// Moments keyed by module path.
    pub moments: BTreeMap<String, MomentSnapshot>,
}

/// Errors restoring optimizer state.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AdamWError {
    /// The snapshot is inconsistent.
    #[error("bad optimizer snapshot: {0}")]
    Snapshot(String),
    /// The safetensors file could not be written or read.
    #[error("optimizer safetensors: {0}")]
    Safetensors(String),
}

/// safetensors metadata key holding the JSON of the config and per-parameter step counts.
pub const SAFETENSORS_META_KEY: &str = "grouprec.adamw";

#[derive(Serialize, Deserialize)]
struct SafetensorsMeta {
    config: AdamWConfig,
    step: u64,
    /// Per-parameter step counts, by module path.
    param_steps: BTreeMap<String, u64>,
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl AdamWSnapshot {
    /// Serialises to a safetensors buffer: tensors `exp_avg.<path>` and `exp_avg_sq.<path>`
    /// (f32, the parameter's shape, PyTorch's state names), the rest as JSON metadata under
    /// [`SAFETENSORS_META_KEY`].
    pub fn to_safetensors(&self) -> Result<Vec<u8>, AdamWError> {
        let err = |e: String| AdamWError::Safetensors(e);
        let meta = SafetensorsMeta {
            config: self.config,
            step: self.step,
            param_steps: self.moments.iter().map(|(k, m)| (k.clone(), m.step)).collect(),
        };
        let meta_json = serde_json::to_string(&meta).map_err(|e| err(e.to_string()))?;
        let mut buffers: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
        for (k, m) in &self.moments {
            buffers.push((format!("exp_avg.{k}"), m.shape.clone(), f32_bytes(&m.m)));
            buffers.push((format!("exp_avg_sq.{k}"), m.shape.clone(), f32_bytes(&m.v)));
        }
        let mut views = Vec::with_capacity(buffers.len());
        for (name, shape, bytes) in &buffers {
            let view =
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                    .map_err(|e| err(e.to_string()))?;
            views.push((name.clone(), view));
        }
        let info = std::collections::HashMap::from([(SAFETENSORS_META_KEY.to_string(), meta_json)]);
        safetensors::serialize(views, Some(info)).map_err(|e| err(e.to_string()))
    }

    /// Reads [`Self::to_safetensors`] output.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, AdamWError> {
        let err = |e: String| AdamWError::Safetensors(e);
        let (_, header) =
            safetensors::SafeTensors::read_metadata(bytes).map_err(|e| err(e.to_string()))?;
        let meta_json = header
            .metadata()
            .as_ref()
            .and_then(|m| m.get(SAFETENSORS_META_KEY))
            .ok_or_else(|| err(format!("no {SAFETENSORS_META_KEY} metadata")))?;
        let meta: SafetensorsMeta =
            serde_json::from_str(meta_json).map_err(|e| err(e.to_string()))?;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| err(e.to_string()))?;
        let read = |name: &str| -> Result<(Vec<usize>, Vec<f32>), AdamWError> {
            let t = st.tensor(name).map_err(|e| err(format!("{name}: {e}")))?;
            if t.dtype() != safetensors::Dtype::F32 {
                return Err(err(format!("{name}: dtype {:?}, expected F32", t.dtype())));
            }
            let values = t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            Ok((t.shape().to_vec(), values))
        };
        let mut moments = BTreeMap::new();
        for (k, &step) in &meta.param_steps {
            let (shape, m) = read(&format!("exp_avg.{k}"))?;
            let (shape_v, v) = read(&format!("exp_avg_sq.{k}"))?;
            if shape != shape_v {
                return Err(err(format!("{k}: exp_avg {shape:?} vs exp_avg_sq {shape_v:?}")));
            }
            moments.insert(k.clone(), MomentSnapshot { shape, step, m, v });
        }
        Ok(Self { config: meta.config, step: meta.step, moments })
    }
}

/// What one [`AdamW::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The global gradient L2 norm before clipping.
    pub grad_norm: f64,
    /// The factor the gradients were multiplied by (1 without clipping).
    pub clip_factor: f64,
    /// Parameters updated.
    pub updated: usize,
}

struct PathVisitor<'a> {
    path: Vec<String>,
    grads: &'a GradientsParams,
    sum_sq: f64,
}

impl ModuleVisitor for PathVisitor<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.sum_sq += grouprec_kernels::sum_of_squares(&g);
        }
    }
}

struct StepMapper<'a> {
    path: Vec<String>,
    grads: &'a mut GradientsParams,
    moments: &'a mut BTreeMap<String, Moments>,
    params: StepParams,
    config: AdamWConfig,
    clip_factor: f64,
    updated: usize,
    /// `Σ g²` of the gradients the step read.
    sum_sq: f64,
}

impl StepMapper<'_> {
    fn update<const D: usize>(&mut self, id: ParamId, value: Tensor<D>) -> Tensor<D> {
        let Some(grad) = self.grads.remove::<D>(id) else {
            return value;
        };
        let key = self.path.join(".");
        let shape = value.dims().to_vec();
        let was_autodiff = value.is_autodiff();
        let require_grad = value.is_require_grad();
        let p = if was_autodiff { value.inner() } else { value };
        let c = self.config;
        let (moments, step) = match self.moments.remove(&key) {
            Some(Moments { m, v, step, .. }) => (Some(AdamWMoments { m, v }), step + 1),
            None => (None, 1),
        };
        let StepParams { lr, weight_decay } = self.params;
        let update = AdamWUpdate {
            clip: self.clip_factor,
            beta_1: c.beta_1,
            beta_2: c.beta_2,
            epsilon: c.epsilon,
            lr,
            weight_decay,
            step,
        };
        // One pass on the host for burn-flex tensors, burn's operations elsewhere (wgpu);
        // the two agree bit for bit (grouprec-kernels' tests).
        let done = grouprec_kernels::adamw(&update, p, grad, moments);
        self.sum_sq += done.grad_sum_sq;
        let (p, AdamWMoments { m, v }) = (done.param, done.moments);
        self.moments.insert(key, Moments { m, v, step, shape });
        self.updated += 1;
        if was_autodiff {
            let p = Tensor::from_inner(p);
            if require_grad { p.require_grad() } else { p }
        } else {
            p
        }
    }
}

impl ModuleMapper for StepMapper<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let tensor = self.update(id, tensor);
        Param::from_mapped_value(id, tensor, mapper)
    }
}

/// PyTorch's `clip_grad_norm_` factor: `min(1, max_norm / (norm + 1e-6))`.
pub fn clip_factor(grad_norm: f64, max_norm: f64) -> f64 {
    (max_norm / (grad_norm + 1e-6)).min(1.0)
}

impl AdamW {
    /// A fresh optimizer (no state, step 0).
    pub fn new(config: AdamWConfig) -> Self {
        Self { config, step: 0, moments: BTreeMap::new() }
    }

    /// The fixed hyper-parameters.
    pub fn config(&self) -> AdamWConfig {
        self.config
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The global L2 norm of the gradients that belong to `module`.
    pub fn grad_norm<M: Module>(module: &M, grads: &GradientsParams) -> f64 {
        let mut v = PathVisitor { path: Vec::new(), grads, sum_sq: 0.0 };
        module.visit(&mut v);
        v.sum_sq.sqrt()
    }

    /// One step with this step's `lr` and `weight_decay`; consumes the gradients.
    pub fn step<M: Module>(
        &mut self,
        params: StepParams,
        module: M,
        mut grads: GradientsParams,
    ) -> (M, StepReport) {
        // Clipping needs the norm before the update; without it the update's own pass over
        // the gradients reads it.
        let norm_first = self.config.clip_grad_norm.map(|max| {
            let norm = Self::grad_norm(&module, &grads);
            (norm, clip_factor(norm, max))
        });
        let clip_factor = norm_first.map_or(1.0, |(_, c)| c);
        self.step += 1;
        let mut mapper = StepMapper {
            path: Vec::new(),
            grads: &mut grads,
            moments: &mut self.moments,
            params,
            config: self.config,
            clip_factor,
            updated: 0,
            sum_sq: 0.0,
        };
        let module = module.map(&mut mapper);
        let updated = mapper.updated;
        let grad_norm = norm_first.map_or(mapper.sum_sq.sqrt(), |(norm, _)| norm);
        (module, StepReport { grad_norm, clip_factor, updated })
    }

    /// The state on the host, for a checkpoint.
    pub fn snapshot(&self) -> AdamWSnapshot {
        let host = |t: &Tensor<1>| -> Vec<f32> { t.clone().into_data().iter::<f32>().collect() };
        AdamWSnapshot {
            config: self.config,
            step: self.step,
            moments: self
                .moments
                .iter()
                .map(|(k, mo)| {
                    (
                        k.clone(),
                        MomentSnapshot {
                            shape: mo.shape.clone(),
                            step: mo.step,
                            m: host(&mo.m),
                            v: host(&mo.v),
                        },
                    )
                })
                .collect(),
        }
    }

    /// Restores a [`AdamW::snapshot`] onto `device`.
    ///
    /// Errors when a moment's length disagrees with its shape.
    pub fn from_snapshot(snapshot: &AdamWSnapshot, device: &Device) -> Result<Self, AdamWError> {
        let mut moments = BTreeMap::new();
        for (k, s) in &snapshot.moments {
            let numel: usize = s.shape.iter().product();
            if s.m.len() != numel || s.v.len() != numel || numel == 0 {
                return Err(AdamWError::Snapshot(format!(
                    "{k}: shape {:?} but m has {} and v {} values",
                    s.shape,
                    s.m.len(),
                    s.v.len()
                )));
            }
            moments.insert(
                k.clone(),
                Moments {
                    m: Tensor::<1>::from_floats(s.m.as_slice(), device),
                    v: Tensor::<1>::from_floats(s.v.as_slice(), device),
                    step: s.step,
                    shape: s.shape.clone(),
                },
            );
        }
        Ok(Self { config: snapshot.config, step: snapshot.step, moments })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};
    use burn::tensor::TensorData;

    fn device() -> Device {
        grouprec_device::flex().autodiff()
    }

    fn linear(device: &Device) -> Linear {
        let mut l = LinearConfig::new(2, 1).init(device);
        l.weight = Param::from_data(TensorData::new(vec![0.5f32, -0.25], [2, 1]), device);
        l.bias = Some(Param::from_data(TensorData::new(vec![0.1f32], [1]), device));
        l
    }

    fn host<const D: usize>(t: Tensor<D>) -> Vec<f64> {
        t.into_data().iter::<f32>().map(f64::from).collect()
    }

    /// Scalar PyTorch AdamW reference in f64.
    struct Ref {
        p: f64,
        m: f64,
        v: f64,
    }
    impl Ref {
        fn step(&mut self, g: f64, t: i32, lr: f64, wd: f64) {
            self.p *= 1.0 - lr * wd;
            self.m = 0.9 * self.m + 0.1 * g;
            self.v = 0.999 * self.v + 0.001 * g * g;
            let denom = self.v.sqrt() / (1.0 - 0.999f64.powi(t)).sqrt() + 1e-8;
            self.p -= lr / (1.0 - 0.9f64.powi(t)) * self.m / denom;
        }
    }

    /// loss = Σ y·c for fixed x and c; ∂/∂W = x cᵀ, ∂/∂b = c.
    fn grads_for(l: &Linear, x: [f32; 2], c: f32, device: &Device) -> GradientsParams {
        let xt = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [1, 2]), device);
        let loss = l.forward(xt).mul_scalar(c).sum();
        GradientsParams::from_grads(loss.backward(), l)
    }

    #[test]
    fn two_steps_match_hand_computed_adamw_with_changing_wd() {
        for (_, cpu) in grouprec_device::cpu_test_devices() {
            two_steps_on(&cpu.autodiff());
        }
    }

    /// The same check on wgpu (only with `--features wgpu` and a Vulkan driver).
    #[cfg(feature = "wgpu")]
    #[test]
    fn two_steps_on_wgpu() {
        if grouprec_device::skip_or_fail_wgpu("the wgpu AdamW check") {
            return;
        }
        let device = grouprec_device::device(grouprec_device::DeviceName::Wgpu).expect("wgpu");
        two_steps_on(&device.autodiff());
    }

    fn two_steps_on(device: &Device) {
        let device = device.clone();
        let mut l = linear(&device);
        let mut opt = AdamW::new(AdamWConfig::default());
        let mut refs = [
            Ref { p: 0.5, m: 0.0, v: 0.0 },
            Ref { p: -0.25, m: 0.0, v: 0.0 },
            Ref { p: 0.1, m: 0.0, v: 0.0 },
        ];
        let steps = [([1.0f32, 2.0], 1.0f32, 1e-1, 0.5), ([-3.0, 0.5], 2.0, 5e-2, 0.01)];
        for (t, (x, c, lr, wd)) in steps.into_iter().enumerate() {
            let grads = grads_for(&l, x, c, &device);
            let (nl, rep) = opt.step(StepParams { lr, weight_decay: wd }, l, grads);
            l = nl;
            assert_eq!(rep.updated, 2);
            let g = [f64::from(x[0] * c), f64::from(x[1] * c), f64::from(c)];
            for (r, gi) in refs.iter_mut().zip(g) {
                r.step(gi, t as i32 + 1, lr, wd);
            }
            let w = host(l.weight.val());
            let b = host(l.bias.as_ref().expect("bias").val());
            for (got, r) in w.iter().chain(b.iter()).zip(refs.iter()) {
                assert!((got - r.p).abs() < 1e-6, "step {t}: {got} vs {}", r.p);
            }
        }
        assert_eq!(opt.steps(), 2);
        // First step of Adam moves each parameter by ≈ lr·sign(g) plus decay (sanity).
        assert!(l.weight.val().is_require_grad());
    }

    /// `torch.optim.AdamW` (torch 2.15, CPU) on w = [0.5, −0.25], b = [0.1] with the gradients
    /// of [`grads_for`] and lr / weight decay rewritten in `param_groups` before each step.
    #[test]
    fn matches_torch_adamw_with_per_step_lr_and_wd() {
        let device = device();
        let mut l = linear(&device);
        let mut opt = AdamW::new(AdamWConfig::default());
        let steps = [
            ([1.0f32, 2.0], 1.0f32, 1e-1, 0.5),
            ([-3.0, 0.5], 2.0, 5e-2, 0.01),
            ([0.25, -1.0], -0.5, 1e-3, 0.2),
        ];
        let torch = [
            [0.375, -0.3374999761581421, -0.004999987781047821],
            [0.40600842237472534, -0.383940190076828, -0.05325658619403839],
            [0.40642255544662476, -0.3847061097621918, -0.053834542632102966],
        ];
        for ((x, c, lr, wd), expected) in steps.into_iter().zip(torch) {
            let grads = grads_for(&l, x, c, &device);
            l = opt.step(StepParams { lr, weight_decay: wd }, l, grads).0;
            let mut got = host(l.weight.val());
            got.extend(host(l.bias.as_ref().expect("bias").val()));
            for (g, e) in got.iter().zip(expected) {
                assert!((g - e).abs() <= 1e-7, "{got:?} vs torch {expected:?}");
            }
        }
    }

    #[test]
    fn snapshot_restore_continues_identically() {
        let device = device();
        let mut a = linear(&device);
        let mut opt_a = AdamW::new(AdamWConfig::default());
        let p = StepParams { lr: 1e-2, weight_decay: 0.1 };
        let g = grads_for(&a, [1.0, -1.0], 1.5, &device);
        a = opt_a.step(p, a, g).0;
        let snap: AdamWSnapshot =
            serde_json::from_str(&serde_json::to_string(&opt_a.snapshot()).expect("ser"))
                .expect("de");
        let mut opt_b = AdamW::from_snapshot(&snap, &device).expect("restore");
        let st = AdamWSnapshot::from_safetensors(&opt_a.snapshot().to_safetensors().expect("st"))
            .expect("read st");
        assert_eq!(st, opt_a.snapshot());
        assert_eq!(opt_b.snapshot(), opt_a.snapshot());
        let b = a.clone();
        let ga = grads_for(&a, [0.3, 2.0], -1.0, &device);
        let gb = grads_for(&b, [0.3, 2.0], -1.0, &device);
        let a = opt_a.step(p, a, ga).0;
        let b = opt_b.step(p, b, gb).0;
        assert_eq!(host(a.weight.val()), host(b.weight.val()));
        assert_eq!(opt_a.snapshot(), opt_b.snapshot());
        assert!(opt_a.snapshot().moments.contains_key("weight"));
    }

    #[test]
    fn clipping_scales_gradients_to_the_max_norm() {
        let device = device();
        let l = linear(&device);
        // grads: W = (3, 4)·1, b = 0 → c = 1, x = (3, 4): norm sqrt(9 + 16 + 1)
        let g = grads_for(&l, [3.0, 4.0], 1.0, &device);
        let norm = AdamW::grad_norm(&l, &g);
        assert!((norm - 26f64.sqrt()).abs() < 1e-5);
        let mut opt = AdamW::new(AdamWConfig { clip_grad_norm: Some(1.0), ..Default::default() });
        let (_, rep) = opt.step(StepParams { lr: 1e-3, weight_decay: 0.0 }, l, g);
        assert!((rep.clip_factor - 1.0 / (26f64.sqrt() + 1e-6)).abs() < 1e-9);
        // first moment = 0.1 · clipped grad
        let m = &opt.snapshot().moments["weight"].m;
        assert!((f64::from(m[0]) - 0.1 * 3.0 * rep.clip_factor).abs() < 1e-6);
        assert_eq!(clip_factor(0.5, 1.0), 1.0);
    }

    #[test]
    fn without_clipping_the_update_reports_the_same_norm() {
        // The norm then comes from the update's own pass over the gradients.
        let device = device();
        let l = linear(&device);
        let g = grads_for(&l, [3.0, 4.0], 1.0, &device);
        let norm = AdamW::grad_norm(&l, &g);
        let mut opt = AdamW::new(AdamWConfig::default());
        let (_, rep) = opt.step(StepParams { lr: 1e-3, weight_decay: 0.0 }, l, g);
        assert!((rep.grad_norm - norm).abs() < 1e-9 * norm, "{} vs {norm}", rep.grad_norm);
        assert!((rep.grad_norm - 26f64.sqrt()).abs() < 1e-5);
        assert_eq!((rep.clip_factor, rep.updated), (1.0, 2));
    }

    #[test]
    fn bias_correction_counts_steps_per_parameter() {
        // Step 1 updates only the bias; step 2 is the weight's first step (t = 1 for it).
        let device = device();
        let l = linear(&device);
        let mut opt = AdamW::new(AdamWConfig::default());
        let g = grads_for(&l, [1.0, 2.0], 1.0, &device);
        let mut only_bias = GradientsParams::new();
        let bias_id = l.bias.as_ref().expect("bias").id;
        only_bias.register::<1>(bias_id, g.get::<1>(bias_id).expect("bias grad"));
        let p = StepParams { lr: 0.1, weight_decay: 0.0 };
        let (l, rep) = opt.step(p, l, only_bias);
        assert_eq!(rep.updated, 1);
        let g = grads_for(&l, [1.0, 2.0], 1.0, &device);
        let (l, _) = opt.step(p, l, g);
        // Adam's first step moves by lr·g/(|g| + ε') ≈ lr.
        let w = host(l.weight.val());
        assert!((w[0] - (0.5 - 0.1)).abs() < 1e-5 && (w[1] - (-0.25 - 0.1)).abs() < 1e-5, "{w:?}");
        let snap = opt.snapshot();
        assert_eq!((snap.step, snap.moments["weight"].step, snap.moments["bias"].step), (2, 1, 2));
        let mut bad = snap.clone();
        bad.moments.get_mut("weight").expect("weight").m.pop();
        assert!(AdamW::from_snapshot(&bad, &device).is_err());
    }

    #[test]
    fn params_without_gradient_are_untouched() {
        let device = device();
        let l = linear(&device);
        let before = host(l.weight.val());
        let (l, rep) = AdamW::new(AdamWConfig::default()).step(
            StepParams { lr: 1.0, weight_decay: 1.0 },
            l,
            GradientsParams::new(),
        );
        assert_eq!(rep.updated, 0);
        assert_eq!(host(l.weight.val()), before);
    }
}
