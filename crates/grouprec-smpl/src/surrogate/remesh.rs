//! Remeshing: decimation, edge flips, tangential smoothing.

use super::*;

/// Largest vertex valence a collapse may create (keeps triangles from becoming slivers).
pub(super) const MAX_VALENCE: usize = 10;

/// An edge-collapse candidate. Ordered so the max-heap pops the smallest cost first; ties are
/// broken by the vertex ids, so the order is total and the result deterministic.
#[derive(Debug, Clone, Copy)]
pub(super) struct Candidate {
    pub(super) cost: f64,
    pub(super) a: u32,
    pub(super) b: u32,
    pub(super) stamp_a: u32,
    pub(super) stamp_b: u32,
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Candidate {}

impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        other.cost.total_cmp(&self.cost).then((other.a, other.b).cmp(&(self.a, self.b)))
    }
}

/// A mutable triangle mesh with vertex → face adjacency, for local remeshing operations that
/// keep it a closed, consistently wound 2-manifold.
#[derive(Debug)]
pub(super) struct Remesher {
    pub(super) pos: Vec<V3>,
    /// Wanted relative edge length at each vertex (1 / part density).
    pub(super) size: Vec<f64>,
    pub(super) faces: Vec<[u32; 3]>,
    pub(super) face_alive: Vec<bool>,
    /// Faces around each vertex (alive ones only); on a closed manifold its length is also
    /// the vertex's valence.
    pub(super) vf: Vec<Vec<u32>>,
    pub(super) alive: Vec<bool>,
    /// Bumped whenever a vertex moves, to recognise stale queue entries.
    pub(super) stamp: Vec<u32>,
    pub(super) alive_count: usize,
    /// Reused neighbour buffers (the remesher's hot loops would otherwise allocate).
    pub(super) scratch: [Vec<u32>; 2],
}

impl Remesher {
    pub(super) fn new(mesh: Mesh, size: Vec<f64>) -> Self {
        let n = mesh.positions.len();
        let mut vf = vec![Vec::new(); n];
        for (f, face) in mesh.faces.iter().enumerate() {
            for &v in face {
                vf[v as usize].push(f as u32);
            }
        }
        Remesher {
            pos: mesh.positions,
            size,
            face_alive: vec![true; mesh.faces.len()],
            faces: mesh.faces,
            vf,
            alive: vec![true; n],
            stamp: vec![0; n],
            alive_count: n,
            scratch: [Vec::new(), Vec::new()],
        }
    }

    /// Sorted neighbours of `v`, written into `out`.
    pub(super) fn neighbours_into(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        for &f in &self.vf[v as usize] {
            out.extend(self.faces[f as usize].iter().filter(|&&x| x != v));
        }
        out.sort_unstable();
        out.dedup();
    }

    pub(super) fn adjacent(&self, a: u32, b: u32) -> bool {
        self.vf[a as usize].iter().any(|&f| self.faces[f as usize].contains(&b))
    }

    /// The two faces of edge `(a, b)`: first the one traversing it `a → b`, then `b → a`.
    pub(super) fn edge_faces(&self, a: u32, b: u32) -> Option<(u32, u32)> {
        let (mut forward, mut backward) = (None, None);
        for &f in &self.vf[a as usize] {
            let face = self.faces[f as usize];
            for k in 0..3 {
                if face[k] == a && face[(k + 1) % 3] == b {
                    forward = Some(f);
                } else if face[k] == b && face[(k + 1) % 3] == a {
                    backward = Some(f);
                }
            }
        }
        forward.zip(backward)
    }

    /// The vertex of face `f` that is neither `a` nor `b`.
    pub(super) fn third(&self, f: u32, a: u32, b: u32) -> u32 {
        self.faces[f as usize].into_iter().find(|&x| x != a && x != b).unwrap_or(a)
    }

    pub(super) fn face_normal(&self, face: [u32; 3]) -> V3 {
        let [p, q, r] = face.map(|i| self.pos[i as usize]);
        cross(sub(q, p), sub(r, p))
    }

    pub(super) fn candidate(&self, a: u32, b: u32) -> Candidate {
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        let size = 0.5 * (self.size[a as usize] + self.size[b as usize]);
        let (a, b) = (a.min(b), a.max(b));
        Candidate {
            cost: dist(pa, pb) / size,
            a,
            b,
            stamp_a: self.stamp[a as usize],
            stamp_b: self.stamp[b as usize],
        }
    }

    /// Collapses edge `(a, b)` into its midpoint if that keeps the mesh a well-shaped closed
    /// 2-manifold; returns whether it did.
    pub(super) fn try_collapse(&mut self, a: u32, b: u32) -> bool {
        let [mut na, mut nb] = std::mem::take(&mut self.scratch);
        self.neighbours_into(a, &mut na);
        self.neighbours_into(b, &mut nb);
        let ok = self.collapse_allowed(a, b, &na, &nb);
        self.scratch = [na, nb];
        match ok {
            Some((p, fab)) => {
                self.commit_collapse(a, b, p, fab);
                true
            }
            None => false,
        }
    }

    /// The merged position and the two faces to delete, if collapsing `(a, b)` is allowed.
    pub(super) fn collapse_allowed(
        &self,
        a: u32,
        b: u32,
        na: &[u32],
        nb: &[u32],
    ) -> Option<(V3, [u32; 2])> {
        let (f1, f2) = self.edge_faces(a, b)?;
        let (c, d) = (self.third(f1, a, b), self.third(f2, a, b));
        // Link condition: the only common neighbours are the two opposite vertices; otherwise
        // the collapse would glue two sheets together (a non-manifold edge).
        let mut common = na.iter().filter(|x| nb.binary_search(x).is_ok());
        let cd = (c.min(d), c.max(d));
        if c == d
            || (common.next(), common.next(), common.next()) != (Some(&cd.0), Some(&cd.1), None)
        {
            return None;
        }
        // The opposite vertices each lose one neighbour; at valence 3 they would end up on a
        // doubled (degenerate) triangle.
        if self.vf[c as usize].len() < 4 || self.vf[d as usize].len() < 4 {
            return None;
        }
        let valence = na.len() + nb.len() - 4;
        if !(3..=MAX_VALENCE).contains(&valence) {
            return None;
        }
        let p = lerp(self.pos[a as usize], self.pos[b as usize], 0.5);
        let around = || self.vf[a as usize].iter().chain(&self.vf[b as usize]).copied();
        // Reference orientation of the neighbourhood: the area-weighted normal of the faces
        // around the edge (robust to individual degenerate faces, which weigh nothing).
        let reference =
            around().fold([0.0; 3], |n, f| add(n, self.face_normal(self.faces[f as usize])));
        let ref_len = norm(reference);
        for f in around().filter(|&f| f != f1 && f != f2) {
            let old = self.faces[f as usize];
            let tri = old.map(|i| if i == a || i == b { p } else { self.pos[i as usize] });
            let n_new = cross(sub(tri[1], tri[0]), sub(tri[2], tri[0]));
            let len_new = norm(n_new);
            // No sliver, no fold against the neighbourhood, no flipped face.
            if len_new < 1e-12
                || dot(n_new, reference) < 0.3 * len_new * ref_len
                || dot(n_new, self.face_normal(old)) < 0.0
            {
                return None;
            }
        }
        Some((p, [f1, f2]))
    }

    pub(super) fn commit_collapse(&mut self, a: u32, b: u32, p: V3, fab: [u32; 2]) {
        for f in fab {
            self.face_alive[f as usize] = false;
            for v in self.faces[f as usize] {
                self.vf[v as usize].retain(|&g| g != f);
            }
        }
        let moved = std::mem::take(&mut self.vf[b as usize]);
        for &f in &moved {
            for x in self.faces[f as usize].iter_mut() {
                if *x == b {
                    *x = a;
                }
            }
        }
        self.vf[a as usize].extend(moved);
        self.alive[b as usize] = false;
        self.alive_count -= 1;
        self.pos[a as usize] = p;
        self.size[a as usize] = 0.5 * (self.size[a as usize] + self.size[b as usize]);
        self.stamp[a as usize] += 1;
    }

    /// Collapses the shortest (size-weighted) edges until `target` vertices remain or no
    /// collapse is allowed any more.
    pub(super) fn decimate(&mut self, target: usize) {
        let mut nbrs = Vec::new();
        loop {
            let before = self.alive_count;
            let mut edges = Vec::new();
            for (f, face) in self.faces.iter().enumerate() {
                if !self.face_alive[f] {
                    continue;
                }
                for k in 0..3 {
                    let (a, b) = (face[k], face[(k + 1) % 3]);
                    // Each edge is in two faces, once in each direction: queue it once.
                    if a < b {
                        edges.push(self.candidate(a, b));
                    }
                }
            }
            let mut heap = BinaryHeap::from(edges);
            while self.alive_count > target {
                let Some(c) = heap.pop() else { break };
                let (a, b) = (c.a as usize, c.b as usize);
                if !self.alive[a]
                    || !self.alive[b]
                    || self.stamp[a] != c.stamp_a
                    || self.stamp[b] != c.stamp_b
                {
                    continue;
                }
                if self.try_collapse(c.a, c.b) {
                    self.neighbours_into(c.a, &mut nbrs);
                    for &n in &nbrs {
                        heap.push(self.candidate(c.a, n));
                    }
                }
            }
            // A refused collapse is dropped from the queue; once the neighbourhood has changed
            // it may be allowed, so rescan until the target or a pass without progress.
            if self.alive_count <= target || self.alive_count == before {
                break;
            }
        }
    }

    /// Flips edges where that brings the four vertices' valences closer to 6 (regular
    /// triangulations have well-shaped triangles), only between nearly coplanar faces.
    /// Returns the number of flips.
    pub(super) fn flip_pass(&mut self) -> usize {
        let mut flips = 0;
        for f in 0..self.faces.len() {
            if !self.face_alive[f] {
                continue;
            }
            for k in 0..3 {
                let face = self.faces[f];
                let (a, b) = (face[k], face[(k + 1) % 3]);
                let Some((f1, f2)) = self.edge_faces(a, b) else { continue };
                let (c, d) = (self.third(f1, a, b), self.third(f2, a, b));
                if c == d || self.adjacent(c, d) {
                    continue;
                }
                let [va, vb, vc, vd] = [a, b, c, d].map(|v| self.vf[v as usize].len() as i64);
                if va <= 3 || vb <= 3 {
                    continue;
                }
                let dev = |x: i64| (x - 6).abs();
                let before = dev(va) + dev(vb) + dev(vc) + dev(vd);
                let after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
                if after >= before {
                    continue;
                }
                // Quad a → d → b → c: replace diagonal a–b by d–c.
                let (n1, n2) = (self.face_normal([a, b, c]), self.face_normal([b, a, d]));
                let (m1, m2) = (self.face_normal([a, d, c]), self.face_normal([d, b, c]));
                let sum = add(n1, n2);
                let coplanar = dot(n1, n2) > 0.9 * norm(n1) * norm(n2);
                let unfolded = dot(m1, sum) > 0.0
                    && dot(m2, sum) > 0.0
                    && dot(m1, m2) > 0.8 * norm(m1) * norm(m2)
                    && norm(m1) > 1e-12
                    && norm(m2) > 1e-12;
                if !(coplanar && unfolded) {
                    continue;
                }
                self.faces[f1 as usize] = [a, d, c];
                self.faces[f2 as usize] = [d, b, c];
                self.vf[a as usize].retain(|&g| g != f2);
                self.vf[b as usize].retain(|&g| g != f1);
                self.vf[c as usize].push(f2);
                self.vf[d as usize].push(f1);
                flips += 1;
            }
        }
        flips
    }

    /// The alive part as a compact mesh (vertices keep their relative order).
    pub(super) fn into_mesh(self) -> Mesh {
        let mut remap = vec![u32::MAX; self.pos.len()];
        let mut positions = Vec::with_capacity(self.alive_count);
        for (v, p) in self.pos.iter().enumerate() {
            if self.alive[v] {
                remap[v] = positions.len() as u32;
                positions.push(*p);
            }
        }
        let faces = self
            .faces
            .iter()
            .zip(&self.face_alive)
            .filter(|(_, alive)| **alive)
            .map(|(f, _)| f.map(|i| remap[i as usize]))
            .collect();
        Mesh { positions, faces }
    }
}

/// Jacobi steps of tangential Laplacian smoothing, each vertex re-projected onto the implicit
/// surface: evens out the sampling without changing the shape (or the connectivity).
pub(super) fn smooth(mesh: &mut Mesh, body: &Body, steps: usize, lambda: f64) {
    let nbrs = vertex_neighbours(mesh);
    let mut vf = vec![Vec::new(); mesh.positions.len()];
    for (f, face) in mesh.faces.iter().enumerate() {
        for &v in face {
            vf[v as usize].push(f);
        }
    }
    for _ in 0..steps {
        let pos = &mesh.positions;
        let next: Vec<V3> = (0..pos.len())
            .map(|v| {
                let p = pos[v];
                let sum = nbrs[v].iter().fold([0.0; 3], |s, &n| add(s, pos[n as usize]));
                let mut delta = sub(scale(sum, 1.0 / nbrs[v].len() as f64), p);
                let normal = vf[v].iter().fold([0.0; 3], |s, &f| {
                    let [a, b, c] = mesh.faces[f].map(|i| pos[i as usize]);
                    add(s, cross(sub(b, a), sub(c, a)))
                });
                let n2 = dot(normal, normal);
                if n2 > 0.0 {
                    delta = sub(delta, scale(normal, dot(delta, normal) / n2));
                }
                body.project(add(p, scale(delta, lambda)))
            })
            .collect();
        mesh.positions = next;
    }
}

/// Polygonises and remeshes the body to [`SURROGATE_NUM_VERTICES`] vertices.
pub(super) fn build_mesh(body: &Body) -> Mesh {
    let raw = marching_tetrahedra(body, GRID_STEP);
    let size = raw.positions.iter().map(|&p| 1.0 / body.part_at(p).density).collect();
    let mut r = Remesher::new(raw, size);
    r.decimate(SURROGATE_NUM_VERTICES);
    for _ in 0..4 {
        if r.flip_pass() == 0 {
            break;
        }
    }
    let mut mesh = r.into_mesh();
    smooth(&mut mesh, body, 4, 0.5);
    mesh
}

/// Sorted neighbour lists of a mesh's vertices.
pub(super) fn vertex_neighbours(mesh: &Mesh) -> Vec<Vec<u32>> {
    let mut nbrs = vec![Vec::new(); mesh.positions.len()];
    for &[a, b, c] in &mesh.faces {
        for (x, y) in [(a, b), (b, c), (c, a)] {
            nbrs[x as usize].push(y);
            nbrs[y as usize].push(x);
        }
    }
    for n in &mut nbrs {
        n.sort_unstable();
        n.dedup();
    }
    nbrs
}
