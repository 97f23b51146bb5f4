//! Step 6 of linear blend skinning (`grouprec_smpl::lbs`) on the host: the blended transform
//! of every vertex, `T_v = Σ_j w_vj A_j`, applied to `[x, y, z, 1]` without materialising the
//! `[n, 12, V]` per-vertex transforms.
//!
//! burn's version is a batched `[12, J] × [J, V]` product, then a `[n, 3, 4, V]` broadcast
//! product and a sum over its third axis: two fresh buffers of `12 · n · V` floats (the
//! per-vertex transforms and the product), each written and read again. Here each block of
//! 8 vertices accumulates its 12 transform entries in registers from the joint weights,
//! which stay in L1 while every body of the thread's share passes over them, and only the
//! `3 · n · V` output is written.

use burn::prelude::*;
use multiversion::multiversion;
use rayon::prelude::*;

use crate::host::{HostData, output};
use crate::select::{Fallback, Kernels, Operand, host_eligible, kernels};

/// Vertices per SIMD step (AVX2: 8 × f32).
pub(crate) const L: usize = 8;

/// Vertices per cache block: 24 joint-weight rows of this many vertices (24 KiB) stay in
/// L1 while every body of a thread's share is skinned over them.
const BLOCK: usize = 256;

/// Whether [`skin`] runs on the host for these operands, under the calling thread's
/// [`kernels`] selection.
pub fn skin_route(
    affine: &Tensor<3>,
    weights_t: &Tensor<2>,
    v_posed: &Tensor<3>,
) -> Result<(), Fallback> {
    let kernels = kernels();
    if kernels == Kernels::BurnOnly {
        return Err(Fallback::Disabled(kernels));
    }
    skin_dims(affine, weights_t, v_posed)?;
    host_eligible(kernels, &[Operand::of(affine), Operand::of(weights_t), Operand::of(v_posed)])
}

/// `[n, J, V]` of operands the skinning kernels take: `[n, J, 12]`, `[J, V]`, `[n, 3, V]`.
pub(crate) fn skin_dims(
    affine: &Tensor<3>,
    weights_t: &Tensor<2>,
    v_posed: &Tensor<3>,
) -> Result<[usize; 3], Fallback> {
    let [n, nj, twelve] = affine.dims();
    let [nj_w, nv] = weights_t.dims();
    if twelve != 12 || nj_w != nj || v_posed.dims() != [n, 3, nv] {
        return Err(Fallback::Shape);
    }
    Ok([n, nj, nv])
}

/// `v_c = Σ_k (Σ_j w_jv · A_j[c, k]) · [x, y, z, 1]_k` on the host where [`skin_route`]
/// allows, on `v_posed`'s device; else the reason, and the caller runs burn's operations.
///
/// # Shapes
/// - `affine`: `[n, J, 12]` rows of each joint's `[R | t]`, row-major
/// - `weights_t`: `[J, V]` skinning weights, transposed
/// - `v_posed`: `[n, 3, V]` coordinate-major
/// - returns `[n, 3, V]` coordinate-major
pub fn skin(
    affine: &Tensor<3>,
    weights_t: &Tensor<2>,
    v_posed: &Tensor<3>,
) -> Result<Tensor<3>, Fallback> {
    skin_route(affine, weights_t, v_posed)?;
    let [n, nj, _] = affine.dims();
    let [_, nv] = weights_t.dims();
    let (a, w, p) = (HostData::of(affine), HostData::of(weights_t), HostData::of(v_posed));
    let (Some(a), Some(w), Some(p)) = (a.as_f32(), w.as_f32(), p.as_f32()) else {
        return Err(Fallback::NotF32);
    };
    let mut out = vec![0.0f32; n * 3 * nv];
    skin_host(a, w, p, [n, nj, nv], &mut out);
    Ok(output(out, [n, 3, nv], &v_posed.device()))
}

/// [`skin`] on slices (same layouts), bodies split over the rayon pool's threads.
///
/// # Panics
/// When a slice's length disagrees with `[n, nj, nv]` (a caller bug: [`skin`] derives the
/// sizes from the tensors themselves).
pub fn skin_host(
    affine: &[f32],
    weights_t: &[f32],
    v_posed: &[f32],
    [n, nj, nv]: [usize; 3],
    out: &mut [f32],
) {
    assert_eq!(affine.len(), n * nj * 12, "skin_host: affine length");
    assert_eq!(weights_t.len(), nj * nv, "skin_host: weights length");
    assert_eq!(v_posed.len(), n * 3 * nv, "skin_host: v_posed length");
    assert_eq!(out.len(), n * 3 * nv, "skin_host: out length");
    if n == 0 || nv == 0 {
        return;
    }
    let active = ActiveJoints::of(weights_t, nj, nv);
    let per_task = n.div_ceil(rayon::current_num_threads()).max(1);
    out.par_chunks_mut(per_task * 3 * nv).enumerate().for_each(|(task, out)| {
        let b0 = task * per_task;
        let bodies = out.len() / (3 * nv);
        skin_bodies(
            &affine[b0 * nj * 12..][..bodies * nj * 12],
            weights_t,
            &active,
            &v_posed[b0 * 3 * nv..][..bodies * 3 * nv],
            [bodies, nj, nv],
            out,
        );
    });
}

/// Per group of `L` vertices, the joints with a nonzero weight on any of them, in joint order.
///
/// Skinning weights are sparse (SMPL: ≤ 4 joints per vertex; the fixtures' model: 2, ≈ 11 of
/// 24 joints over 8 vertices), and every body shares them: the joints that move none of a
/// group's vertices are found once per call instead of once per body. Skipping them skips
/// additions of exact zeros, so the sums are the dense ones, term for term.
#[derive(Debug)]
pub(crate) struct ActiveJoints {
    /// `starts[g]..starts[g + 1]` indexes `joints` for group `g`.
    starts: Vec<usize>,
    joints: Vec<usize>,
}

impl ActiveJoints {
    pub(crate) fn of(weights_t: &[f32], nj: usize, nv: usize) -> Self {
        let groups = nv.div_ceil(L);
        let mut starts = Vec::with_capacity(groups + 1);
        let mut joints = Vec::new();
        starts.push(0);
        for g in 0..groups {
            let (v, nl) = (g * L, L.min(nv - g * L));
            joints.extend(
                (0..nj).filter(|&j| weights_t[j * nv + v..][..nl].iter().any(|w| *w != 0.0)),
            );
            starts.push(joints.len());
        }
        ActiveJoints { starts, joints }
    }

    /// The active joints of the group starting at vertex `v` (a multiple of `L`).
    #[inline(always)]
    pub(crate) fn at(&self, v: usize) -> &[usize] {
        let g = v / L;
        &self.joints[self.starts[g]..self.starts[g + 1]]
    }
}

/// One thread's bodies, vertex block by vertex block.
#[multiversion(targets("x86_64+avx+avx2+fma"))]
fn skin_bodies(
    affine: &[f32],
    weights_t: &[f32],
    active: &ActiveJoints,
    v_posed: &[f32],
    [n, nj, nv]: [usize; 3],
    out: &mut [f32],
) {
    for v0 in (0..nv).step_by(BLOCK) {
        let v1 = (v0 + BLOCK).min(nv);
        for b in 0..n {
            let a_b = &affine[b * nj * 12..][..nj * 12];
            let posed = &v_posed[b * 3 * nv..][..3 * nv];
            let out_b = &mut out[b * 3 * nv..][..3 * nv];
            for v in (v0..v1).step_by(L) {
                let nl = L.min(v1 - v);
                // t[e][l]: transform entry e (row-major [R | t]) of vertex v + l.
                let mut t = [[0.0f32; L]; 12];
                for &j in active.at(v) {
                    let w = lanes(&weights_t[j * nv + v..][..nl]);
                    for (e, t_e) in t.iter_mut().enumerate() {
                        let a = a_b[j * 12 + e];
                        for l in 0..L {
                            t_e[l] += a * w[l];
                        }
                    }
                }
                let x = lanes(&posed[v..][..nl]);
                let y = lanes(&posed[nv + v..][..nl]);
                let z = lanes(&posed[2 * nv + v..][..nl]);
                for c in 0..3 {
                    let mut r = [0.0f32; L];
                    for l in 0..L {
                        r[l] = t[4 * c][l] * x[l]
                            + t[4 * c + 1][l] * y[l]
                            + t[4 * c + 2][l] * z[l]
                            + t[4 * c + 3][l];
                    }
                    out_b[c * nv + v..][..nl].copy_from_slice(&r[..nl]);
                }
            }
        }
    }
}

/// Up to `L` values as a lane vector, zeros past them.
#[inline(always)]
pub(crate) fn lanes(values: &[f32]) -> [f32; L] {
    let mut v = [0.0f32; L];
    match <&[f32; L]>::try_from(values) {
        Ok(full) => v = *full,
        Err(_) => v[..values.len()].copy_from_slice(values),
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic values in [−1, 1) (the workspace's splitmix64 stream).
    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut rng = grouprec_rng::SplitMix64(seed);
        (0..n).map(|_| grouprec_rng::unit_f32(rng.next_u64()) * 2.0 - 1.0).collect()
    }

    #[test]
    fn host_skinning_matches_the_definition_in_f64() {
        // 3 bodies (uneven over 2 threads), 5 joints, 261 vertices: a cache block boundary
        // (256) and a partial lane group at the end; joints with zero weight on whole groups
        // of 8 vertices (skipped) and on single vertices.
        let (n, nj, nv) = (3, 5, 261);
        let affine = values(n * nj * 12, 1);
        let mut weights = values(nj * nv, 2);
        for (i, w) in weights.iter_mut().enumerate() {
            let (j, v) = (i / nv, i % nv);
            if (j + v / 8) % 3 == 0 || v % 7 == 0 {
                *w = 0.0;
            }
        }
        let posed = values(n * 3 * nv, 3);
        let mut out = vec![f32::NAN; n * 3 * nv];
        skin_host(&affine, &weights, &posed, [n, nj, nv], &mut out);
        for b in 0..n {
            for v in 0..nv {
                let h = [0, 1, 2].map(|c| posed[(b * 3 + c) * nv + v] as f64);
                for c in 0..3 {
                    let mut expect = 0.0f64;
                    for k in 0..4 {
                        let t: f64 = (0..nj)
                            .map(|j| {
                                weights[j * nv + v] as f64
                                    * affine[(b * nj + j) * 12 + 4 * c + k] as f64
                            })
                            .sum();
                        expect += t * if k < 3 { h[k] } else { 1.0 };
                    }
                    let got = out[(b * 3 + c) * nv + v] as f64;
                    assert!(
                        (got - expect).abs() < 1e-5,
                        "body {b} vertex {v} coord {c}: {got} vs {expect}"
                    );
                }
            }
        }
    }
}
