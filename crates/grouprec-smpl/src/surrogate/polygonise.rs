//! Polygonisation: marching tetrahedra.

use super::*;

/// Grid spacing of the polygonisation (metres); fine enough for the thinnest parts (hands,
/// toes: ≥ 4 cm thick) to come out in one piece.
pub(super) const GRID_STEP: f64 = 0.016;

/// A triangle mesh with positions as points.
#[derive(Debug, Clone)]
pub(super) struct Mesh {
    pub(super) positions: Vec<V3>,
    pub(super) faces: Vec<[u32; 3]>,
}

/// Vertex orders of a tetrahedron that keep its orientation (even permutations) and put the
/// vertex `i` first; used when one vertex is alone on its side of the surface.
pub(super) const LONE_FIRST: [[usize; 4]; 4] =
    [[0, 1, 2, 3], [1, 0, 3, 2], [2, 0, 1, 3], [3, 0, 2, 1]];

/// Even permutations putting a pair of vertices first, for the pairs {0,1}, {0,2}, {0,3},
/// {1,2}, {1,3}, {2,3} in that order; used when two vertices are on each side.
pub(super) const PAIR_FIRST: [[usize; 4]; 6] =
    [[0, 1, 2, 3], [0, 2, 3, 1], [0, 3, 1, 2], [1, 2, 0, 3], [1, 3, 2, 0], [2, 3, 0, 1]];

/// Marching tetrahedra of the body's zero set on a grid of spacing `h`.
///
/// Each cube is split into the six Kuhn tetrahedra around its main diagonal — the same split
/// in every cube, so neighbouring cubes agree on their shared faces — and each surface vertex
/// lives on a grid edge and is shared by every tetrahedron around that edge. The output is
/// therefore closed. Triangles are oriented combinatorially (from the orientation of their
/// tetrahedron, never from a possibly degenerate geometric normal) with outward normals.
pub(super) fn marching_tetrahedra(body: &Body, h: f64) -> Mesh {
    let (lo, hi) = body.bounds();
    let origin = lo.map(|x| x - 2.0 * h);
    let n = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / h).ceil() as usize + 5);
    let index = |i: usize, j: usize, k: usize| i + n[0] * (j + n[1] * k);
    let point = |g: usize| {
        let (i, j, k) = (g % n[0], (g / n[0]) % n[1], g / (n[0] * n[1]));
        [origin[0] + i as f64 * h, origin[1] + j as f64 * h, origin[2] + k as f64 * h]
    };
    // The same fold as `Body::field`, parts outermost: each part visits only the grid points
    // inside its influence box, and every point still sees the parts in the same order, so the
    // values are bit-identical to `field` at a fraction of the cost.
    let mut values = vec![FAR; n[0] * n[1] * n[2]];
    for part in &body.parts {
        let first = [0, 1, 2].map(|k| ((part.lo[k] - origin[k]) / h).ceil().max(0.0) as usize);
        let last =
            [0, 1, 2].map(|k| (((part.hi[k] - origin[k]) / h).floor() as usize).min(n[k] - 1));
        for k in first[2]..=last[2] {
            for j in first[1]..=last[1] {
                for i in first[0]..=last[0] {
                    let g = index(i, j, k);
                    let p = point(g);
                    if part.contains_box(p) {
                        values[g] = smin(values[g], part.shape.distance(p), part.blend);
                    }
                }
            }
        }
    }

    // Corner offsets of a cube and the six Kuhn tetrahedra (one per axis permutation), the odd
    // permutations with two vertices swapped so every tetrahedron is positively oriented.
    let corner = |c: [usize; 3]| c[0] + n[0] * (c[1] + n[1] * c[2]);
    let tets: Vec<[usize; 4]> = [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]]
        .iter()
        .enumerate()
        .map(|(s, perm)| {
            let mut c = [0usize; 3];
            let mut t = [corner(c), 0, 0, 0];
            for (m, &axis) in perm.iter().enumerate() {
                c[axis] = 1;
                t[m + 1] = corner(c);
            }
            if s >= 3 {
                t.swap(1, 2);
            }
            t
        })
        .collect();

    let mut positions: Vec<V3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut edge_vertex: HashMap<u64, u32> = HashMap::new();
    // Vertex on grid edge (a, b), a inside and b outside; created once per edge.
    let mut vertex_on = |a: usize, b: usize, positions: &mut Vec<V3>| -> u32 {
        let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
        *edge_vertex.entry(key).or_insert_with(|| {
            let (fa, fb) = (values[a], values[b]);
            // Keep the vertex strictly inside the edge so no two vertices coincide.
            let t = (fa / (fa - fb)).clamp(1e-3, 1.0 - 1e-3);
            positions.push(lerp(point(a), point(b), t));
            (positions.len() - 1) as u32
        })
    };

    for k in 0..n[2] - 1 {
        for j in 0..n[1] - 1 {
            for i in 0..n[0] - 1 {
                let base = index(i, j, k);
                let inside = |g: usize| values[g] < 0.0;
                let cube = [0, 1, n[0], n[0] + 1].map(|o| [base + o, base + o + n[0] * n[1]]);
                let count = cube.iter().flatten().filter(|&&g| inside(g)).count();
                if count == 0 || count == 8 {
                    continue;
                }
                for tet in &tets {
                    let g = tet.map(|o| base + o);
                    let ins = g.map(inside);
                    let n_in = ins.iter().filter(|&&x| x).count();
                    match n_in {
                        1 | 3 => {
                            // The vertex alone on its side comes first.
                            let lone = (0..4).find(|&m| ins[m] == (n_in == 1)).unwrap_or(0);
                            let [a, b, c, d] = LONE_FIRST[lone].map(|m| g[m]);
                            let tri = if n_in == 1 {
                                // Inside vertex alone: the triangle faces away from it.
                                let e = [(a, b), (a, c), (a, d)];
                                e.map(|(x, y)| vertex_on(x, y, &mut positions))
                            } else {
                                // Outside vertex alone: the triangle faces towards it.
                                let e = [(b, a), (d, a), (c, a)];
                                e.map(|(x, y)| vertex_on(x, y, &mut positions))
                            };
                            faces.push(tri);
                        }
                        2 => {
                            let pair = match (ins[0], ins[1], ins[2]) {
                                (true, true, _) => 0,
                                (true, false, true) => 1,
                                (true, false, false) => 2,
                                (false, true, true) => 3,
                                (false, true, false) => 4,
                                _ => 5,
                            };
                            let [a, b, c, d] = PAIR_FIRST[pair].map(|m| g[m]);
                            // Quad around the tetrahedron's middle, in outward order.
                            let q = [(a, c), (a, d), (b, d), (b, c)]
                                .map(|(x, y)| vertex_on(x, y, &mut positions));
                            let pq = q.map(|i| positions[i as usize]);
                            if dist(pq[0], pq[2]) <= dist(pq[1], pq[3]) {
                                faces.push([q[0], q[1], q[2]]);
                                faces.push([q[0], q[2], q[3]]);
                            } else {
                                faces.push([q[0], q[1], q[3]]);
                                faces.push([q[1], q[2], q[3]]);
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    Mesh { positions, faces }
}
