//! Small, dependency-free triangle-mesh utilities on host arrays.
//!
//! Vertices are `[V, 3]` row-major `f64` slices (`x y z` of vertex `i` at `3i..3i+3`), faces are
//! 0-based `[u32; 3]` triangles — the layout of [`crate::data::SmplData`]. These are the checks
//! and exports the body-model code, its tests and the demo need: closedness of a mesh, its
//! volume, its bounding box and a Wavefront OBJ writer matching what the official demo writes.

/// Whether every undirected edge of `faces` is used by exactly two faces, traversed in opposite
/// directions by them (so the winding is consistent across every edge).
///
/// This is the edge condition of a closed, orientable 2-manifold. It does not check that the
/// faces around each vertex form a single fan (a "pinched" vertex shared by two otherwise
/// separate surfaces passes), nor anything geometric. A face that repeats a vertex index, and an
/// empty face list, make the mesh not closed (`false`).
pub fn is_closed_manifold(faces: &[[u32; 3]]) -> bool {
    if faces.is_empty() {
        return false;
    }
    // Every face contributes three directed edges. The mesh is closed with consistent winding
    // exactly when each directed edge occurs once and its reverse occurs once too: a second copy
    // of the same directed edge means two faces disagree on orientation (or a third face uses
    // the edge), a missing reverse means a boundary edge.
    let mut directed: Vec<(u32, u32)> = Vec::with_capacity(faces.len() * 3);
    for &[a, b, c] in faces {
        if a == b || b == c || c == a {
            return false;
        }
        directed.extend([(a, b), (b, c), (c, a)]);
    }
    directed.sort_unstable();
    if directed.windows(2).any(|w| w[0] == w[1]) {
        return false;
    }
    directed.iter().all(|&(a, b)| directed.binary_search(&(b, a)).is_ok())
}

/// Signed volume enclosed by a closed triangle mesh, in cubed units of the vertices.
///
/// Sum over faces of `v0 · (v1 × v2) / 6` (the divergence theorem); positive when the faces wind
/// counter-clockwise seen from outside, i.e. their normals point outwards. Meaningful only for a
/// closed mesh (see [`is_closed_manifold`]); for an open one the value depends on the origin.
///
/// # Panics
/// If a face indexes past the vertices.
pub fn signed_volume(vertices: &[f64], faces: &[[u32; 3]]) -> f64 {
    let mut six_volume = 0.0;
    for f in faces {
        let [a, b, c] = f.map(|i| vertex(vertices, i));
        six_volume += dot(a, cross(b, c));
    }
    six_volume / 6.0
}

/// Area of face `face` (half the norm of its edge cross product), in squared vertex units.
///
/// # Panics
/// If the face indexes past the vertices.
pub fn face_area(vertices: &[f64], face: [u32; 3]) -> f64 {
    let [a, b, c] = face.map(|i| vertex(vertices, i));
    0.5 * norm(cross(sub(b, a), sub(c, a)))
}

/// Euler characteristic `V − E + F` of the surface spanned by `faces` over `num_vertices`
/// vertices (unused vertices count as isolated points). A closed genus-`g` surface has `2 − 2g`
/// per connected component: 2 for one sphere-like body.
pub fn euler_characteristic(num_vertices: usize, faces: &[[u32; 3]]) -> i64 {
    let mut edges: Vec<(u32, u32)> = faces
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .map(|(a, b)| (a.min(b), a.max(b)))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    num_vertices as i64 - edges.len() as i64 + faces.len() as i64
}

/// Number of connected components of the vertex graph of `faces` over `num_vertices` vertices
/// (an unused vertex is a component of its own).
///
/// # Panics
/// If a face indexes at or past `num_vertices`.
pub fn connected_components(num_vertices: usize, faces: &[[u32; 3]]) -> usize {
    // Union-find with path halving; the number of roots is the number of components.
    let mut parent: Vec<usize> = (0..num_vertices).collect();
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for &[a, b, c] in faces {
        for (u, v) in [(a, b), (b, c)] {
            let (ru, rv) = (find(&mut parent, u as usize), find(&mut parent, v as usize));
            if ru != rv {
                parent[ru.max(rv)] = ru.min(rv);
            }
        }
    }
    (0..num_vertices).filter(|&i| find(&mut parent, i) == i).count()
}

/// Axis-aligned bounding box `(min, max)` of the vertices, per axis.
///
/// For no vertices this is `([+∞; 3], [−∞; 3])` (the identity of the min/max fold), so callers
/// can merge boxes without a special case; NaN coordinates are ignored.
pub fn bounding_box(vertices: &[f64]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in vertices.chunks_exact(3) {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    (lo, hi)
}

/// Vertex `i` of a `[V, 3]` array.
fn vertex(vertices: &[f64], i: u32) -> [f64; 3] {
    let i = 3 * i as usize;
    [vertices[i], vertices[i + 1], vertices[i + 2]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unit right-angled tetrahedron with outward (counter-clockwise from outside) faces.
    fn tetrahedron() -> (Vec<f64>, Vec<[u32; 3]>) {
        let v = vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let f = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        (v, f)
    }

    #[test]
    fn tetrahedron_is_closed_with_positive_volume() {
        let (v, f) = tetrahedron();
        assert!(is_closed_manifold(&f));
        assert!((signed_volume(&v, &f) - 1.0 / 6.0).abs() < 1e-15);
        assert_eq!(euler_characteristic(4, &f), 2);
        assert_eq!(connected_components(4, &f), 1);
        assert!((face_area(&v, f[3]) - 3f64.sqrt() / 2.0).abs() < 1e-15);
    }

    #[test]
    fn reversed_winding_gives_negative_volume() {
        let (v, f) = tetrahedron();
        let flipped: Vec<[u32; 3]> = f.iter().map(|&[a, b, c]| [a, c, b]).collect();
        assert!(is_closed_manifold(&flipped));
        assert!((signed_volume(&v, &flipped) + 1.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn open_and_inconsistent_meshes_are_rejected() {
        assert!(!is_closed_manifold(&[[0, 1, 2]]));
        assert!(!is_closed_manifold(&[]));
        let (_, mut f) = tetrahedron();
        f[1] = [0, 3, 1];
        assert!(!is_closed_manifold(&f), "one flipped face breaks consistent winding");
        let (_, f) = tetrahedron();
        assert!(!is_closed_manifold(&f[..3]), "a missing face leaves a boundary");
        let mut doubled = f.clone();
        doubled.extend_from_slice(&f);
        assert!(!is_closed_manifold(&doubled), "edges used by four faces");
        assert!(!is_closed_manifold(&[[0, 0, 1], [0, 1, 0]]), "repeated index");
    }

    #[test]
    fn bounding_box_of_tetrahedron_and_of_nothing() {
        let (v, _) = tetrahedron();
        assert_eq!(bounding_box(&v), ([0.0; 3], [1.0; 3]));
        let (lo, hi) = bounding_box(&[]);
        assert!(lo.iter().all(|x| *x == f64::INFINITY));
        assert!(hi.iter().all(|x| *x == f64::NEG_INFINITY));
    }

    #[test]
    fn two_separate_tetrahedra_are_two_components() {
        let (v, f) = tetrahedron();
        let mut f2 = f.clone();
        f2.extend(f.iter().map(|t| t.map(|i| i + 4)));
        assert!(is_closed_manifold(&f2));
        assert_eq!(connected_components(8, &f2), 2);
        assert_eq!(euler_characteristic(8, &f2), 4);
        let mut v2 = v.clone();
        v2.extend(v.iter().map(|x| x + 2.0));
        assert!((signed_volume(&v2, &f2) - 2.0 / 6.0).abs() < 1e-12);
    }
}
