//! The implicit body.

use super::*;

/// Field value outside every part's influence box (the field is clamped to at most this).
pub(super) const FAR: f64 = 0.035;

/// Distance from the zero set (metres) at which a projected point is considered on it.
pub(super) const PROJECTION_TOLERANCE: f64 = 1e-8;

/// Geometry of one body part.
#[derive(Debug, Clone, Copy)]
pub(super) enum Shape {
    /// Union of spheres whose centre runs from `a` to `b` and radius from `ra` to `rb`.
    Capsule { a: V3, b: V3, ra: f64, rb: f64 },
    /// Axis-aligned ellipsoid with centre `c` and semi-axes `r`.
    Ellipsoid { c: V3, r: V3 },
}

impl Shape {
    /// Approximate signed distance (negative inside, about unit gradient near the surface).
    pub(super) fn distance(&self, p: V3) -> f64 {
        match *self {
            Shape::Capsule { a, b, ra, rb } => {
                let t = segment_param(p, a, b);
                dist(p, lerp(a, b, t)) - (ra + t * (rb - ra))
            }
            Shape::Ellipsoid { c, r } => {
                // Quílez's bound: k0 (k0 − 1) / k1 is exact on the surface and close nearby.
                let q = sub(p, c);
                let k0 = norm([q[0] / r[0], q[1] / r[1], q[2] / r[2]]);
                let k1 = norm([q[0] / (r[0] * r[0]), q[1] / (r[1] * r[1]), q[2] / (r[2] * r[2])]);
                if k1 <= 1e-12 { -r[0].min(r[1]).min(r[2]) } else { k0 * (k0 - 1.0) / k1 }
            }
        }
    }

    /// Axis-aligned bounding box of the solid.
    pub(super) fn bounds(&self) -> (V3, V3) {
        match *self {
            Shape::Capsule { a, b, ra, rb } => {
                let lo = [0, 1, 2].map(|k| (a[k] - ra).min(b[k] - rb));
                let hi = [0, 1, 2].map(|k| (a[k] + ra).max(b[k] + rb));
                (lo, hi)
            }
            Shape::Ellipsoid { c, r } => (sub(c, r), add(c, r)),
        }
    }

    pub(super) fn mirrored(&self) -> Shape {
        match *self {
            Shape::Capsule { a, b, ra, rb } => {
                Shape::Capsule { a: mirror(a), b: mirror(b), ra, rb }
            }
            Shape::Ellipsoid { c, r } => Shape::Ellipsoid { c: mirror(c), r },
        }
    }
}

/// One body part: its shape, how softly it merges into the parts before it, and which joint
/// moves it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Part {
    pub(super) shape: Shape,
    /// Smooth-min radius of the blend with the union of the previous parts (metres).
    pub(super) blend: f64,
    /// Joint that owns (skins) this part's surface.
    pub(super) joint: usize,
    /// Optional split of the part between two joints: points beyond `at` along `axis` (beyond
    /// meaning `> at` for `at ≥ 0`, `< at` for `at < 0`) belong to `joint` instead.
    pub(super) split: Option<(usize, f64, usize)>,
    /// Relative mesh density wanted on this part (1 = body average).
    pub(super) density: f64,
    /// Influence box: outside it the part cannot change the field.
    pub(super) lo: V3,
    pub(super) hi: V3,
}

impl Part {
    pub(super) fn new(shape: Shape, blend: f64, joint: usize) -> Self {
        let (lo, hi) = shape.bounds();
        // Outside this margin the part's distance exceeds FAR + blend, so the smooth minimum
        // with the accumulated field (≤ FAR) is unaffected: skipping it is exact.
        let m = FAR + blend + 0.005;
        Part {
            shape,
            blend,
            joint,
            split: None,
            density: 1.0,
            lo: lo.map(|x| x - m),
            hi: hi.map(|x| x + m),
        }
    }

    pub(super) fn split(mut self, axis: usize, at: f64, joint: usize) -> Self {
        self.split = Some((axis, at, joint));
        self
    }

    pub(super) fn density(mut self, density: f64) -> Self {
        self.density = density;
        self
    }

    pub(super) fn mirrored(&self) -> Part {
        let split = self
            .split
            .map(|(axis, at, j)| (axis, if axis == 0 { -at } else { at }, mirror_joint(j)));
        Part {
            split,
            joint: mirror_joint(self.joint),
            ..Part::new(self.shape.mirrored(), self.blend, 0)
        }
        .density(self.density)
    }

    pub(super) fn contains_box(&self, p: V3) -> bool {
        (0..3).all(|k| p[k] >= self.lo[k] && p[k] <= self.hi[k])
    }

    /// Joint owning point `p` of this part.
    pub(super) fn owner(&self, p: V3) -> usize {
        match self.split {
            Some((axis, at, j)) if (at >= 0.0 && p[axis] > at) || (at < 0.0 && p[axis] < at) => j,
            _ => self.joint,
        }
    }
}

/// Polynomial smooth minimum (C¹): equals `min(a, b)` when they differ by more than `k`.
pub(super) fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

/// The implicit body: negative inside, positive outside, zero on the skin.
#[derive(Debug, Clone)]
pub(super) struct Body {
    pub(super) parts: Vec<Part>,
}

impl Body {
    /// The designed body, about 1.70 m, built around [`SURROGATE_REST_JOINTS`].
    pub(super) fn new() -> Self {
        use Shape::{Capsule, Ellipsoid};
        let cap = |a: V3, b: V3, ra: f64, rb: f64| Capsule { a, b, ra, rb };
        let ell = |c: V3, r: V3| Ellipsoid { c, r };
        // `Part::new(shape, blend radius, owning joint)`; metres. Midline parts first, in
        // blending order (each blends with the union of those before it).
        let mut parts = vec![
            // Hips, lower belly, upper belly, chest: a stack of ellipsoids, narrower at the
            // waist.
            Part::new(ell([0.0, -0.245, 0.0], [0.168, 0.12, 0.115]), 0.04, 0),
            Part::new(ell([0.0, -0.095, 0.005], [0.143, 0.13, 0.105]), 0.05, 3),
            Part::new(ell([0.0, 0.035, 0.005], [0.143, 0.12, 0.106]), 0.05, 6),
            Part::new(ell([0.0, 0.15, 0.008], [0.165, 0.13, 0.115]), 0.05, 9),
            // Neck.
            Part::new(cap([0.0, 0.255, -0.015], [0.0, 0.39, 0.0], 0.058, 0.052), 0.03, 12),
            // Skull, jaw and nose, meshed more finely than the body.
            Part::new(ell([0.0, 0.43, 0.015], [0.078, 0.11, 0.097]), 0.03, 15).density(1.5),
            Part::new(ell([0.0, 0.355, 0.04], [0.055, 0.042, 0.06]), 0.02, 15).density(1.5),
            Part::new(ell([0.0, 0.405, 0.104], [0.014, 0.024, 0.022]), 0.012, 15).density(1.5),
        ];
        // Left-side parts; the right side is their mirror image.
        let left = [
            // Shoulder girdle, from the neck base to the shoulder.
            Part::new(cap([0.03, 0.232, -0.025], [0.16, 0.236, -0.022], 0.062, 0.054), 0.04, 13),
            // Upper arm and biceps.
            Part::new(cap([0.172, 0.236, -0.018], [0.433, 0.216, -0.033], 0.051, 0.037), 0.03, 16),
            Part::new(ell([0.29, 0.228, -0.025], [0.11, 0.047, 0.046]), 0.02, 16),
            // Forearm and its muscle bulge near the elbow.
            Part::new(cap([0.433, 0.216, -0.033], [0.69, 0.222, -0.035], 0.037, 0.027), 0.02, 18),
            Part::new(ell([0.51, 0.219, -0.034], [0.10, 0.04, 0.043]), 0.02, 18),
            // Hand, palm down: a flat mitten; past the knuckles it is the fingers (joint 22).
            Part::new(ell([0.775, 0.214, -0.035], [0.096, 0.025, 0.047]), 0.02, 20)
                .split(0, 0.772, 22)
                .density(1.4),
            // Buttock.
            Part::new(ell([0.075, -0.3, -0.045], [0.085, 0.085, 0.08]), 0.03, 0),
            // Thigh, shin and calf.
            Part::new(cap([0.085, -0.33, 0.01], [0.104, -0.69, 0.015], 0.088, 0.055), 0.035, 1),
            Part::new(cap([0.104, -0.69, 0.015], [0.087, -1.085, -0.03], 0.052, 0.033), 0.03, 4),
            Part::new(ell([0.1, -0.82, -0.02], [0.052, 0.13, 0.057]), 0.03, 4),
            // Foot (toes past the ball of the foot belong to joint 10) and heel.
            Part::new(ell([0.102, -1.122, 0.045], [0.048, 0.043, 0.13]), 0.03, 7)
                .split(2, 0.09, 10)
                .density(1.3),
            Part::new(ell([0.09, -1.125, -0.045], [0.038, 0.04, 0.04]), 0.03, 7).density(1.3),
        ];
        for p in left {
            parts.push(p);
            parts.push(p.mirrored());
        }
        Body { parts }
    }

    /// The field at `p`, clamped to at most [`FAR`].
    pub(super) fn field(&self, p: V3) -> f64 {
        let mut acc = FAR;
        for part in &self.parts {
            if part.contains_box(p) {
                acc = smin(acc, part.shape.distance(p), part.blend);
            }
        }
        acc
    }

    /// Central-difference gradient of the field.
    pub(super) fn gradient(&self, p: V3) -> V3 {
        const H: f64 = 1e-5;
        [0, 1, 2].map(|k| {
            let (mut lo, mut hi) = (p, p);
            lo[k] -= H;
            hi[k] += H;
            (self.field(hi) - self.field(lo)) / (2.0 * H)
        })
    }

    /// Projects `p` onto the zero set: Newton steps along the gradient at `p` (the gradient is
    /// evaluated once; points start within a few millimetres of the surface, where it barely
    /// changes, so this converges to well under a micrometre in two or three steps).
    pub(super) fn project(&self, mut p: V3) -> V3 {
        let mut f = self.field(p);
        if f.abs() < PROJECTION_TOLERANCE {
            return p;
        }
        let g = self.gradient(p);
        let g2 = dot(g, g);
        if g2 < 1e-6 {
            return p;
        }
        for _ in 0..8 {
            p = sub(p, scale(g, f / g2));
            f = self.field(p);
            if f.abs() < PROJECTION_TOLERANCE {
                break;
            }
        }
        p
    }

    /// The part whose own surface is nearest to `p` (the part `p` lies on).
    pub(super) fn part_at(&self, p: V3) -> &Part {
        let mut best = &self.parts[0];
        let mut best_d = f64::INFINITY;
        for part in &self.parts {
            let d = part.shape.distance(p);
            if d < best_d {
                best_d = d;
                best = part;
            }
        }
        best
    }

    /// Bounding box of all parts.
    pub(super) fn bounds(&self) -> (V3, V3) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for part in &self.parts {
            let (l, h) = part.shape.bounds();
            for k in 0..3 {
                lo[k] = lo[k].min(l[k]);
                hi[k] = hi[k].max(h[k]);
            }
        }
        (lo, hi)
    }
}
