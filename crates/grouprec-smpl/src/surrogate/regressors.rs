//! Regressors.

use super::*;

/// How a regressed keypoint is defined on the surrogate.
#[derive(Debug, Clone, Copy)]
pub(super) enum Landmark {
    /// An interior point, reproduced exactly by a weighting of the vertices around it.
    Joint(V3),
    /// Where the ray from `from` (inside the body) along `dir` leaves the surface.
    Surface { from: V3, dir: V3 },
    /// The topmost vertex (the official Halpe regressor's head top is a single vertex too).
    Top,
}

pub(super) const fn joint(j: usize) -> Landmark {
    Landmark::Joint(SURROGATE_REST_JOINTS[j])
}

/// Ray directions for [`Landmark::Surface`].
pub(super) const FORWARD: V3 = [0.0, 0.0, 1.0];
pub(super) const BACKWARD: V3 = [0.0, 0.0, -1.0];
pub(super) const LEFTWARD: V3 = [1.0, 0.0, 0.0];
pub(super) const RIGHTWARD: V3 = [-1.0, 0.0, 0.0];

pub(super) const fn ray(from: V3, dir: V3) -> Landmark {
    Landmark::Surface { from, dir }
}

/// Halpe-26 keypoints, in Halpe's order.
pub(super) const HALPE_LANDMARKS: [Landmark; HALPE_NUM_JOINTS] = [
    ray([0.0, 0.405, 0.0], FORWARD),       // 0 nose
    ray([0.032, 0.43, 0.0], FORWARD),      // 1 left eye
    ray([-0.032, 0.43, 0.0], FORWARD),     // 2 right eye
    ray([0.0, 0.42, 0.0], LEFTWARD),       // 3 left ear
    ray([0.0, 0.42, 0.0], RIGHTWARD),      // 4 right ear
    joint(16),                             // 5 left shoulder
    joint(17),                             // 6 right shoulder
    joint(18),                             // 7 left elbow
    joint(19),                             // 8 right elbow
    joint(20),                             // 9 left wrist
    joint(21),                             // 10 right wrist
    Landmark::Joint([0.09, -0.32, 0.02]),  // 11 left hip (COCO hips: wider and lower than SMPL's)
    Landmark::Joint([-0.09, -0.32, 0.02]), // 12 right hip
    joint(4),                              // 13 left knee
    joint(5),                              // 14 right knee
    joint(7),                              // 15 left ankle
    joint(8),                              // 16 right ankle
    Landmark::Top,                         // 17 head top
    Landmark::Joint([0.0, 0.26, -0.015]),  // 18 neck (base of the neck, between the shoulders)
    Landmark::Joint([0.0, -0.32, 0.02]),   // 19 hip centre
    ray([0.085, -1.14, 0.09], FORWARD),    // 20 left big toe (the inner side of the foot)
    ray([-0.085, -1.14, 0.09], FORWARD),   // 21 right big toe
    ray([0.128, -1.145, 0.08], FORWARD),   // 22 left small toe
    ray([-0.128, -1.145, 0.08], FORWARD),  // 23 right small toe
    ray([0.09, -1.13, -0.01], BACKWARD),   // 24 left heel
    ray([-0.09, -1.13, -0.01], BACKWARD),  // 25 right heel
];

/// Human3.6M-17 joints, in H36M's order. Its hips sit a little wider and lower than SMPL's.
pub(super) const H36M_LANDMARKS: [Landmark; H36M_NUM_JOINTS] = [
    Landmark::Joint([0.0, -0.3, 0.02]),    // 0 pelvis
    Landmark::Joint([-0.095, -0.3, 0.02]), // 1 right hip
    joint(5),                              // 2 right knee
    joint(8),                              // 3 right ankle
    Landmark::Joint([0.095, -0.3, 0.02]),  // 4 left hip
    joint(4),                              // 5 left knee
    joint(7),                              // 6 left ankle
    Landmark::Joint([0.0, 0.0, 0.0]),      // 7 spine
    Landmark::Joint([0.0, 0.24, -0.01]),   // 8 thorax
    Landmark::Joint([0.0, 0.36, 0.06]),    // 9 neck/nose
    Landmark::Joint([0.0, 0.47, 0.02]),    // 10 head
    joint(16),                             // 11 left shoulder
    joint(18),                             // 12 left elbow
    joint(20),                             // 13 left wrist
    joint(17),                             // 14 right shoulder
    joint(19),                             // 15 right elbow
    joint(21),                             // 16 right wrist
];

/// Writes sparse `(vertex, weight)` pairs into a dense regressor row.
pub(super) fn write_row(row: &mut [f64], entries: &[(usize, f64)]) {
    for &(i, w) in entries {
        row[i] += w;
    }
}

/// `[J, V]` regressor of `landmarks` on `mesh`.
pub(super) fn landmark_regressor(landmarks: &[Landmark], mesh: &Mesh) -> Vec<f64> {
    let v = mesh.positions.len();
    let mut out = vec![0.0; landmarks.len() * v];
    for (j, lm) in landmarks.iter().enumerate() {
        let entries = match *lm {
            Landmark::Joint(target) => fit_interior(&mesh.positions, target),
            Landmark::Surface { from, dir } => surface_point(mesh, from, dir),
            Landmark::Top => {
                let top = (0..v).fold(0, |best, i| {
                    if mesh.positions[i][1] > mesh.positions[best][1] { i } else { best }
                });
                vec![(top, 1.0)]
            }
        };
        write_row(&mut out[j * v..(j + 1) * v], &entries);
    }
    out
}

/// Non-negative weights summing to 1 over the vertices around `target` whose weighted mean is
/// `target` (to rounding).
///
/// Starts from a smooth radial kernel over the vertices within a radius a little larger than
/// the distance to the nearest vertex (a ring of skin around an interior joint), then tilts it
/// multiplicatively towards the target (see [`tilt`]). If the target is not surrounded by the
/// selected vertices, the radius grows.
pub(super) fn fit_interior(vertices: &[V3], target: V3) -> Vec<(usize, f64)> {
    let nearest = vertices.iter().map(|&p| dist(p, target)).fold(f64::INFINITY, f64::min);
    let mut radius = (1.6 * nearest).max(nearest + 0.03);
    for _ in 0..10 {
        let mut sel = Vec::new();
        let mut kernel = Vec::new();
        for (i, &p) in vertices.iter().enumerate() {
            let u = dist(p, target) / radius;
            if u < 1.0 {
                sel.push(i);
                kernel.push((1.0 - u * u) * (1.0 - u * u));
            }
        }
        let points: Vec<V3> = sel.iter().map(|&i| vertices[i]).collect();
        if let Some(w) = tilt(&points, kernel, target) {
            return sel.into_iter().zip(w).filter(|(_, w)| *w > 0.0).collect();
        }
        radius *= 1.3;
    }
    // Unreachable for points inside the body (every joint is); keep a sane answer anyway.
    let nearest_vertex = (0..vertices.len()).fold(0, |best, i| {
        if dist(vertices[i], target) < dist(vertices[best], target) { i } else { best }
    });
    vec![(nearest_vertex, 1.0)]
}

/// Reweights `w` (positive) over `points` so that `Σ w p = target`, `Σ w = 1`, `w > 0`.
///
/// Each step multiplies the weights by the affine factor `1 + λ·(p − m)` (`m` the current
/// mean): it keeps the sum, and `λ = C⁻¹ (target − m)` (`C` the weighted covariance) moves the
/// mean exactly onto the target. When that would make a factor small or negative the step is
/// shortened so every factor stays ≥ ½ — a damped Newton step of maximum-entropy tilting,
/// using only arithmetic. Fails (`None`) when the target is not strictly inside the points'
/// convex hull.
pub(super) fn tilt(points: &[V3], mut w: Vec<f64>, target: V3) -> Option<Vec<f64>> {
    if points.len() < 4 {
        return None;
    }
    let total: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= total);
    for _ in 0..200 {
        let mut m = [0.0; 3];
        for (p, x) in points.iter().zip(&w) {
            m = add(m, scale(*p, *x));
        }
        let residual = sub(target, m);
        if norm(residual) < 1e-10 {
            return Some(w);
        }
        let mut cov = [[0.0; 3]; 3];
        for (p, x) in points.iter().zip(&w) {
            let q = sub(*p, m);
            for r in 0..3 {
                for c in 0..3 {
                    cov[r][c] += x * q[r] * q[c];
                }
            }
        }
        let lambda = solve3(cov, residual)?;
        let lowest = points.iter().map(|p| dot(lambda, sub(*p, m))).fold(0.0, f64::min);
        let step = if 1.0 + lowest >= 0.1 { 1.0 } else { 0.5 / -lowest };
        for (p, x) in points.iter().zip(w.iter_mut()) {
            *x *= 1.0 + step * dot(lambda, sub(*p, m));
        }
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= total);
    }
    None
}

/// Barycentric weights of the point where the ray `from + t dir` (t > 0) first meets the mesh
/// (Möller–Trumbore); the nearest vertex to `from` if it meets nothing.
pub(super) fn surface_point(mesh: &Mesh, from: V3, dir: V3) -> Vec<(usize, f64)> {
    let mut best: Option<(f64, [u32; 3], V3)> = None;
    for &f in &mesh.faces {
        let [p0, p1, p2] = f.map(|i| mesh.positions[i as usize]);
        let (e1, e2) = (sub(p1, p0), sub(p2, p0));
        let pv = cross(dir, e2);
        let det = dot(e1, pv);
        if det.abs() < 1e-14 {
            continue;
        }
        let tv = sub(from, p0);
        let u = dot(tv, pv) / det;
        let qv = cross(tv, e1);
        let v = dot(dir, qv) / det;
        if u < 0.0 || v < 0.0 || u + v > 1.0 {
            continue;
        }
        let t = dot(e2, qv) / det;
        if t > 1e-9 && best.is_none_or(|(bt, _, _)| t < bt) {
            best = Some((t, f, [1.0 - u - v, u, v]));
        }
    }
    match best {
        Some((_, f, bary)) => {
            let bary = bary.map(|x| x.max(0.0));
            let sum = bary[0] + bary[1] + bary[2];
            (0..3).map(|k| (f[k] as usize, bary[k] / sum)).collect()
        }
        None => fit_nearest(&mesh.positions, from),
    }
}

pub(super) fn fit_nearest(vertices: &[V3], p: V3) -> Vec<(usize, f64)> {
    let best = (0..vertices.len())
        .fold(0, |b, i| if dist(vertices[i], p) < dist(vertices[b], p) { i } else { b });
    vec![(best, 1.0)]
}
