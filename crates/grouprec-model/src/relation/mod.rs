//! Relational reasoning: the official `PastEncoder` and its graph modules.

pub mod graph;
pub mod gumbel;
pub mod sparse;

use burn::prelude::*;

use crate::config::ConfigError;
use crate::config::{HYPER_EDGE_TYPES, PAIRWISE_EDGE_TYPES, RELATION_SLOTS, RelationHeadConfig};
use burn::tensor::IndexingUpdateOp;
use graph::{GraphModule, Incidence};
use gumbel::GumbelNoise;
use sparse::{Crowd, EdgeTensors};

/// The official `PastEncoder`: masked node features, then the pairwise and hyper modules run
/// in parallel on the same `V`, concatenated with `V`.
#[derive(Module, Debug)]
pub struct PastEncoder {
    /// Official `interaction` (`MS_HGNN_oridinary`, G0); absent in the Individual and
    /// hyper-only ablations.
    pub interaction: Option<GraphModule>,
    /// Official `interaction_hyper`, `interaction_hyper2`, … (`MS_HGNN_hyper`), in call order.
    pub interaction_hyper: Vec<GraphModule>,
    /// Node width.
    #[module(skip)]
    pub hidden_dim: usize,
    /// Gumbel temperature.
    #[module(skip)]
    pub tau: f64,
}

/// What [`PastEncoder::forward`] returns.
#[derive(Debug, Clone)]
pub struct PastEncoderOutput {
    /// Relation feature `[V, G0, G3, G5]`, `[B·N, 1024]`.
    pub relation: Tensor<2>,
    /// Pairwise module output, `[B, N, 256]`.
    pub interaction: Option<Tensor<3>>,
    /// Hyper module outputs in call order, `[B, N, 256]` each.
    pub interaction_hyper: Vec<Tensor<3>>,
}

impl PastEncoder {
    /// Builds the encoder for `config`.
    pub fn new(config: &RelationHeadConfig, device: &Device) -> Self {
        let h = config.hidden_dim;
        Self {
            interaction: config
                .has_pairwise()
                .then(|| GraphModule::new(h, PAIRWISE_EDGE_TYPES, Incidence::Pairwise, device)),
            interaction_hyper: config
                .active_scales()
                .iter()
                .map(|&k| GraphModule::new(h, HYPER_EDGE_TYPES, Incidence::TopK(k), device))
                .collect(),
            hidden_dim: h,
            tau: config.tau,
        }
    }

    /// All graph modules in call order (pairwise first).
    pub fn modules(&self) -> impl Iterator<Item = &GraphModule> {
        self.interaction.iter().chain(self.interaction_hyper.iter())
    }

    /// Runs the relational reasoning.
    ///
    /// # Shapes
    /// - `v`: `[B·N, D]` projected features; `valid`: host mask, row-major `(B, N)`
    /// - returns a relation feature of `[B·N, 4·D]`
    pub fn forward(
        &self,
        v: Tensor<2>,
        valid: &[f32],
        [b, n]: [usize; 2],
        noise: &mut GumbelNoise<'_>,
    ) -> Result<PastEncoderOutput, ConfigError> {
        let device = v.device();
        let d = self.hidden_dim;
        for m in self.modules() {
            if let Incidence::TopK(k) = m.incidence {
                if k == 0 {
                    return Err(ConfigError::ZeroScale);
                }
                if k > n {
                    return Err(ConfigError::ScaleTooLarge { k, slots: n });
                }
            }
        }
        let count = self.modules().count();
        if let GumbelNoise::Injected(list) = noise
            && list.len() != count
        {
            return Err(ConfigError::Noise(format!(
                "{} noise tensors given for {count} graph modules",
                list.len()
            )));
        }
        let mask = Tensor::<1>::from_floats(valid, &device).reshape([b * n, 1]);
        // Padding rows become exact zeros.
        let nodes = (v * mask).reshape([b, n, d]);
        let mut outputs = Vec::new();
        for (index, m) in self.modules().enumerate() {
            let shape = [b, m.num_edges(n), m.edge_types()];
            let g = noise.next(index, shape, &device)?;
            let incidence = m.incidence_matrix(&nodes, valid);
            outputs.push(m.forward(nodes.clone(), incidence, g, self.tau));
        }
        let relation =
            Tensor::cat(relation_blocks(&nodes, &outputs), 2).reshape([b * n, RELATION_SLOTS * d]);
        let interaction = self.interaction.as_ref().and_then(|_| outputs.first().cloned());
        let skip = usize::from(self.interaction.is_some());
        Ok(PastEncoderOutput {
            relation,
            interaction,
            interaction_hyper: outputs.into_iter().skip(skip).collect(),
        })
    }
}

impl PastEncoder {
    /// The whole-crowd relational reasoning ([`crate::RelationMode::Neighbourhoods`]): each
    /// person over its neighbourhood of `k` slots, on edge lists ([`sparse`]). For images
    /// with at most `k` people this is [`Self::forward`] on the image padded to `k` slots.
    ///
    /// Recorded noise ([`GumbelNoise::Injected`]) has the official shapes over `k` slots and
    /// needs every image to have at most `k` people; sampled noise draws one sample per edge.
    ///
    /// # Shapes
    /// - `v`: `[B·N, D]` projected features; `crowd`: the valid people of the `(B, N)` input
    /// - returns a relation feature of `[B·N, 4·D]`, zero on padding rows
    pub fn forward_neighbourhoods(
        &self,
        v: Tensor<2>,
        crowd: &Crowd,
        k: usize,
        noise: &mut GumbelNoise<'_>,
    ) -> Result<PastEncoderOutput, ConfigError> {
        let device = v.device();
        let d = self.hidden_dim;
        let (b, n) = (crowd.images, crowd.slots);
        for m in self.modules() {
            if let Incidence::TopK(top) = m.incidence {
                if top == 0 {
                    return Err(ConfigError::ZeroScale);
                }
                if top > k {
                    return Err(ConfigError::ScaleTooLarge { k: top, slots: k });
                }
            }
        }
        let count = self.modules().count();
        if let GumbelNoise::Injected(list) = noise
            && list.len() != count
        {
            return Err(ConfigError::Noise(format!(
                "{} noise tensors given for {count} graph modules",
                list.len()
            )));
        }
        let scatter = |t: Tensor<2>, rows: &Tensor<1, Int>| {
            let [_, w] = t.dims();
            Tensor::<2>::zeros([b * n, w], &device).select_assign(
                0,
                rows.clone(),
                t,
                IndexingUpdateOp::Add,
            )
        };
        if crowd.people.is_empty() {
            let zeros = |w: usize| Tensor::<2>::zeros([b * n, w], &device);
            return Ok(PastEncoderOutput {
                relation: zeros(RELATION_SLOTS * d),
                interaction: self.interaction.as_ref().map(|_| zeros(d).reshape([b, n, d])),
                interaction_hyper: self
                    .interaction_hyper
                    .iter()
                    .map(|_| zeros(d).reshape([b, n, d]))
                    .collect(),
            });
        }
        let rows: Vec<i32> = crowd.people.iter().map(|p| p.row as i32).collect();
        let rows = Tensor::<1, Int>::from_ints(rows.as_slice(), &device);
        let h = v.select(0, rows.clone()); // [P, D]
        let graphs = sparse::neighbourhoods(crowd, k)?;
        let noisy = !matches!(noise, GumbelNoise::Off);
        let affinity = if self.interaction_hyper.is_empty() {
            Vec::new()
        } else {
            sparse::affinities(&h, &graphs)
        };
        let mut outputs = Vec::new();
        for (index, m) in self.modules().enumerate() {
            let list = match m.incidence {
                Incidence::Pairwise => sparse::pairwise_edges(&graphs, noisy),
                Incidence::TopK(top) => sparse::topk_edges(&graphs, &affinity, top, noisy),
            };
            let Some(edges) = EdgeTensors::new(&list, &device) else {
                return Err(ConfigError::Input("a graph module found no edge".into()));
            };
            let g = match noise {
                GumbelNoise::Injected(_) => {
                    let shape = sparse::official_noise_shape(m.incidence, b, k);
                    match noise.next(index, shape, &device)? {
                        Some(t) => Some(sparse::map_official_noise(t, &list)?),
                        None => None,
                    }
                }
                _ => {
                    let t = m.edge_types();
                    noise
                        .next(index, [1, edges.edges, t], &device)?
                        .map(|g| g.reshape([edges.edges, t]))
                }
            };
            outputs.push(m.forward_edges(h.clone(), &edges, g, self.tau, k));
        }
        let relation = scatter(Tensor::cat(relation_blocks(&h, &outputs), 1), &rows);
        let mut graph_outputs = outputs.into_iter().map(|o| scatter(o, &rows).reshape([b, n, d]));
        let interaction = match self.interaction {
            Some(_) => graph_outputs.next(),
            None => None,
        };
        Ok(PastEncoderOutput { relation, interaction, interaction_hyper: graph_outputs.collect() })
    }
}

/// The relation feature's four fixed blocks `[V, G0, G_K1, G_K2]` from the nodes and the graph
/// modules' outputs (dense `[B, N, d]` or sparse `[rows, d]` alike): missing blocks are zero,
/// extra hyper blocks are added onto the last block, so the head input stays 2051 wide, as
/// the parameter counts need. Concatenated along the feature axis by the caller.
fn relation_blocks<const D: usize>(nodes: &Tensor<D>, outputs: &[Tensor<D>]) -> Vec<Tensor<D>> {
    let mut blocks = vec![nodes.clone()];
    for o in outputs {
        if blocks.len() < RELATION_SLOTS {
            blocks.push(o.clone());
        } else if let Some(last) = blocks.pop() {
            blocks.push(last + o.clone());
        }
    }
    while blocks.len() < RELATION_SLOTS {
        blocks.push(nodes.zeros_like());
    }
    blocks
}

/// The official attribute name of the `i`-th hyper module: `interaction_hyper`,
/// `interaction_hyper2`, `interaction_hyper3`, … (the key prefix of its weights).
pub fn hyper_module_name(i: usize) -> String {
    if i == 0 { "interaction_hyper".to_owned() } else { format!("interaction_hyper{}", i + 1) }
}
