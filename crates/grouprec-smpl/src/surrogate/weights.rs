//! Skinning weights.

use super::*;

/// Diffusion steps spreading the per-part weights across joints (each step averages a vertex
/// with its neighbours; with ~2 cm edges the blend zones come out a few centimetres wide).
pub(super) const SKIN_DIFFUSION_STEPS: usize = 10;

/// Weights below this are dropped (then rows are renormalised), keeping the weights sparse.
pub(super) const SKIN_PRUNE: f64 = 1e-3;

/// `[V][24]` linear-blend-skinning weights: one-hot on the joint owning each vertex's body
/// part, diffused along the surface, pruned and renormalised (rows sum to 1, all ≥ 0).
pub(super) fn skinning_weights(body: &Body, mesh: &Mesh) -> Vec<[f64; NUM_SMPL_JOINTS]> {
    let mut w: Vec<[f64; NUM_SMPL_JOINTS]> = mesh
        .positions
        .iter()
        .map(|&p| {
            let mut row = [0.0; NUM_SMPL_JOINTS];
            row[body.part_at(p).owner(p)] = 1.0;
            row
        })
        .collect();
    // Diffusing along mesh edges (not through space) keeps weights from leaking between
    // parts that are close but not connected, like the inner thighs or the arm and the torso.
    let nbrs = vertex_neighbours(mesh);
    for _ in 0..SKIN_DIFFUSION_STEPS {
        let prev = w.clone();
        for (v, row) in w.iter_mut().enumerate() {
            let mut mean = [0.0; NUM_SMPL_JOINTS];
            for &n in &nbrs[v] {
                for (m, x) in mean.iter_mut().zip(&prev[n as usize]) {
                    *m += x;
                }
            }
            let k = 1.0 / nbrs[v].len() as f64;
            for (r, (p, m)) in row.iter_mut().zip(prev[v].iter().zip(&mean)) {
                *r = 0.5 * p + 0.5 * k * m;
            }
        }
    }
    for row in &mut w {
        for x in row.iter_mut() {
            if *x < SKIN_PRUNE {
                *x = 0.0;
            }
        }
        let sum: f64 = row.iter().sum();
        for x in row.iter_mut() {
            *x /= sum;
        }
    }
    w
}
