//! Small vector algebra on [f64; 3].

pub(super) type V3 = [f64; 3];

pub(super) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(super) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(super) fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub(super) fn mul(a: V3, b: V3) -> V3 {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

pub(super) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(super) fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub(super) fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

pub(super) fn dist(a: V3, b: V3) -> f64 {
    norm(sub(a, b))
}

/// `a + t (b − a)`.
pub(super) fn lerp(a: V3, b: V3, t: f64) -> V3 {
    add(a, scale(sub(b, a), t))
}

/// Mirror through the sagittal plane (left ↔ right).
pub(super) fn mirror(a: V3) -> V3 {
    [-a[0], a[1], a[2]]
}

/// Parameter of the point of segment `a→b` closest to `p`, clamped to `[0, 1]`.
pub(super) fn segment_param(p: V3, a: V3, b: V3) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    if len2 <= 0.0 { 0.0 } else { (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0) }
}

/// The joint on the other side of the body (identity for joints on the midline).
pub(super) fn mirror_joint(j: usize) -> usize {
    match j {
        1 | 4 | 7 | 10 | 13 | 16 | 18 | 20 | 22 => j + 1,
        2 | 5 | 8 | 11 | 14 | 17 | 19 | 21 | 23 => j - 1,
        _ => j,
    }
}

/// Solves the symmetric 3×3 system `m x = b` by Cramer's rule; `None` when (nearly) singular.
pub(super) fn solve3(m: [V3; 3], b: V3) -> Option<V3> {
    let det = dot(m[0], cross(m[1], m[2]));
    let scale_ref = norm(m[0]) * norm(m[1]) * norm(m[2]);
    // Also rejects a NaN determinant.
    if det.is_nan() || det.abs() <= 1e-14 * scale_ref {
        return None;
    }
    // Columns equal rows for a symmetric matrix, so replacing row k replaces column k.
    let x0 = dot(b, cross(m[1], m[2])) / det;
    let x1 = dot(m[0], cross(b, m[2])) / det;
    let x2 = dot(m[0], cross(m[1], b)) / det;
    Some([x0, x1, x2])
}
