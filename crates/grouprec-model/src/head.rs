//! The official `relation_head` module: projections, `PastEncoder`, and the three heads.

use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use grouprec_geometry::bbox_info;

use crate::config::ConfigError;
use crate::config::{HeadKind, NUM_BETAS, RelationHeadConfig, RelationMode};
use crate::input::{RelationHeadInput, gather_rows};
use crate::output::{JointHeadOutput, RelationHeadOutput, RelationHeadTrace};
use crate::relation::PastEncoder;
use crate::relation::gumbel::GumbelNoise;
use crate::relation::sparse::Crowd;

/// PyTorch `nn.Sequential(LayerNorm, Linear)` (keys `.0.` / `.1.`, renamed in `weights.rs`).
#[derive(Module, Debug)]
pub struct NormLinear {
    /// `.0`: LayerNorm, eps 1e-5, elementwise affine.
    pub norm: LayerNorm,
    /// `.1`: Linear.
    pub fc: Linear,
}

impl NormLinear {
    /// `LayerNorm(d_in) → Linear(d_in, d_out)`.
    pub fn new(d_in: usize, d_out: usize, eps: f64, device: &Device) -> Self {
        Self {
            norm: LayerNormConfig::new(d_in).with_epsilon(eps).init(device),
            fc: LinearConfig::new(d_in, d_out).init(device),
        }
    }

    /// # Shapes
    /// - `x`: `[n, d_in]` → `[n, d_out]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.fc.forward(self.norm.forward(x))
    }
}

/// The relation head: `[q, b] → v`, `q → p`, relational reasoning on v, then
/// `head`, `shape_head` (SMPL kind only), `cam_head` on `[p, relation, b]` of the valid people.
#[derive(Module, Debug)]
pub struct RelationHead {
    /// `project`: LN(2051) → Linear(2051, 256).
    pub project: NormLinear,
    /// `project1`: LN(2048) → Linear(2048, 1024).
    pub project1: NormLinear,
    /// `past_encoder`.
    pub past_encoder: PastEncoder,
    /// `head`: LN(2051) → Linear(2051, 144) (SMPL kind) or Linear(2051, 42) (joint kind).
    pub head: NormLinear,
    /// `shape_head`: LN(2051) → Linear(2051, 10); `None` in `relation_joint` (official
    /// `shape_head = None`, so its checkpoint has no such keys).
    pub shape_head: Option<NormLinear>,
    /// `cam_head`: LN(2051) → Linear(2051, 3).
    pub cam_head: NormLinear,
    /// The configuration this head was built with.
    #[module(skip)]
    pub config: RelationHeadConfig,
}

impl RelationHead {
    /// Builds the head with random weights (burn's default initialisers).
    pub fn new(config: &RelationHeadConfig, device: &Device) -> Self {
        let eps = config.layer_norm_eps;
        let m = config.feature_dim;
        let x_c = config.head_input_dim();
        Self {
            project: NormLinear::new(m + 3, config.hidden_dim, eps, device),
            project1: NormLinear::new(m, config.appearance_dim, eps, device),
            past_encoder: PastEncoder::new(config, device),
            head: NormLinear::new(x_c, config.head_kind.head_dim(), eps, device),
            shape_head: config
                .head_kind
                .has_shape_head()
                .then(|| NormLinear::new(x_c, NUM_BETAS, eps, device)),
            cam_head: NormLinear::new(x_c, 3, eps, device),
            config: config.clone(),
        }
    }

    /// Runs an SMPL-kind head (`relation_head`, `relation`).
    ///
    /// `trace = true` also returns the named intermediates. Errors when a top-K exceeds the
    /// slot count N of this input, when injected noise does not fit, or when this is a
    /// joint-kind head (use [`Self::forward_joints`]).
    ///
    /// # Shapes
    /// - `input`: see [`RelationHeadInput`] (`B`, `N` any)
    /// - returns `n = Σ valid` rows, row-major over `(B, N)`
    pub fn forward(
        &self,
        input: &RelationHeadInput,
        noise: GumbelNoise<'_>,
        trace: bool,
    ) -> Result<RelationHeadOutput, ConfigError> {
        let shape_head = match (&self.shape_head, self.config.head_kind) {
            (Some(shape_head), HeadKind::Smpl) => shape_head,
            (_, found) => {
                return Err(ConfigError::WrongHeadKind { expected: HeadKind::Smpl, found });
            }
        };
        let shared = self.forward_shared(input, noise, trace)?;
        Ok(RelationHeadOutput {
            pose6d: shared.run(&self.head),
            betas: shared.run(shape_head),
            cam: shared.run(&self.cam_head),
            rows: shared.rows,
            trace: shared.trace,
        })
    }

    /// Runs a joint-kind head (`relation_joint`): `head` → 42 numbers (14 joints × 3) and
    /// `cam_head` → crop camera per valid person.
    ///
    /// Errors as [`Self::forward`], and when this is an SMPL-kind head.
    ///
    /// # Shapes
    /// - `input`: see [`RelationHeadInput`] (`B`, `N` any; features are the ResNet-50 output)
    /// - returns `n = Σ valid` rows, row-major over `(B, N)`
    pub fn forward_joints(
        &self,
        input: &RelationHeadInput,
        noise: GumbelNoise<'_>,
        trace: bool,
    ) -> Result<JointHeadOutput, ConfigError> {
        if self.config.head_kind != HeadKind::Joints {
            return Err(ConfigError::WrongHeadKind {
                expected: HeadKind::Joints,
                found: self.config.head_kind,
            });
        }
        let shared = self.forward_shared(input, noise, trace)?;
        Ok(JointHeadOutput {
            joints: shared.run(&self.head),
            cam: shared.run(&self.cam_head),
            rows: shared.rows,
            trace: shared.trace,
        })
    }

    /// Everything up to the heads: projections, relational reasoning, the gathered head input
    /// `x_c = [p, relation, b]` of the valid people.
    fn forward_shared(
        &self,
        input: &RelationHeadInput,
        mut noise: GumbelNoise<'_>,
        trace: bool,
    ) -> Result<SharedForward, ConfigError> {
        input.check()?;
        let [b, n] = input.batch_slots();
        let mode = self.config.relation;
        self.config.check_slots(match mode {
            RelationMode::Chunks => n,
            RelationMode::Neighbourhoods => self.config.slots,
        })?;
        let valid = input.valid_host();
        let rows = crate::input::valid_rows(&valid);
        let q = input.features.clone().reshape([b * n, self.config.feature_dim]);
        let bbox = bbox_info(&input.camera(), self.config.bbox_info); // [B·N, 3]
        let v = self.project.forward(Tensor::cat(vec![q.clone(), bbox.clone()], 1));
        let p = self.project1.forward(q);
        let enc = match mode {
            RelationMode::Chunks => {
                self.past_encoder.forward(v.clone(), &valid, [b, n], &mut noise)?
            }
            RelationMode::Neighbourhoods => {
                let host = |t: Tensor<2>| t.into_data().iter::<f32>().collect::<Vec<f32>>();
                let center = host(input.slots.center.clone().reshape([b * n, 2]));
                let scale = host(input.slots.scale.clone());
                let crowd = Crowd::new(&valid, &center, &scale, [b, n]);
                self.past_encoder.forward_neighbourhoods(
                    v.clone(),
                    &crowd,
                    self.config.slots,
                    &mut noise,
                )?
            }
        };
        let x_c = Tensor::cat(
            vec![
                gather_rows(p.clone(), &rows),
                gather_rows(enc.relation.clone(), &rows),
                gather_rows(bbox, &rows),
            ],
            1,
        );
        let trace = trace.then(|| RelationHeadTrace {
            project: v,
            project1: p,
            past_encoder: enc.relation,
            interaction: enc.interaction,
            interaction_hyper: enc.interaction_hyper,
        });
        Ok(SharedForward { x_c, rows, trace })
    }

    /// [`Self::forward`] followed by [`crate::decode::decode`] with this head's 6D convention.
    pub fn predict(
        &self,
        input: &RelationHeadInput,
        noise: GumbelNoise<'_>,
        smpl: &grouprec_smpl::Smpl,
    ) -> Result<crate::output::Prediction, ConfigError> {
        let raw = self.forward(input, noise, false)?;
        crate::decode::decode(&raw, input, smpl, self.config.rot6d)
    }

    /// [`Self::forward_joints`] followed by [`crate::decode::decode_joints`]: the whole
    /// `relation_joint` model after its backbone, on features `[B, N, 2048]`.
    pub fn predict_joints(
        &self,
        input: &RelationHeadInput,
        noise: GumbelNoise<'_>,
    ) -> Result<crate::output::JointPrediction, ConfigError> {
        let raw = self.forward_joints(input, noise, false)?;
        crate::decode::decode_joints(&raw, input)
    }
}

/// What [`RelationHead::forward_shared`] hands to the heads.
struct SharedForward {
    /// `[n, 2051]` head input of the valid people.
    x_c: Tensor<2>,
    /// Flat indices of the valid people.
    rows: Vec<usize>,
    /// Named intermediates, when asked for.
    trace: Option<RelationHeadTrace>,
}

impl SharedForward {
    /// One head on `x_c`. Zero-row matmuls panic on some backends, so with nobody valid the
    /// output is an empty `[0, d_out]`.
    fn run(&self, head: &NormLinear) -> Tensor<2> {
        if self.rows.is_empty() {
            let [_, d_out] = head.fc.weight.dims();
            Tensor::zeros([0, d_out], &self.x_c.device())
        } else {
            head.forward(self.x_c.clone())
        }
    }
}

impl RelationHeadConfig {
    /// Builds the head with PyTorch-default-like random weights.
    pub fn init(&self, device: &Device) -> RelationHead {
        RelationHead::new(self, device)
    }
}
