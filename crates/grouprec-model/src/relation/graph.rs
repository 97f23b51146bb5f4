//! The graph modules `MS_HGNN_oridinary` (pairwise, G0) and `MS_HGNN_hyper` (top-K, G3/G5):
//! one module type, two incidence builders. Field names are the official
//! state-dict names (CamelCase ones renamed in `weights.rs`).

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::IndexingUpdateOp;
use burn::tensor::activation::{relu, sigmoid};

use super::gumbel::gumbel_softmax;
use crate::mlp::{Mlp, MlpConfig};

/// Internal edge width (`hdim_extend`).
const EDGE_DIM: usize = 64;
/// Hidden width of the 2-layer MLPs.
const MLP_HIDDEN: usize = 128;
/// Hidden width of the attention MLP.
const ATTENTION_HIDDEN: usize = 32;
/// `F.normalize`'s epsilon.
const NORMALIZE_EPS: f64 = 1e-12;

/// How a graph module builds its incidence matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Incidence {
    /// All `N²` ordered pairs `(i, j)`, self-pairs included, edge `e = i·N + j`.
    Pairwise,
    /// One hyperedge per node: the top-K of its affinity row over all N slots, then masked.
    TopK(usize),
}

/// `nmp_mlp_start` of the official code (`init_MLP`, `MLP_distribution`, `MLP_factor`).
#[derive(Module, Debug)]
pub struct NmpMlpStart {
    /// Official `init_MLP`: 64 → 128 → 64.
    pub init_mlp: Mlp,
    /// Official `MLP_distribution`: 64 → 128 → edge types.
    pub mlp_distribution: Mlp,
    /// Official `MLP_factor`: 64 → 128 → 1 (the collectiveness factor before the sigmoid).
    pub mlp_factor: Mlp,
}

/// `edge_aggregation_list[0]`: one MLP per edge type, plus an unused `mlp` that still has
/// parameters in every checkpoint.
#[derive(Module, Debug)]
pub struct EdgeAggregation {
    /// Type-specific message MLPs, 256 → 128 → 256 each.
    pub agg_mlp: Vec<Mlp>,
    /// Unused by the forward pass; kept so checkpoints round-trip.
    pub mlp: Mlp,
}

/// A graph module (pairwise or hyper).
#[derive(Module, Debug)]
pub struct GraphModule {
    /// `node2edge_start_mlp[0]`: 256 → 256 → 64.
    pub node2edge_start_mlp: Vec<Mlp>,
    /// `attention_mlp[0]`: 128 → 32 → 1.
    pub attention_mlp: Vec<Mlp>,
    /// Edge-type distribution and collectiveness factor.
    pub nmp_mlp_start: NmpMlpStart,
    /// Per-type edge-to-node messages.
    pub edge_aggregation_list: Vec<EdgeAggregation>,
    /// 512 → 128 → 256.
    pub nmp_mlp_end: Mlp,
    /// Hyper modules only, unused: Linear(2, 256).
    pub spatial_embedding: Option<Linear>,
    /// Hyper modules only, unused: Linear(256, 256).
    pub spatial_transform: Option<Linear>,
    /// Which incidence this module builds.
    #[module(skip)]
    pub incidence: Incidence,
}

impl GraphModule {
    /// Builds a module with `edge_types` edge types over `hidden`-d nodes.
    pub fn new(hidden: usize, edge_types: usize, incidence: Incidence, device: &Device) -> Self {
        let mlp = |dims: Vec<usize>| MlpConfig::new(dims).init(device);
        let hyper = matches!(incidence, Incidence::TopK(_));
        Self {
            node2edge_start_mlp: vec![mlp(vec![hidden, hidden, EDGE_DIM])],
            attention_mlp: vec![mlp(vec![2 * EDGE_DIM, ATTENTION_HIDDEN, 1])],
            nmp_mlp_start: NmpMlpStart {
                init_mlp: mlp(vec![EDGE_DIM, MLP_HIDDEN, EDGE_DIM]),
                mlp_distribution: mlp(vec![EDGE_DIM, MLP_HIDDEN, edge_types]),
                mlp_factor: mlp(vec![EDGE_DIM, MLP_HIDDEN, 1]),
            },
            edge_aggregation_list: vec![EdgeAggregation {
                agg_mlp: (0..edge_types).map(|_| mlp(vec![hidden, MLP_HIDDEN, hidden])).collect(),
                mlp: mlp(vec![hidden, MLP_HIDDEN, hidden]),
            }],
            nmp_mlp_end: mlp(vec![2 * hidden, MLP_HIDDEN, hidden]),
            spatial_embedding: hyper.then(|| LinearConfig::new(2, hidden).init(device)),
            spatial_transform: hyper.then(|| LinearConfig::new(hidden, hidden).init(device)),
            incidence,
        }
    }

    /// Number of edge types.
    pub fn edge_types(&self) -> usize {
        self.edge_aggregation_list.first().map_or(0, |a| a.agg_mlp.len())
    }

    /// Number of edges for `n` slots.
    pub fn num_edges(&self, n: usize) -> usize {
        match self.incidence {
            Incidence::Pairwise => n * n,
            Incidence::TopK(_) => n,
        }
    }

    /// Builds this module's incidence matrix.
    ///
    /// # Shapes
    /// - `v`: `[B, N, D]` masked node features; `valid`: host mask, row-major `(B, N)`
    /// - returns `[B, E, N]`
    pub fn incidence_matrix(&self, v: &Tensor<3>, valid: &[f32]) -> Tensor<3> {
        let [b, n, _] = v.dims();
        let device = v.device();
        match self.incidence {
            Incidence::Pairwise => pairwise_incidence(valid, b, n, &device),
            Incidence::TopK(k) => topk_incidence(v.clone(), pair_mask(valid, b, n, &device), k),
        }
    }

    /// One node → edge → node pass (the official `forward`).
    ///
    /// # Shapes
    /// - `h`: `[B, N, D]`, `incidence`: `[B, E, N]`, `noise`: `[B, E, T]`
    /// - returns `[B, N, D]`
    pub fn forward(
        &self,
        h: Tensor<3>,
        incidence: Tensor<3>,
        noise: Option<Tensor<3>>,
        tau: f64,
    ) -> Tensor<3> {
        let [b, n, _] = h.dims();
        let [_, e, _] = incidence.dims();
        let mut x = h.clone();
        for m in &self.node2edge_start_mlp {
            x = m.forward(x);
        }
        let [_, _, c] = x.dims();
        // Sum of member features per edge.
        let s = incidence.clone().matmul(x.clone()); // [B, E, c]
        // Raw attention logit of every (edge, node) pair from [x_node, s_edge].
        let pairs = Tensor::cat(
            vec![
                x.clone().unsqueeze_dim::<4>(1).expand([b, e, n, c]),
                s.unsqueeze_dim::<4>(2).expand([b, e, n, c]),
            ],
            3,
        );
        let mut a = pairs;
        for m in &self.attention_mlp {
            a = m.forward(a);
        }
        let lambda = a.reshape([b, e, n]) * incidence.clone();
        let u = lambda.matmul(x); // [B, E, c]
        let z = self.nmp_mlp_start.init_mlp.forward(u);
        let dist =
            gumbel_softmax(self.nmp_mlp_start.mlp_distribution.forward(z.clone()), noise, tau);
        let factor = sigmoid(self.nmp_mlp_start.mlp_factor.forward(z)); // [B, E, 1]
        let edge = dist * factor; // [B, E, T]
        // Messages use the unweighted sum of the raw node features, not x.
        let members = incidence.clone().matmul(h.clone()); // [B, E, D]
        let mut message: Option<Tensor<3>> = None;
        if let Some(agg) = self.edge_aggregation_list.first() {
            for (t, mlp) in agg.agg_mlp.iter().enumerate() {
                let term = edge.clone().narrow(2, t, 1) * mlp.forward(members.clone());
                message = Some(match message {
                    Some(m) => m + term,
                    None => term,
                });
            }
        }
        let message = message.unwrap_or_else(|| members.zeros_like());
        let node_in = Tensor::cat(vec![incidence.swap_dims(1, 2).matmul(message), h], 2);
        // The official code divides by the padded slot count N, the h half included.
        self.nmp_mlp_end.forward(node_in / n as f64)
    }
}

impl GraphModule {
    /// The same node → edge → node pass on explicit edge lists over a flat node list (the
    /// whole-crowd mode, [`super::sparse`]): each edge's members and weights are gathered
    /// instead of multiplying by a dense incidence, and each node sums the messages of the
    /// edges listed for it. With the edges of a padded sample and `divisor = N`, this is
    /// [`Self::forward`] on that sample.
    ///
    /// # Shapes
    /// - `h`: `[P, D]` node features; `noise`: `[E, T]`
    /// - returns `[P, D]`
    pub fn forward_edges(
        &self,
        h: Tensor<2>,
        edges: &super::sparse::EdgeTensors,
        noise: Option<Tensor<2>>,
        tau: f64,
        divisor: usize,
    ) -> Tensor<2> {
        let (e, m) = (edges.edges, edges.width);
        let mut x = h.clone();
        for mlp in &self.node2edge_start_mlp {
            x = mlp.forward(x);
        }
        let [_, c] = x.dims();
        let w = edges.weights.clone(); // [E, M, 1]
        let xm = x.select(0, edges.members.clone()).reshape([e, m, c]);
        let s = (xm.clone() * w.clone()).sum_dim(1); // [E, 1, c]
        let pairs = Tensor::cat(vec![xm.clone(), s.expand([e, m, c])], 2);
        let mut a = pairs;
        for mlp in &self.attention_mlp {
            a = mlp.forward(a);
        }
        let u = (a * w.clone() * xm).sum_dim(1).reshape([e, c]);
        let z = self.nmp_mlp_start.init_mlp.forward(u);
        let logits = self.nmp_mlp_start.mlp_distribution.forward(z.clone());
        let types = logits.dims()[1];
        let dist = gumbel_softmax(
            logits.reshape([1, e, types]),
            noise.map(|g| g.reshape([1, e, types])),
            tau,
        )
        .reshape([e, types]);
        let factor = sigmoid(self.nmp_mlp_start.mlp_factor.forward(z)); // [E, 1]
        let edge = dist * factor; // [E, T]
        let node = match self.aggregate_factored(&h, edges, edge.clone()) {
            Some(node) => node,
            None => self.aggregate_per_edge(&h, edges, edge, w),
        };
        self.nmp_mlp_end.forward(Tensor::cat(vec![node, h], 1) / divisor as f64)
    }
}

impl GraphModule {
    /// `Σ_e coef·message_e` per node, each message `Σ_t edge_t · mlp_t(Σ_m w_m h_m)` computed
    /// per edge.
    ///
    /// # Shapes
    /// - `h`: `[P, D]`; `edge`: `[E, T]`; `w`: `[E, M, 1]`; returns `[P, D]`
    pub(crate) fn aggregate_per_edge(
        &self,
        h: &Tensor<2>,
        edges: &super::sparse::EdgeTensors,
        edge: Tensor<2>,
        w: Tensor<3>,
    ) -> Tensor<2> {
        let [p, d] = h.dims();
        let (e, m) = (edges.edges, edges.width);
        let members = (h.clone().select(0, edges.members.clone()).reshape([e, m, d]) * w)
            .sum_dim(1)
            .reshape([e, d]);
        let mut message: Option<Tensor<2>> = None;
        if let Some(agg) = self.edge_aggregation_list.first() {
            for (t, mlp) in agg.agg_mlp.iter().enumerate() {
                let term = edge.clone().narrow(1, t, 1) * mlp.forward(members.clone());
                message = Some(match message {
                    Some(m) => m + term,
                    None => term,
                });
            }
        }
        let message = message.unwrap_or_else(|| members.zeros_like());
        let received = message.select(0, edges.edge.clone()) * edges.coefficient.clone();
        Tensor::<2>::zeros([p, d], &h.device()).select_assign(
            0,
            edges.receiver.clone(),
            received,
            IndexingUpdateOp::Add,
        )
    }

    /// The same sum with each type's two-layer MLP split around it: the first layer is linear
    /// in the members, so it runs once per node and is summed per edge; the second is linear
    /// in the messages, so it runs once per node after the edge-to-node sum. Exact up to
    /// rounding, and it moves the `E × T` MLP evaluations (most of the work: every person
    /// has ~10–25 edges) to `P × T`. `None` for MLPs of other depths.
    ///
    /// # Shapes
    /// - `h`: `[P, D]`; `edge`: `[E, T]`; returns `[P, D]`
    pub(crate) fn aggregate_factored(
        &self,
        h: &Tensor<2>,
        edges: &super::sparse::EdgeTensors,
        edge: Tensor<2>,
    ) -> Option<Tensor<2>> {
        let agg = self.edge_aggregation_list.first()?;
        if agg.agg_mlp.is_empty() || agg.agg_mlp.iter().any(|m| m.layers.len() != 2) {
            return None;
        }
        let [p, _] = h.dims();
        let e = edges.edges;
        let device = h.device();
        let types = agg.agg_mlp.len();
        let first: Vec<&Linear> = agg.agg_mlp.iter().map(|m| &m.layers[0]).collect();
        let second: Vec<&Linear> = agg.agg_mlp.iter().map(|m| &m.layers[1]).collect();
        let hidden = first[0].weight.dims()[1];
        let bias = |l: &Linear, width: usize| {
            l.bias.as_ref().map_or_else(|| Tensor::zeros([width], &device), |b| b.val())
        };
        // Layer 1 of every type at once: [P, T·H], summed over each edge's members.
        let w1 = Tensor::cat(first.iter().map(|l| l.weight.val()).collect(), 1);
        let b1 = Tensor::cat(first.iter().map(|l| bias(l, hidden)).collect(), 0);
        let projected = h.clone().matmul(w1);
        let mut z = b1.reshape([1, types * hidden]).expand([e, types * hidden]);
        for (idx, weight) in edges.slot_members.iter().zip(&edges.slot_weights) {
            z = z + projected.clone().select(0, idx.clone()) * weight.clone();
        }
        let scaled = (relu(z).reshape([e, types, hidden]) * edge.clone().reshape([e, types, 1]))
            .reshape([e, types * hidden]);
        let to_nodes = |t: Tensor<2>| {
            let [_, width] = t.dims();
            let received = t.select(0, edges.edge.clone()) * edges.coefficient.clone();
            Tensor::<2>::zeros([p, width], &device).select_assign(
                0,
                edges.receiver.clone(),
                received,
                IndexingUpdateOp::Add,
            )
        };
        // Layer 2 after the sum: Σ_t W2_t (Σ_e c·edge_t·relu_t) + Σ_t b2_t (Σ_e c·edge_t).
        let w2 = Tensor::cat(second.iter().map(|l| l.weight.val()).collect(), 0);
        let d = second[0].weight.dims()[1];
        let b2 = Tensor::stack(second.iter().map(|l| bias(l, d)).collect(), 0); // [T, D]
        Some(to_nodes(scaled).matmul(w2) + to_nodes(edge).matmul(b2))
    }
}

/// The pair mask `M[b, i, k] = v_i·v_k`.
///
/// # Shapes
/// - returns `[B, N, N]`
pub fn pair_mask(valid: &[f32], b: usize, n: usize, device: &Device) -> Tensor<3> {
    let mut m = vec![0.0f32; b * n * n];
    for s in 0..b {
        for i in 0..n {
            for k in 0..n {
                m[(s * n + i) * n + k] = valid[s * n + i] * valid[s * n + k];
            }
        }
    }
    Tensor::<1>::from_floats(m.as_slice(), device).reshape([b, n, n])
}

/// Incidence of the pairwise module, with the official weighting: edge `e = i·N + j` has
/// receiver j and sender i; both one-hot rows are multiplied by `M[j, :]`, so
/// `H[e, j] += v_j·v_j` and `H[e, i] += v_i·v_j` (`2·v_i` on self-pairs). An edge with valid
/// receiver and padding sender therefore holds only j: the padding count changes outputs.
///
/// # Shapes
/// - returns `[B, N², N]`
pub fn pairwise_incidence(valid: &[f32], b: usize, n: usize, device: &Device) -> Tensor<3> {
    let mut h = vec![0.0f32; b * n * n * n];
    for s in 0..b {
        let v = &valid[s * n..(s + 1) * n];
        for i in 0..n {
            for j in 0..n {
                let row = (s * n * n + i * n + j) * n;
                h[row + j] += v[j] * v[j];
                h[row + i] += v[j] * v[i];
            }
        }
    }
    Tensor::<1>::from_floats(h.as_slice(), device).reshape([b, n * n, n])
}

/// Incidence of a hyper module: row i selects the top-K of the cosine affinity row i over
/// **all** N slots (padding has affinity 0, so it can beat negatively correlated valid
/// nodes), then the pair mask removes padding.
///
/// # Shapes
/// - `v`: `[B, N, D]` masked features; `mask`: `[B, N, N]`
/// - returns `[B, N, N]`
pub fn topk_incidence(v: Tensor<3>, mask: Tensor<3>, k: usize) -> Tensor<3> {
    let [b, n, _] = v.dims();
    let unit = v.clone() / v.square().sum_dim(2).sqrt().clamp_min(NORMALIZE_EPS);
    let affinity = unit.clone().matmul(unit.swap_dims(1, 2)); // [B, N, N]
    let (_, idx) = affinity.clone().topk_with_indices(k, 2); // [B, N, K]
    let ones = Tensor::<3>::ones([b, n, k], &affinity.device());
    affinity.zeros_like().scatter(2, idx, ones, IndexingUpdateOp::Assign) * mask
}
