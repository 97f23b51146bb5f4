//! Shape directions.

use super::*;

/// The points that define the body's proportions: the 24 joints plus the ends of the terminal
/// bones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Skeleton {
    pub(super) joints: [V3; NUM_SMPL_JOINTS],
    pub(super) head_top: V3,
    /// Left, right.
    pub(super) fingertip: [V3; 2],
    /// Left, right.
    pub(super) toe: [V3; 2],
}

impl Skeleton {
    pub(super) fn rest() -> Self {
        Skeleton {
            joints: SURROGATE_REST_JOINTS,
            head_top: [0.0, 0.54, 0.015],
            fingertip: [[0.87, 0.214, -0.035], [-0.87, 0.214, -0.035]],
            toe: [[0.115, -1.14, 0.175], [-0.115, -1.14, 0.175]],
        }
    }

    pub(super) fn map(&self, f: impl Fn(V3) -> V3) -> Self {
        Skeleton {
            joints: self.joints.map(&f),
            head_top: f(self.head_top),
            fingertip: self.fingertip.map(&f),
            toe: self.toe.map(&f),
        }
    }

    /// The bone segment joint `j` moves: from the joint to its child (or the end of a terminal
    /// bone); for the pelvis, the segment between the hip joints.
    pub(super) fn segment(&self, j: usize) -> (V3, V3) {
        let end = match j {
            0 => return (self.joints[2], self.joints[1]),
            10 | 11 => self.toe[j - 10],
            15 => self.head_top,
            22 | 23 => self.fingertip[j - 22],
            9 => self.joints[12],
            12 => self.joints[15],
            _ => {
                // Every other joint has exactly one child in SMPL's tree.
                let child = (j + 1..NUM_SMPL_JOINTS).find(|&c| SMPL_PARENTS[c] == j as i64);
                self.joints[child.unwrap_or(j)]
            }
        };
        (self.joints[j], end)
    }

    /// Moves the joints `ids` by `delta`.
    pub(super) fn translate(&mut self, ids: &[usize], delta: V3) {
        for &j in ids {
            self.joints[j] = add(self.joints[j], delta);
        }
    }
}

/// Per-joint girth growth per unit β (relative cross-section growth of the part it moves).
pub(super) const GIRTH: [f64; NUM_SMPL_JOINTS] = [
    0.12, 0.12, 0.12, 0.12, 0.10, 0.10, 0.12, 0.04, 0.04, 0.11, 0.03, 0.03, 0.08, 0.10, 0.10, 0.02,
    0.12, 0.12, 0.09, 0.09, 0.04, 0.04, 0.03, 0.03,
];

/// Torso joints, whose segments are vertical (pelvis: horizontal): girth grows them in x and z
/// only, so inflating the torso does not also stretch it.
pub(super) const TORSO: [usize; 4] = [0, 3, 6, 9];

/// The skeleton and per-joint growth of the radial offsets (componentwise, relative) of shape
/// direction `k` at β = 1.
pub(super) fn edit(k: usize, rest: &Skeleton, sole: V3) -> (Skeleton, [V3; NUM_SMPL_JOINTS]) {
    let mut s = *rest;
    let mut growth = [[0.0; 3]; NUM_SMPL_JOINTS];
    // Left and right limb chains: (root, middle, end, hand/foot joint, side index).
    let legs = [(1, 4, 7, 10, 0), (2, 5, 8, 11, 1)];
    let arms = [(16, 18, 20, 22, 0), (17, 19, 21, 23, 1)];
    match k {
        0 => {
            s = rest.map(|p| add(sole, scale(sub(p, sole), 1.04)));
            growth = [[0.04; 3]; NUM_SMPL_JOINTS];
        }
        1 => {
            for (j, g) in growth.iter_mut().enumerate() {
                *g = if TORSO.contains(&j) { [GIRTH[j], 0.0, GIRTH[j]] } else { [GIRTH[j]; 3] };
            }
        }
        2 | 3 => {
            let chains = if k == 2 { legs } else { arms };
            for (root, mid, end, tip_joint, side) in chains {
                let j = rest.joints;
                let mid_new = add(j[root], scale(sub(j[mid], j[root]), 1.05));
                let end_new = add(mid_new, scale(sub(j[end], j[mid]), 1.05));
                s.joints[mid] = mid_new;
                s.joints[end] = end_new;
                let delta = sub(end_new, j[end]);
                s.translate(&[tip_joint], delta);
                if k == 2 {
                    s.toe[side] = add(s.toe[side], delta);
                } else {
                    s.fingertip[side] = add(s.fingertip[side], delta);
                }
            }
        }
        4 => {
            for (root, mid, end, tip_joint, side) in arms {
                let delta = [if side == 0 { 0.02 } else { -0.02 }, 0.0, 0.0];
                s.translate(&[root, mid, end, tip_joint], delta);
                s.fingertip[side] = add(s.fingertip[side], delta);
            }
            growth[9] = [0.04, 0.0, 0.0];
        }
        5 => {
            // Scale the pelvis and the upper thighs in x about the midline (a scaling keeps
            // left and right apart, so the inner thighs cannot fold through each other), and
            // carry the lower legs along with the hip joints.
            for (root, mid, end, tip_joint, side) in legs {
                let delta = [0.06 * rest.joints[root][0], 0.0, 0.0];
                s.translate(&[root, mid, end, tip_joint], delta);
                s.toe[side] = add(s.toe[side], delta);
                growth[root] = [0.06, 0.0, 0.0];
            }
            growth[0] = [0.06, 0.0, 0.0];
        }
        6 => {
            // Stretch the upper body vertically about spine1; head and arms ride along.
            let y1 = rest.joints[3][1];
            for j in [6, 9, 12, 13, 14, 16, 17] {
                s.joints[j][1] = y1 + 1.06 * (rest.joints[j][1] - y1);
            }
            let neck = sub(s.joints[12], rest.joints[12]);
            s.translate(&[15], neck);
            s.head_top = add(s.head_top, neck);
            for (root, mid, end, tip_joint, side) in arms {
                let delta = sub(s.joints[root], rest.joints[root]);
                s.translate(&[mid, end, tip_joint], delta);
                s.fingertip[side] = add(s.fingertip[side], delta);
            }
        }
        7 => {
            let (neck, head) = (rest.joints[12], rest.joints[15]);
            let head_new = add(neck, scale(sub(head, neck), 1.06));
            s.joints[15] = head_new;
            s.head_top = add(head_new, scale(sub(rest.head_top, head), 1.06));
            growth[15] = [0.06; 3];
        }
        9 => {
            growth[9] = [0.0, 0.0, 0.10];
            growth[6] = [0.0, 0.0, 0.05];
        }
        _ => {} // 8 (belly) is a displacement field of its own, see `belly`.
    }
    (s, growth)
}

/// Belly direction at β = 1: pushes the front of the abdomen forward by up to 3 cm, fading out
/// smoothly (polynomial bump) towards the chest, the groin and the flanks.
pub(super) fn belly(p: V3, torso_weight: f64) -> V3 {
    let q = (p[0] / 0.14) * (p[0] / 0.14) + ((p[1] + 0.09) / 0.13) * ((p[1] + 0.09) / 0.13);
    if q >= 1.0 {
        return [0.0; 3];
    }
    let bump = (1.0 - q) * (1.0 - q);
    let u = (p[2] / 0.08).clamp(0.0, 1.0);
    let front = u * u * (3.0 - 2.0 * u);
    [0.0, 0.0, 0.03 * bump * front * torso_weight]
}

/// `[V, 3, 10]` shape directions.
///
/// Each vertex is bound to the bone segment of every joint it is skinned to: closest point
/// (parameter `t` along the segment) plus radial offset `r`. A direction edits the skeleton
/// and scales the offsets; the vertex's displacement is the skinning-weighted blend of how its
/// bound points move, `Σ_j w_j (Δc_j(t) + g_j ∘ r_j)`. Blending with the same smooth weights
/// as the skinning keeps the displacement field smooth across joints.
pub(super) fn shape_directions(
    rest: &Skeleton,
    mesh: &Mesh,
    weights: &[[f64; NUM_SMPL_JOINTS]],
) -> Vec<f64> {
    let sole_y = mesh.positions.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let sole = [0.0, sole_y, 0.0];
    let v = mesh.positions.len();
    let mut dirs = vec![0.0; v * 3 * SURROGATE_NUM_BETAS];
    for k in 0..SURROGATE_NUM_BETAS {
        let (edited, growth) = edit(k, rest, sole);
        let segments: Vec<((V3, V3), (V3, V3))> =
            (0..NUM_SMPL_JOINTS).map(|j| (rest.segment(j), edited.segment(j))).collect();
        for (i, (&p, w)) in mesh.positions.iter().zip(weights).enumerate() {
            let mut d = [0.0; 3];
            for (j, &wj) in w.iter().enumerate() {
                if wj == 0.0 {
                    continue;
                }
                let ((a, b), (a2, b2)) = segments[j];
                let t = segment_param(p, a, b);
                let r = sub(p, lerp(a, b, t));
                let moved = lerp(sub(a2, a), sub(b2, b), t);
                d = add(d, scale(add(moved, mul(growth[j], r)), wj));
            }
            if k == 8 {
                d = add(d, belly(p, TORSO.iter().map(|&j| w[j]).sum()));
            }
            for (c, x) in d.iter().enumerate() {
                dirs[(i * 3 + c) * SURROGATE_NUM_BETAS + k] = *x;
            }
        }
    }
    dirs
}
