//! Whole-crowd relational reasoning ([`RelationMode::Neighbourhoods`]): every person reasons
//! over its own neighbourhood of `k` people, and the graph modules are evaluated only on the
//! edges that reach a person, as edge lists over the flat list of valid people.
//!
//! # Why this is the official computation, restricted
//!
//! In the dense modules an edge's message depends only on the features of its members (the
//! attention of non-members is multiplied by a zero incidence), and a node's output is
//! `nmp_mlp_end([Σ_e H[e, i]·message_e, h_i] / N)`. So person `c`'s output in a padded sample
//! needs only the edges with `H[e, c] ≠ 0`:
//!
//! - pairwise (`e = i·N + j`, receiver j, sender i): every edge with receiver `c` (senders
//!   over all slots: another person gives members `{c, i}`, `c` itself `{c: 2}` with
//!   coefficient 2, a padding slot `{c}`), and every edge with sender `c` and a real
//!   receiver (`{j, c}`); `2k − 1` edges at most instead of `k²`;
//! - top-K: the hyperedge of every person of the neighbourhood whose top-K (ranked over all
//!   `k` slots, padding included, then masked) contains `c`.
//!
//! A neighbourhood is padded to `k` slots exactly as the loader pads a chunk, and the sum is
//! divided by `k`, so a crowd of at most `k` people (one neighbourhood, every person a centre)
//! gives the official output: the union of the edges of all centres is every non-empty edge
//! of the padded sample, and each person receives its column of `H`. With Gumbel noise
//! injected, a person's slot is its input slot (when the input has `k` slots) and the noise of
//! official edge `(image, e)` is mapped onto the sparse edge it became.
//!
//! # Neighbour rule
//!
//! Person `c` (in an image with more than `k` people) takes itself and the `k − 1` people
//! nearest by [`box_distance`]: the distance between box centres in units of `c`'s box side,
//! plus `|ln(s_i / s_c)|` for the box sizes. People who interact stand close in 3D; at a
//! similar depth their image distance in body heights approximates that 3D distance, and a
//! different box size means a different depth (twice the distance, half the box: `ln 2 ≈ 0.7`
//! body heights). The rule needs only the detector's boxes (no features, so it cannot depend
//! on the network's state) and two groups far apart in the image never exchange messages.
//! Ties are broken by content (box centre, then size), never by input position, so permuting
//! the people permutes the outputs.
//!
//! Cost: `N²` scalar distances for choosing neighbours, `O(N·k)` edges, `O(N·k²·D)` for the
//! top-K affinities; no `N²×D` tensor.

use std::collections::HashMap;

use burn::prelude::*;

use crate::config::{ConfigError, HYPER_EDGE_TYPES, PAIRWISE_EDGE_TYPES};
use crate::relation::graph::Incidence;

/// `F.normalize`'s epsilon (as the dense top-K incidence).
const NORMALIZE_EPS: f64 = 1e-12;

/// One valid person of a batch, as the neighbour rule sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrowdPerson {
    /// Flat input row (into `B·N`).
    pub row: usize,
    /// Image (sample) index `b`.
    pub image: usize,
    /// Input slot within its image (`row − b·N`).
    pub slot: usize,
    /// Box centre in image pixels.
    pub center: [f32; 2],
    /// Box side in pixels (`200·scale`).
    pub side: f32,
}

/// The valid people of a `[B, N]` input, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Crowd {
    /// Images `B`.
    pub images: usize,
    /// Input slots `N` per image.
    pub slots: usize,
    /// Valid people, row-major over `(B, N)`.
    pub people: Vec<CrowdPerson>,
}

impl Crowd {
    /// The crowd of a host mask `(B, N)`, centres `(B, N, 2)` and scales `(B, N)`.
    pub fn new(valid: &[f32], center: &[f32], scale: &[f32], [b, n]: [usize; 2]) -> Self {
        let people = (0..b * n)
            .filter(|&r| valid[r] > 0.5)
            .map(|r| CrowdPerson {
                row: r,
                image: r / n,
                slot: r % n,
                center: [center[2 * r], center[2 * r + 1]],
                side: 200.0 * scale[r],
            })
            .collect();
        Self { images: b, slots: n, people }
    }

    /// Indices (into `people`) of each image's people, in input order.
    pub fn by_image(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.images];
        for (i, p) in self.people.iter().enumerate() {
            out[p.image].push(i);
        }
        out
    }
}

/// The neighbour distance from `c` to `i`: box-centre distance in units of `c`'s box side,
/// plus the log ratio of the box sides (see the module docs).
pub fn box_distance(c: &CrowdPerson, i: &CrowdPerson) -> f64 {
    measured(c, f64::from(c.side).ln(), i, f64::from(i.side).ln())
}

/// [`box_distance`] with the log box sides given (computed once per person).
fn measured(c: &CrowdPerson, ln_side_c: f64, i: &CrowdPerson, ln_side_i: f64) -> f64 {
    let dx = f64::from(i.center[0]) - f64::from(c.center[0]);
    let dy = f64::from(i.center[1]) - f64::from(c.center[1]);
    dx.hypot(dy) / f64::from(c.side) + (ln_side_i - ln_side_c).abs()
}

/// One graph of `k` slots.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Neighbourhood {
    /// Image the people belong to.
    pub image: usize,
    /// Slot → person (index into [`Crowd::people`]) or padding; slot numbers are the
    /// official ones when [`Self::official`] holds.
    pub slots: Vec<Option<usize>>,
    /// Slots whose person takes its output from this graph.
    pub centres: Vec<usize>,
    /// The slots are the official chunk layout (the image's whole crowd, each person at its
    /// input slot): recorded noise `(image, official edge)` applies.
    pub official: bool,
}

/// The graphs of a crowd: one per image with at most `k` people (every person a centre,
/// padded to `k`), else one per person (itself and its `k − 1` nearest, in input order).
///
/// Errors on a person whose box cannot be measured (side ≤ 0 or not finite, centre not
/// finite) in an image that needs the neighbour rule.
pub fn neighbourhoods(crowd: &Crowd, k: usize) -> Result<Vec<Neighbourhood>, ConfigError> {
    let mut out = Vec::new();
    let ln_side: Vec<f64> = crowd.people.iter().map(|p| f64::from(p.side).ln()).collect();
    for (image, members) in crowd.by_image().into_iter().enumerate() {
        if members.is_empty() {
            continue;
        }
        if members.len() <= k {
            out.push(padded_image(crowd, image, &members, k));
            continue;
        }
        for &i in &members {
            let p = &crowd.people[i];
            if !(p.side.is_finite() && p.side > 0.0 && p.center.iter().all(|v| v.is_finite())) {
                return Err(ConfigError::Input(format!(
                    "person at input row {}: box centre {:?}, side {} px cannot be measured for \
                     the neighbour rule",
                    p.row, p.center, p.side
                )));
            }
        }
        let mut ranked: Vec<(f64, usize)> = Vec::with_capacity(members.len());
        for &c in &members {
            let centre = &crowd.people[c];
            ranked.clear();
            ranked.extend(
                members
                    .iter()
                    .filter(|&&i| i != c)
                    .map(|&i| (measured(centre, ln_side[c], &crowd.people[i], ln_side[i]), i)),
            );
            let by_content = |a: &(f64, usize), b: &(f64, usize)| {
                let (pa, pb) = (&crowd.people[a.1], &crowd.people[b.1]);
                a.0.total_cmp(&b.0)
                    .then(pa.center[0].total_cmp(&pb.center[0]))
                    .then(pa.center[1].total_cmp(&pb.center[1]))
                    .then(pa.side.total_cmp(&pb.side))
                    .then(a.1.cmp(&b.1))
            };
            let mut chosen: Vec<usize> = if k >= 2 {
                ranked.select_nth_unstable_by(k - 2, by_content);
                ranked[..k - 1].iter().map(|&(_, i)| i).collect()
            } else {
                Vec::new()
            };
            chosen.push(c);
            chosen.sort_unstable();
            let centre_slot = chosen.iter().position(|&i| i == c).unwrap_or(0);
            out.push(Neighbourhood {
                image,
                slots: chosen.into_iter().map(Some).collect(),
                centres: vec![centre_slot],
                official: false,
            });
        }
    }
    Ok(out)
}

/// The whole crowd of an image with `≤ k` people, padded to `k` as the loader pads.
fn padded_image(crowd: &Crowd, image: usize, members: &[usize], k: usize) -> Neighbourhood {
    let mut slots = vec![None; k];
    // Each person at its input slot when the input has k slots (the official layout), else
    // at its rank; padding fills the rest.
    let at_input_slot = crowd.slots == k;
    for (rank, &i) in members.iter().enumerate() {
        let s = if at_input_slot { crowd.people[i].slot } else { rank };
        slots[s] = Some(i);
    }
    let centres = (0..k).filter(|&s| slots[s].is_some()).collect();
    Neighbourhood { image, slots, centres, official: at_input_slot }
}

/// What identifies an edge, so that an edge seen from several centres is computed once.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum EdgeKey {
    /// Without noise an edge is its members and weights.
    Content(Vec<(u32, u32)>),
    /// With noise each official edge has its own sample: `(image, official edge index)`.
    Official(usize, usize),
    /// With noise, an edge of a person-centred graph: sender and receiver, or the owner and
    /// the members of a hyperedge.
    People(u32, Vec<u32>),
}

/// The edges of one graph module over the flat person list, on the host.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EdgeList {
    /// Member slots per edge (`width`); unused ones point at person 0 with weight 0.
    pub width: usize,
    /// Person index of each member, `[E·width]`.
    pub members: Vec<u32>,
    /// Incidence weight of each member, `[E·width]`.
    pub weights: Vec<f32>,
    /// Official `(image, edge)` of each edge where one exists (for recorded noise).
    pub official: Vec<Option<(usize, usize)>>,
    /// `(person, edge, coefficient)`: the person receives `coefficient · message_edge`.
    pub receivers: Vec<(u32, u32, f32)>,
}

impl EdgeList {
    /// Number of edges.
    pub fn len(&self) -> usize {
        self.official.len()
    }

    /// Whether there is no edge.
    pub fn is_empty(&self) -> bool {
        self.official.is_empty()
    }
}

/// Accumulates edges, deduplicated by key, and the receivers' coefficients.
struct EdgeBuilder {
    list: EdgeList,
    index: HashMap<EdgeKey, u32>,
    receive: HashMap<(u32, u32), f32>,
    order: Vec<(u32, u32)>,
    noisy: bool,
}

impl EdgeBuilder {
    fn new(width: usize, noisy: bool) -> Self {
        Self {
            list: EdgeList { width, ..EdgeList::default() },
            index: HashMap::new(),
            receive: HashMap::new(),
            order: Vec::new(),
            noisy,
        }
    }

    /// Adds (or finds) an edge with `members` (person, weight) and gives `receiver` its
    /// coefficient. `official` and `people` identify the edge when noise is on.
    fn add(
        &mut self,
        members: &[(u32, f32)],
        official: Option<(usize, usize)>,
        people: (u32, Vec<u32>),
        receiver: u32,
        coefficient: f32,
    ) {
        let key = if !self.noisy {
            let mut content: Vec<(u32, u32)> =
                members.iter().map(|&(p, w)| (p, w.to_bits())).collect();
            content.sort_unstable();
            EdgeKey::Content(content)
        } else if let Some((image, e)) = official {
            EdgeKey::Official(image, e)
        } else {
            EdgeKey::People(people.0, people.1)
        };
        let next = self.list.official.len() as u32;
        let edge = *self.index.entry(key).or_insert(next);
        if edge == next {
            for slot in 0..self.list.width {
                let (p, w) = members.get(slot).copied().unwrap_or((0, 0.0));
                self.list.members.push(p);
                self.list.weights.push(w);
            }
            self.list.official.push(official);
        }
        let entry = self.receive.entry((receiver, edge)).or_insert_with(|| {
            self.order.push((receiver, edge));
            0.0
        });
        *entry += coefficient;
    }

    fn finish(mut self) -> EdgeList {
        self.list.receivers =
            self.order.iter().map(|&(p, e)| (p, e, self.receive[&(p, e)])).collect();
        self.list
    }
}

/// The pairwise edges reaching each centre (see the module docs for the weights).
pub fn pairwise_edges(graphs: &[Neighbourhood], noisy: bool) -> EdgeList {
    let mut b = EdgeBuilder::new(2, noisy);
    for g in graphs {
        let k = g.slots.len();
        let official = |i: usize, j: usize| g.official.then_some((g.image, i * k + j));
        for &sc in &g.centres {
            let Some(c) = g.slots[sc] else { continue };
            let c = c as u32;
            for (i, sender) in g.slots.iter().enumerate() {
                let (members, coefficient): (Vec<(u32, f32)>, f32) = match sender {
                    _ if i == sc => (vec![(c, 2.0)], 2.0),
                    Some(p) => (vec![(c, 1.0), (*p as u32, 1.0)], 1.0),
                    None => (vec![(c, 1.0)], 1.0),
                };
                let id = (sender.map_or(u32::MAX, |p| p as u32), vec![c]);
                b.add(&members, official(i, sc), id, c, coefficient);
            }
            for (j, receiver) in g.slots.iter().enumerate() {
                let Some(p) = receiver else { continue };
                if j == sc {
                    continue;
                }
                let p = *p as u32;
                b.add(&[(p, 1.0), (c, 1.0)], official(sc, j), (c, vec![p]), c, 1.0);
            }
        }
    }
    b.finish()
}

/// The top-K hyperedges containing each centre. `affinity[g]` is graph `g`'s `k × k` cosine
/// affinity, row-major (padding rows and columns 0).
pub fn topk_edges(
    graphs: &[Neighbourhood],
    affinity: &[Vec<f32>],
    top: usize,
    noisy: bool,
) -> EdgeList {
    let mut b = EdgeBuilder::new(top, noisy);
    for (g, a) in graphs.iter().zip(affinity) {
        let k = g.slots.len();
        for (i, owner) in g.slots.iter().enumerate() {
            let Some(owner) = owner else { continue };
            let row = &a[i * k..(i + 1) * k];
            let mut ranked: Vec<usize> = (0..k).collect();
            // Ties (padding among itself) broken by slot; padding is masked out below.
            ranked.sort_by(|&x, &y| row[y].total_cmp(&row[x]).then(x.cmp(&y)));
            let mut members: Vec<u32> =
                ranked[..top].iter().filter_map(|&s| g.slots[s]).map(|p| p as u32).collect();
            members.sort_unstable();
            let weighted: Vec<(u32, f32)> = members.iter().map(|&p| (p, 1.0)).collect();
            for &sc in &g.centres {
                let Some(c) = g.slots[sc] else { continue };
                if !members.contains(&(c as u32)) {
                    continue;
                }
                let official = g.official.then_some((g.image, i));
                b.add(&weighted, official, (*owner as u32, members.clone()), c as u32, 1.0);
            }
        }
    }
    b.finish()
}

/// The `k × k` cosine affinities of every graph's slots, from the persons' node features.
///
/// # Shapes
/// - `nodes`: `[P, D]` node features of the valid people
pub fn affinities(nodes: &Tensor<2>, graphs: &[Neighbourhood]) -> Vec<Vec<f32>> {
    let Some(k) = graphs.first().map(|g| g.slots.len()) else { return Vec::new() };
    let [p, d] = nodes.dims();
    let device = nodes.device();
    let unit = nodes.clone() / nodes.clone().square().sum_dim(1).sqrt().clamp_min(NORMALIZE_EPS);
    // Row P is the zero vector of padding.
    let unit = Tensor::cat(vec![unit, Tensor::zeros([1, d], &device)], 0);
    let idx: Vec<i32> =
        graphs.iter().flat_map(|g| g.slots.iter().map(|s| s.unwrap_or(p) as i32)).collect();
    let gathered = unit.select(0, Tensor::<1, Int>::from_ints(idx.as_slice(), &device)).reshape([
        graphs.len(),
        k,
        d,
    ]);
    let a = gathered.clone().matmul(gathered.swap_dims(1, 2));
    let flat: Vec<f32> = a.into_data().iter::<f32>().collect();
    flat.chunks(k * k).map(<[f32]>::to_vec).collect()
}

/// An [`EdgeList`] on the device, ready for
/// [`GraphModule::forward_edges`](crate::relation::graph::GraphModule::forward_edges).
#[derive(Debug, Clone)]
pub struct EdgeTensors {
    /// Edges `E`.
    pub edges: usize,
    /// Members per edge `M`.
    pub width: usize,
    /// `[E·M]` person indices.
    pub members: Tensor<1, Int>,
    /// `[E, M, 1]` incidence weights.
    pub weights: Tensor<3>,
    /// `[R]` receiving persons.
    pub receiver: Tensor<1, Int>,
    /// `[R]` edge of each receiver entry.
    pub edge: Tensor<1, Int>,
    /// `[R, 1]` coefficients.
    pub coefficient: Tensor<2>,
    /// Per member slot `m`: the `[E]` persons in that slot.
    pub slot_members: Vec<Tensor<1, Int>>,
    /// Per member slot `m`: the `[E, 1]` weights of that slot.
    pub slot_weights: Vec<Tensor<2>>,
}

impl EdgeTensors {
    /// Uploads `list`; `None` when it has no edge.
    pub fn new(list: &EdgeList, device: &Device) -> Option<Self> {
        if list.is_empty() || list.receivers.is_empty() {
            return None;
        }
        let ints = |v: Vec<i32>| Tensor::<1, Int>::from_ints(v.as_slice(), device);
        let (e, m, r) = (list.len(), list.width, list.receivers.len());
        Some(Self {
            edges: e,
            width: m,
            members: ints(list.members.iter().map(|&p| p as i32).collect()),
            weights: Tensor::<1>::from_floats(list.weights.as_slice(), device).reshape([e, m, 1]),
            receiver: ints(list.receivers.iter().map(|r| r.0 as i32).collect()),
            edge: ints(list.receivers.iter().map(|r| r.1 as i32).collect()),
            coefficient: Tensor::<1>::from_floats(
                list.receivers.iter().map(|r| r.2).collect::<Vec<_>>().as_slice(),
                device,
            )
            .reshape([r, 1]),
            slot_members: (0..m)
                .map(|s| ints((0..e).map(|i| list.members[i * m + s] as i32).collect()))
                .collect(),
            slot_weights: (0..m)
                .map(|s| {
                    let w: Vec<f32> = (0..e).map(|i| list.weights[i * m + s]).collect();
                    Tensor::<1>::from_floats(w.as_slice(), device).reshape([e, 1])
                })
                .collect(),
        })
    }
}

/// The official noise tensor shape `[B, E_official, T]` of a module over `k` slots.
pub(crate) fn official_noise_shape(incidence: Incidence, images: usize, k: usize) -> [usize; 3] {
    match incidence {
        Incidence::Pairwise => [images, k * k, PAIRWISE_EDGE_TYPES],
        Incidence::TopK(_) => [images, k, HYPER_EDGE_TYPES],
    }
}

/// The rows of recorded noise `[B, E_official, T]` that belong to `list`'s edges, `[E, T]`.
pub(crate) fn map_official_noise(
    noise: Tensor<3>,
    list: &EdgeList,
) -> Result<Tensor<2>, ConfigError> {
    let [b, e_off, t] = noise.dims();
    let mut rows = Vec::with_capacity(list.len());
    for (edge, official) in list.official.iter().enumerate() {
        let Some((image, e)) = official else {
            return Err(ConfigError::Noise(format!(
                "edge {edge} belongs to an image with more people than slots; recorded noise \
                 exists only for official chunks"
            )));
        };
        rows.push((image * e_off + e) as i32);
    }
    let device = noise.device();
    Ok(noise
        .reshape([b * e_off, t])
        .select(0, Tensor::<1, Int>::from_ints(rows.as_slice(), &device)))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn person(row: usize, x: f32, y: f32, side: f32) -> CrowdPerson {
        CrowdPerson { row, image: 0, slot: row, center: [x, y], side }
    }

    fn crowd(people: Vec<CrowdPerson>) -> Crowd {
        Crowd { images: 1, slots: people.len(), people }
    }

    #[test]
    fn box_distance_is_in_centre_body_heights_plus_log_size_ratio() {
        let c = person(0, 0.0, 0.0, 100.0);
        assert!((box_distance(&c, &person(1, 300.0, 400.0, 100.0)) - 5.0).abs() < 1e-12);
        let far = person(2, 0.0, 0.0, 50.0);
        assert!((box_distance(&c, &far) - 2f64.ln()).abs() < 1e-12);
        // Measured in the centre's own heights: asymmetric on purpose.
        assert!((box_distance(&far, &person(3, 100.0, 0.0, 50.0)) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn small_crowds_are_one_padded_graph_in_the_official_layout() {
        let people = (0..3).map(|i| person(i, i as f32, 0.0, 10.0)).collect();
        let c = Crowd { images: 1, slots: 8, people };
        let g = neighbourhoods(&c, 8).unwrap();
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].slots, [Some(0), Some(1), Some(2), None, None, None, None, None]);
        assert_eq!(g[0].centres, [0, 1, 2]);
        assert!(g[0].official);
        // Input with fewer slots than k: padded at the end, not the official layout.
        let people = (0..3).map(|i| person(i, i as f32, 0.0, 10.0)).collect();
        let g = neighbourhoods(&Crowd { images: 1, slots: 3, people }, 8).unwrap();
        assert_eq!(g[0].slots.len(), 8);
        assert!(!g[0].official);
    }

    #[test]
    fn large_crowds_take_the_k_nearest_by_box() {
        // A row of people 10 px apart with 10 px boxes; the third has a larger box (nearer).
        let mut people: Vec<CrowdPerson> =
            (0..10).map(|i| person(i, 10.0 * i as f32, 0.0, 10.0)).collect();
        people[3].side = 40.0;
        let g = neighbourhoods(&crowd(people), 4).unwrap();
        assert_eq!(g.len(), 10);
        let of = |c: usize| {
            let n = g.iter().find(|n| n.slots[n.centres[0]] == Some(c)).unwrap();
            n.slots.iter().map(|s| s.unwrap()).collect::<Vec<_>>()
        };
        // Person 0: 1 (1 height), 2 (2), then 3 at 3 heights + ln 4 = 4.39 loses to 4 (4).
        assert_eq!(of(0), [0, 1, 2, 4]);
        // Person 3 (40 px box) measures in its own height: 2, 4 at 0.25, 1, 5 at 0.5 → but
        // each of them is ln 4 = 1.39 away in size, the same for all, so the nearest centres win.
        assert_eq!(of(3), [1, 2, 3, 4]);
        assert!(g.iter().all(|n| n.centres.len() == 1 && !n.official));
    }

    #[test]
    fn a_box_that_cannot_be_measured_is_an_error_naming_its_row() {
        let mut people: Vec<CrowdPerson> = (0..5).map(|i| person(i, i as f32, 0.0, 10.0)).collect();
        people[2].side = 0.0;
        let err = neighbourhoods(&crowd(people), 3).unwrap_err().to_string();
        assert!(err.contains("input row 2"), "{err}");
    }

    #[test]
    fn pairwise_edges_of_a_padded_sample_are_its_official_non_empty_edges() {
        let people = (0..5).map(|i| person(i, i as f32, 0.0, 10.0)).collect();
        let g = neighbourhoods(&Crowd { images: 1, slots: 8, people }, 8).unwrap();
        // With noise: one edge per official edge with a valid receiver (5 × 8), each person
        // receiving its column of H: 2 (self) + 4 + 4 (other people, both directions) + 3
        // (padding senders) = 13.
        let noisy = pairwise_edges(&g, true);
        assert_eq!(noisy.len(), 40);
        assert!(noisy.official.iter().all(|o| o.is_some_and(|(_, e)| e % 8 < 5)));
        for p in 0..5u32 {
            let total: f32 = noisy.receivers.iter().filter(|r| r.0 == p).map(|r| r.2).sum();
            assert_eq!(total, 13.0, "person {p}");
        }
        // Without noise identical edges are computed once: 10 pairs + 5 selves + 5 singletons,
        // and the coefficients add up (2 per pair, 3 for the three padding senders).
        let plain = pairwise_edges(&g, false);
        assert_eq!(plain.len(), 20);
        let coefficient = |p: u32, members: &[(u32, f32)]| {
            plain
                .receivers
                .iter()
                .find(|r| {
                    let e = r.1 as usize;
                    let m: Vec<(u32, f32)> = (0..2)
                        .filter(|&s| plain.weights[e * 2 + s] > 0.0)
                        .map(|s| (plain.members[e * 2 + s], plain.weights[e * 2 + s]))
                        .collect();
                    r.0 == p && m == members
                })
                .map(|r| r.2)
        };
        assert_eq!(coefficient(1, &[(1, 1.0), (3, 1.0)]), Some(2.0));
        assert_eq!(coefficient(3, &[(1, 1.0), (3, 1.0)]), Some(2.0));
        assert_eq!(coefficient(1, &[(1, 2.0)]), Some(2.0));
        assert_eq!(coefficient(1, &[(1, 1.0)]), Some(3.0));
        let total: f32 = plain.receivers.iter().filter(|r| r.0 == 1).map(|r| r.2).sum();
        assert_eq!(total, 13.0);
    }

    #[test]
    fn topk_edges_rank_padding_then_mask_it() {
        // Three people, k = 4 slots (one padding with affinity 0), top-3. Person 2's row is
        // negatively correlated with 0 and 1, so padding beats them and its hyperedge holds
        // only person 2 and the better of the others.
        let people = (0..3).map(|i| person(i, i as f32, 0.0, 10.0)).collect();
        let g = neighbourhoods(&Crowd { images: 1, slots: 4, people }, 4).unwrap();
        #[rustfmt::skip]
        let a = vec![
            1.0, 0.5, -0.2, 0.0,
            0.5, 1.0, -0.1, 0.0,
            -0.2, -0.1, 1.0, 0.0,
            0.0, 0.0, 0.0, 0.0,
        ];
        let list = topk_edges(&g, &[a], 3, true);
        let members = |e: usize| {
            (0..3)
                .filter(|&s| list.weights[e * 3 + s] > 0.0)
                .map(|s| list.members[e * 3 + s])
                .collect::<Vec<_>>()
        };
        let edges: Vec<Vec<u32>> = (0..list.len()).map(members).collect();
        // Owner 0: {0, 1, pad} → {0, 1}; owner 1: the same; owner 2: {2, pad, 1} → {1, 2}.
        assert_eq!(edges, [vec![0, 1], vec![0, 1], vec![1, 2]]);
        assert_eq!(list.official, [Some((0, 0)), Some((0, 1)), Some((0, 2))]);
        // Person 2 receives only its own hyperedge; person 1 all three.
        assert_eq!(list.receivers.iter().filter(|r| r.0 == 2).count(), 1);
        assert_eq!(list.receivers.iter().filter(|r| r.0 == 1).count(), 3);
        // Without noise the two identical hyperedges are one, received twice.
        let plain = topk_edges(
            &g,
            &[vec![
                1.0, 0.5, -0.2, 0.0, 0.5, 1.0, -0.1, 0.0, -0.2, -0.1, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            ]],
            3,
            false,
        );
        assert_eq!(plain.len(), 2);
        assert!(plain.receivers.iter().any(|r| r.0 == 0 && r.2 == 2.0));
    }
}
