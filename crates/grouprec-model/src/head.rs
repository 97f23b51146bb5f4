//! The official `relation_head` module: projections, `PastEncoder`, and the three heads.

use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use grouprec_geometry::bbox_info;

use crate::ConfigError;
use crate::config::{NUM_BETAS, NUM_JOINTS, RelationHeadConfig};
use crate::input::{RelationHeadInput, gather_rows};
use crate::output::{RelationHeadOutput, RelationHeadTrace};
use crate::relation::PastEncoder;
use crate::relation::gumbel::GumbelNoise;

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

/// The relation head (spec §4): `[q, b] → v`, `q → p`, relational reasoning on v, then
/// `head`, `shape_head`, `cam_head` on `[p, relation, b]` of the valid people.
#[derive(Module, Debug)]
pub struct RelationHead {
    /// `project`: LN(2051) → Linear(2051, 256).
    pub project: NormLinear,
    /// `project1`: LN(2048) → Linear(2048, 1024).
    pub project1: NormLinear,
    /// `past_encoder`.
    pub past_encoder: PastEncoder,
    /// `head`: LN(2051) → Linear(2051, 144).
    pub head: NormLinear,
    /// `shape_head`: LN(2051) → Linear(2051, 10).
    pub shape_head: NormLinear,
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
            head: NormLinear::new(x_c, NUM_JOINTS * 6, eps, device),
            shape_head: NormLinear::new(x_c, NUM_BETAS, eps, device),
            cam_head: NormLinear::new(x_c, 3, eps, device),
            config: config.clone(),
        }
    }

    /// Runs the head.
    ///
    /// `trace = true` also returns the named intermediates. Errors when a top-K exceeds the
    /// slot count N of this input, or when injected noise does not fit.
    ///
    /// # Shapes
    /// - `input`: see [`RelationHeadInput`] (`B`, `N` any)
    /// - returns `n = Σ valid` rows, row-major over `(B, N)`
    pub fn forward(
        &self,
        input: &RelationHeadInput,
        mut noise: GumbelNoise<'_>,
        trace: bool,
    ) -> Result<RelationHeadOutput, ConfigError> {
        input.check()?;
        let [b, n] = input.batch_slots();
        self.config.check_slots(n)?;
        let valid = input.valid_host();
        let rows = crate::input::valid_rows(&valid);
        let q = input.features.clone().reshape([b * n, self.config.feature_dim]);
        let bbox = bbox_info(&input.camera(), self.config.bbox_info); // [B·N, 3]
        let v = self.project.forward(Tensor::cat(vec![q.clone(), bbox.clone()], 1));
        let p = self.project1.forward(q);
        let enc = self.past_encoder.forward(v.clone(), &valid, [b, n], &mut noise)?;
        let x_c = Tensor::cat(
            vec![
                gather_rows(p.clone(), &rows),
                gather_rows(enc.relation.clone(), &rows),
                gather_rows(bbox, &rows),
            ],
            1,
        );
        // Zero-row matmuls panic on some backends: with nobody valid, return empty outputs.
        let run = |head: &NormLinear, x: Tensor<2>| {
            if rows.is_empty() {
                let [_, d_out] = head.fc.weight.dims();
                Tensor::zeros([0, d_out], &x.device())
            } else {
                head.forward(x)
            }
        };
        let pose6d = run(&self.head, x_c.clone());
        let betas = run(&self.shape_head, x_c.clone());
        let cam = run(&self.cam_head, x_c);
        let trace = trace.then(|| RelationHeadTrace {
            project: v,
            project1: p,
            past_encoder: enc.relation,
            interaction: enc.interaction,
            interaction_hyper: enc.interaction_hyper,
        });
        Ok(RelationHeadOutput { pose6d, betas, cam, rows, trace })
    }

    /// [`Self::forward`] followed by [`crate::decode::decode`] with this head's 6D convention.
    pub fn predict(
        &self,
        input: &RelationHeadInput,
        noise: GumbelNoise<'_>,
        smpl: &grouprec_smpl::Smpl,
    ) -> Result<crate::Prediction, ConfigError> {
        let raw = self.forward(input, noise, false)?;
        crate::decode::decode(&raw, input, smpl, self.config.rot6d)
    }
}
