//! Pinhole camera in the official demo's convention, and the side/top views built from it.
//!
//! Camera space: origin at the optical centre, +z forward (into the picture), +x right, +y
//! **down**. A camera-space point `(x, y, z)` lands at pixel coordinates
//! `u = fx·x/z + cx`, `v = fy·y/z + cy`, where `(u, v) = (0, 0)` is the top-left corner of the
//! top-left pixel (its centre is `(0.5, 0.5)`). The demo uses `cx = W/2`, `cy = H/2`
//! ([`Camera::pinhole`]).
//!
//! World points reach camera space through a rigid [`Pose`] (`p_cam = R·p + t`); for the demo's
//! front view the pose is the identity (the network predicts camera-space meshes).

use crate::Error;

/// Default near-plane distance, metres: anything closer than 1 cm is not drawn.
pub const DEFAULT_NEAR: f32 = 0.01;

/// Share of the image (about the principal point) the side and top views fill with the crowd.
const VIEW_FILL: f32 = 0.9;

/// Focal lengths, principal point (pixels) and image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Horizontal focal length, pixels.
    pub fx: f32,
    /// Vertical focal length, pixels.
    pub fy: f32,
    /// Principal point, x (pixels from the left edge).
    pub cx: f32,
    /// Principal point, y (pixels from the top edge).
    pub cy: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// Rigid world→camera transform: `p_cam = rotation · p + translation` (rotation row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Row-major rotation matrix; row `i` is camera axis `i` written in world coordinates.
    pub rotation: [[f32; 3]; 3],
    /// Translation, metres (camera space).
    pub translation: [f32; 3],
}

impl Pose {
    /// World space is camera space.
    pub const IDENTITY: Pose = Pose {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0; 3],
    };

    /// `rotation · p + translation`.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }

    /// The pose that applies `self` first, then `next`.
    pub fn then(&self, next: &Pose) -> Pose {
        let a = &next.rotation;
        let b = &self.rotation;
        let mut rotation = [[0.0; 3]; 3];
        for (i, row) in rotation.iter_mut().enumerate() {
            for (j, r) in row.iter_mut().enumerate() {
                *r = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
            }
        }
        let rt = next.apply(self.translation);
        Pose { rotation, translation: rt }
    }
}

/// A pinhole camera: intrinsics, a world→camera pose and a near plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Focal lengths, principal point and image size.
    pub intrinsics: Intrinsics,
    /// World→camera transform.
    pub pose: Pose,
    /// Points with camera-space `z <= near` are not projected (and triangles are clipped there).
    pub near: f32,
}

impl Camera {
    /// The demo's camera: focal `focal` for both axes, principal point at the image centre
    /// `(width/2, height/2)`, identity pose, [`DEFAULT_NEAR`].
    pub fn pinhole(focal: f32, width: u32, height: u32) -> Self {
        Self {
            intrinsics: Intrinsics {
                fx: focal,
                fy: focal,
                cx: width as f32 / 2.0,
                cy: height as f32 / 2.0,
                width,
                height,
            },
            pose: Pose::IDENTITY,
            near: DEFAULT_NEAR,
        }
    }

    /// A world point in this camera's space.
    pub fn to_camera(&self, p: [f32; 3]) -> [f32; 3] {
        self.pose.apply(p)
    }

    /// Pixel coordinates and depth `[u, v, z]` of a world point; `None` when it is not in front
    /// of the near plane (`z <= near`). Points outside the image still project.
    pub fn project(&self, p: [f32; 3]) -> Option<[f32; 3]> {
        let [x, y, z] = self.to_camera(p);
        if z.is_nan() || z <= self.near {
            return None;
        }
        let k = &self.intrinsics;
        Some([k.fx * x / z + k.cx, k.fy * y / z + k.cy, z])
    }

    /// The same camera looking at the crowd from its right-hand side: the scene is turned +90°
    /// about the vertical (y) axis through the centre of the points' bounding box, then pushed
    /// away along the view axis until every point fits in the central 90% of the image (and no
    /// nearer than this camera was from that centre).
    ///
    /// In the side image, depth in this camera becomes the horizontal axis: farther points
    /// (larger `z` here) land at larger `u`; up stays up. With no points, returns `self`.
    pub fn side_view(&self, points: impl IntoIterator<Item = [f32; 3]>) -> Camera {
        // Rows: the side camera's axes in this camera's frame — x = +z, y = +y, z = −x
        // (= R_y(+90°)); so it stands at +x looking towards −x.
        let rotation = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]];
        self.orbit(rotation, points)
    }

    /// The same camera looking straight down on the crowd from above: the scene is turned +90°
    /// about the horizontal (x) axis through the centre of the points' bounding box, then pushed
    /// away until every point fits (as in [`Camera::side_view`]).
    ///
    /// In the top image, x stays x and farther points (larger `z` here) land nearer the top
    /// (smaller `v`). With no points, returns `self`.
    pub fn top_view(&self, points: impl IntoIterator<Item = [f32; 3]>) -> Camera {
        // Rows: x = +x, y (image down) = −z, z (forward) = +y, i.e. down since y is down
        // (= R_x(+90°)); so it stands above (−y) looking down.
        let rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]];
        self.orbit(rotation, points)
    }

    /// A camera with the same intrinsics looking at the points' box centre along `rotation`'s
    /// third row, far enough back that the box fits.
    fn orbit(&self, rotation: [[f32; 3]; 3], points: impl IntoIterator<Item = [f32; 3]>) -> Camera {
        let Some((lo, hi)) = bounds(points.into_iter().map(|p| self.to_camera(p))) else {
            return *self;
        };
        let centre = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
        let turn = Pose { rotation, translation: [0.0; 3] };
        // The box is convex and so is the view frustum: if its 8 corners fit, everything does.
        let mut distance = centre[2].max(2.0 * self.near);
        for corner in 0..8 {
            let c = [0, 1, 2].map(|i| if corner >> i & 1 == 0 { lo[i] } else { hi[i] });
            let q = turn.apply([c[0] - centre[0], c[1] - centre[1], c[2] - centre[2]]);
            distance = distance.max(self.distance_to_fit(q));
        }
        let rc = turn.apply(centre);
        let look = Pose { rotation, translation: [-rc[0], -rc[1], distance - rc[2]] };
        Camera { pose: self.pose.then(&look), ..*self }
    }

    /// Smallest `d` such that the point `q + (0, 0, d)` projects inside the central
    /// [`VIEW_FILL`] of the image on both axes and lies beyond twice the near plane.
    fn distance_to_fit(&self, q: [f32; 3]) -> f32 {
        let k = &self.intrinsics;
        let half = |before: f32, after: f32, offset: f32| {
            // Room from the principal point to the image edge on the side the point is on.
            let room = if offset >= 0.0 { after } else { before };
            room.max(1.0) * VIEW_FILL
        };
        let w = k.width as f32;
        let h = k.height as f32;
        let zx = k.fx * q[0].abs() / half(k.cx, w - k.cx, q[0]);
        let zy = k.fy * q[1].abs() / half(k.cy, h - k.cy, q[1]);
        zx.max(zy).max(2.0 * self.near) - q[2]
    }

    /// Errors unless the focal lengths and near plane are positive and finite, the principal
    /// point is finite and the image is not empty.
    pub(crate) fn validate(&self) -> Result<(), Error> {
        let k = &self.intrinsics;
        let positive = |v: f32| v.is_finite() && v > 0.0;
        if !(positive(k.fx) && positive(k.fy)) {
            return Err(invalid("camera focal length", "must be positive and finite"));
        }
        if !(k.cx.is_finite() && k.cy.is_finite()) {
            return Err(invalid("camera principal point", "must be finite"));
        }
        if k.width == 0 || k.height == 0 {
            return Err(invalid("camera image size", "must be at least 1x1"));
        }
        // Below 1 µm, 1/z of clipped vertices would swamp the fixed-point screen coordinates.
        if !(self.near.is_finite() && self.near >= 1e-6) {
            return Err(invalid("camera near plane", "must be finite and at least 1e-6"));
        }
        let finite = self.pose.rotation.iter().flatten().all(|v| v.is_finite())
            && self.pose.translation.iter().all(|v| v.is_finite());
        if !finite {
            return Err(invalid("camera pose", "must be finite"));
        }
        Ok(())
    }
}

fn invalid(what: &'static str, why: &str) -> Error {
    Error::Invalid { what, why: why.to_owned() }
}

/// Axis-aligned bounds of finite points; `None` when there are none.
fn bounds(points: impl Iterator<Item = [f32; 3]>) -> Option<([f32; 3], [f32; 3])> {
    points.filter(|p| p.iter().all(|v| v.is_finite())).fold(None, |acc, p| match acc {
        None => Some((p, p)),
        Some((lo, hi)) => {
            Some(([0, 1, 2].map(|i| lo[i].min(p[i])), [0, 1, 2].map(|i| hi[i].max(p[i]))))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn project_follows_the_pinhole_formula() {
        let cam = Camera {
            intrinsics: Intrinsics {
                fx: 1000.0,
                fy: 800.0,
                cx: 320.0,
                cy: 240.0,
                width: 640,
                height: 480,
            },
            ..Camera::pinhole(1.0, 640, 480)
        };
        let [u, v, z] = cam.project([0.3, -0.2, 5.0]).expect("in front");
        assert!((u - 380.0).abs() < 1e-4 && (v - 208.0).abs() < 1e-4 && z == 5.0);
        // y down: a point below the optical axis lands below the principal point.
        assert!(cam.project([0.0, 1.0, 2.0]).expect("in front")[1] > 240.0);
    }

    #[test]
    fn project_rejects_points_at_or_behind_the_near_plane() {
        let cam = Camera::pinhole(500.0, 100, 100);
        assert_eq!(cam.project([0.0, 0.0, 0.0]), None);
        assert_eq!(cam.project([1.0, 1.0, -3.0]), None);
        assert_eq!(cam.project([0.0, 0.0, DEFAULT_NEAR]), None);
        assert_eq!(cam.project([0.0, 0.0, f32::NAN]), None);
        assert!(cam.project([0.0, 0.0, 2.0 * DEFAULT_NEAR]).is_some());
    }

    #[test]
    fn pose_then_composes_in_order() {
        let a = Pose {
            rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [1.0, 2.0, 3.0],
        };
        let b = Pose {
            rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            translation: [-4.0, 0.5, 0.0],
        };
        let p = [0.3, -0.7, 2.0];
        assert!(close(a.then(&b).apply(p), b.apply(a.apply(p)), 1e-6));
    }

    #[test]
    fn side_view_puts_depth_on_the_horizontal_axis_and_fits_everyone() {
        let cam = Camera::pinhole(1000.0, 640, 480);
        let near = [0.0, 0.0, 3.0];
        let far = [0.0, 0.0, 6.0];
        let side = cam.side_view([near, far]);
        let pn = side.project(near).expect("near in front of the side camera");
        let pf = side.project(far).expect("far in front of the side camera");
        assert!(pf[0] > pn[0], "farther person must be to the right: {pn:?} {pf:?}");
        assert!((pn[1] - pf[1]).abs() < 1e-3, "same height: {pn:?} {pf:?}");
        // Symmetric about the principal point; the 1.5 m half-spread needs 5.2 m to fit in 90%
        // of the half-width, more than the original 4.5 m, so the outer one sits on that mark.
        assert!((pn[0] + pf[0] - 640.0).abs() < 1e-2);
        let fit = 320.0 + 0.9 * 320.0;
        let distance = (1000.0f32 * 1.5 / (0.9 * 320.0)).max(4.5);
        assert!((pf[0] - (320.0 + 1000.0 * 1.5 / distance)).abs() < 1e-2);
        assert!(pf[0] <= fit + 1e-3);
    }

    #[test]
    fn side_view_keeps_the_original_distance_when_the_crowd_already_fits() {
        let cam = Camera::pinhole(500.0, 640, 480);
        let pts = [[-0.2, -0.5, 9.9], [0.2, 0.5, 10.1]];
        let side = cam.side_view(pts);
        // The box centre (0, 0, 10) stays 10 m in front of the side camera, on its axis.
        let c = side.to_camera([0.0, 0.0, 10.0]);
        assert!(close(c, [0.0, 0.0, 10.0], 1e-5), "{c:?}");
        // The side camera stands on the +x side: a point at +x is nearer to it.
        assert!(side.to_camera([1.0, 0.0, 10.0])[2] < 10.0);
    }

    #[test]
    fn top_view_looks_down_with_far_at_the_top() {
        let cam = Camera::pinhole(1000.0, 640, 480);
        let near = [0.5, 1.0, 3.0];
        let far = [0.5, 1.0, 6.0];
        let top = cam.top_view([near, far, [-0.5, -0.8, 4.0]]);
        let pn = top.project(near).expect("visible");
        let pf = top.project(far).expect("visible");
        assert!(pf[1] < pn[1], "farther person must be higher up: {pn:?} {pf:?}");
        assert!((pn[0] - pf[0]).abs() < 1e-3 && pn[0] > 320.0, "x is kept: {pn:?}");
        // Feet (larger y, i.e. lower) are farther from a camera above than heads.
        assert!(top.to_camera([0.0, 1.0, 4.0])[2] > top.to_camera([0.0, -1.0, 4.0])[2]);
    }

    #[test]
    fn views_of_nothing_are_the_camera_itself() {
        let cam = Camera::pinhole(1000.0, 64, 48);
        assert_eq!(cam.side_view([]), cam);
        assert_eq!(cam.top_view([[f32::NAN, 0.0, 1.0]]), cam);
    }

    #[test]
    fn views_compose_with_a_non_identity_base_pose() {
        let mut cam = Camera::pinhole(800.0, 320, 240);
        cam.pose.translation = [0.0, 0.0, 2.0];
        let pts = [[0.0, 0.0, 1.0], [0.0, 0.0, 4.0]];
        let side = cam.side_view(pts);
        for p in pts {
            let [u, v, _] = side.project(p).expect("visible");
            assert!((0.0..=320.0).contains(&u) && (0.0..=240.0).contains(&v));
        }
        assert!(side.project(pts[1]).expect("v")[0] > side.project(pts[0]).expect("v")[0]);
    }
}
