//! Perspective-correct z-buffer rasteriser for people's meshes over a photo.
//!
//! Triangles are clipped in camera space against the near plane and a guard band around the
//! image, projected to 8-bit fixed-point screen coordinates and filled with integer edge
//! functions: a pixel (or supersample) is covered when its centre is inside the triangle, and
//! the top-left rule gives a centre exactly on an edge to only one of the two triangles sharing
//! it, so a closed mesh has neither cracks nor double coverage. Both windings are filled; the
//! z-buffer (interpolated `1/z`) decides visibility, across meshes. Shading is two-sided
//! Lambert from one directional light in camera space; the shaded meshes are then blended over
//! the background with `alpha` times the pixel's covered fraction, leaving uncovered pixels
//! bit-for-bit untouched.

use crate::camera::{Camera, Intrinsics};
use crate::scene::{
    MeshInstance, Scene, check_mesh, cross, dot, normalize, sub, vertex_normals_unchecked,
};
use crate::{Error, Image};

/// Fixed-point screen coordinates: 1/256 pixel.
const SUB_BITS: u32 = 8;
const SUB: i64 = 1 << SUB_BITS;
const HALF: i64 = SUB / 2;
/// |coordinate| bound (in 1/256 px) under which edge functions cannot overflow `i64`
/// (products of differences stay below 2^58). The guard band keeps real vertices far inside.
const COORD_LIMIT: f64 = (1i64 << 28) as f64;
/// Largest supersampled image side: with the guard band (3× the side) it stays in COORD_LIMIT.
const MAX_SIDE: u32 = 1 << 16;
/// Largest supersampling factor accepted.
const MAX_SSAA: u32 = 8;

/// How normals are taken for lighting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shading {
    /// One normal per face: faceted look, shows the tessellation.
    Flat,
    /// Area-weighted vertex normals, lit per vertex and interpolated (Gouraud).
    Smooth,
}

/// A directional light fixed to the camera, plus ambient light.
///
/// Intensity is `ambient + diffuse · |n · direction|`: two-sided, because the winding of the
/// input is not trusted (and back faces are drawn). The lit colour is `colour × intensity`,
/// clamped to 255.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Direction from the surface towards the light, camera space (need not be unit length).
    pub direction: [f32; 3],
    /// Light every surface gets regardless of its normal.
    pub ambient: f32,
    /// Weight of the Lambert term.
    pub diffuse: f32,
}

impl Light {
    /// A light at the camera: surfaces facing the camera get `ambient + diffuse` = 1.
    pub const HEADLIGHT: Light = Light { direction: [0.0, 0.0, -1.0], ambient: 0.3, diffuse: 0.7 };
}

impl Default for Light {
    /// Slightly above the camera (−y is up), so tops of heads and shoulders read as lit.
    fn default() -> Self {
        Light { direction: [0.0, -0.4, -1.0], ..Light::HEADLIGHT }
    }
}

/// How [`render`] draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Opacity of the meshes over the background, `0..=1`.
    pub alpha: f32,
    /// Supersampling factor per axis (`1` = one sample per pixel, `2` = 4 samples, …, up to 8).
    pub ssaa: u32,
    /// Flat or smooth normals.
    pub shading: Shading,
    /// The light, in camera space.
    pub light: Light,
    /// Colour of the canvas when no background image is given.
    pub canvas: [u8; 4],
}

impl Default for RenderOptions {
    /// The demo look: 80% opaque, 2×2 supersampling, smooth shading, opaque white canvas.
    fn default() -> Self {
        RenderOptions {
            alpha: 0.8,
            ssaa: 2,
            shading: Shading::Smooth,
            light: Light::default(),
            canvas: [255, 255, 255, 255],
        }
    }
}

/// Draws `scene` as `camera` sees it, over `background` (same size as the camera's image) or
/// over a canvas of `options.canvas`.
///
/// Pixels no mesh covers are returned exactly as in the background. Errors on a bad mesh (face
/// index out of range, non-finite vertex), a background of the wrong size, or out-of-range
/// camera or options; nothing is drawn then.
pub fn render(
    scene: &Scene,
    camera: &Camera,
    options: &RenderOptions,
    background: Option<&Image>,
) -> Result<Image, Error> {
    camera.validate()?;
    let light = validate_options(options)?;
    let k = &camera.intrinsics;
    let s = options.ssaa;
    if k.width.saturating_mul(s) > MAX_SIDE || k.height.saturating_mul(s) > MAX_SIDE {
        return Err(Error::Invalid {
            what: "image size",
            why: format!("width and height times ssaa must be at most {MAX_SIDE}"),
        });
    }
    let mut out = match background {
        Some(bg) if (bg.width(), bg.height()) != (k.width, k.height) => {
            return Err(Error::BackgroundSize {
                width: k.width,
                height: k.height,
                got_width: bg.width(),
                got_height: bg.height(),
            });
        }
        Some(bg) => bg.clone(),
        None => Image::filled(k.width, k.height, options.canvas),
    };
    for (i, mesh) in scene.meshes.iter().enumerate() {
        check_mesh(i, mesh.vertices, mesh.faces)?;
    }
    let frustum = Frustum::new(&supersampled(k, s), camera.near);
    let mut samples = Samples::new(k.width * s, k.height * s);
    for mesh in &scene.meshes {
        draw_mesh(&mut samples, mesh, camera, &frustum, options.shading, &light);
    }
    resolve(&samples, s, options.alpha, &mut out);
    Ok(out)
}

/// The light with a unit direction, or an error for options out of range.
fn validate_options(options: &RenderOptions) -> Result<Light, Error> {
    let invalid = |what, why: &str| Error::Invalid { what, why: why.to_owned() };
    if !(0.0..=1.0).contains(&options.alpha) {
        return Err(invalid("alpha", "must be in 0..=1"));
    }
    if !(1..=MAX_SSAA).contains(&options.ssaa) {
        return Err(invalid("ssaa", "must be in 1..=8"));
    }
    let l = &options.light;
    if !(l.ambient.is_finite() && l.diffuse.is_finite()) {
        return Err(invalid("light", "ambient and diffuse must be finite"));
    }
    let direction = normalize(l.direction)
        .ok_or_else(|| invalid("light direction", "must be non-zero and finite"))?;
    Ok(Light { direction, ..*l })
}

/// Intrinsics of the `s`-times finer sample grid (sample centres at `(i + 0.5) / s` pixels).
fn supersampled(k: &Intrinsics, s: u32) -> Intrinsics {
    let f = s as f32;
    Intrinsics {
        fx: k.fx * f,
        fy: k.fy * f,
        cx: k.cx * f,
        cy: k.cy * f,
        width: k.width * s,
        height: k.height * s,
    }
}

/// Per-sample nearest `1/z` (0 = nothing drawn) and lit colour.
struct Samples {
    width: u32,
    inv_depth: Vec<f32>,
    colour: Vec<[u8; 3]>,
}

impl Samples {
    fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Samples { width, inv_depth: vec![0.0; n], colour: vec![[0; 3]; n] }
    }
}

fn draw_mesh(
    samples: &mut Samples,
    mesh: &MeshInstance,
    camera: &Camera,
    frustum: &Frustum,
    shading: Shading,
    light: &Light,
) {
    let cam: Vec<[f32; 3]> = mesh.vertices.iter().map(|&p| camera.to_camera(p)).collect();
    let intensity = |n: [f32; 3]| light.ambient + light.diffuse * dot(n, light.direction).abs();
    let vertex_shade: Vec<f32> = match shading {
        Shading::Smooth => {
            vertex_normals_unchecked(&cam, mesh.faces).into_iter().map(intensity).collect()
        }
        Shading::Flat => Vec::new(),
    };
    let base = mesh.colour.map(f32::from);
    let width = samples.width as usize;
    let mut write = |x: u32, y: u32, inv_z: f32, shade: f32| {
        let i = y as usize * width + x as usize;
        if inv_z > samples.inv_depth[i] {
            samples.inv_depth[i] = inv_z;
            samples.colour[i] = base.map(|c| (c * shade).round().clamp(0.0, 255.0) as u8);
        }
    };
    for face in mesh.faces {
        let p = face.map(|i| cam[i as usize]);
        let shade = match shading {
            Shading::Smooth => face.map(|i| vertex_shade[i as usize]),
            Shading::Flat => {
                let n = normalize(cross(sub(p[1], p[0]), sub(p[2], p[0])));
                // A zero normal means a degenerate face, which covers nothing anyway.
                [n.map_or(light.ambient, intensity); 3]
            }
        };
        let tri = [0, 1, 2].map(|j| ClipVertex { p: p[j], shade: shade[j] });
        for_each_fragment(frustum, tri, &mut write);
    }
}

/// Averages each pixel's samples and blends the covered share over `out` (the background).
fn resolve(samples: &Samples, s: u32, alpha: f32, out: &mut Image) {
    let per_pixel = (s * s) as f32;
    for y in 0..out.height() {
        for x in 0..out.width() {
            let mut covered = 0u32;
            let mut sum = [0u32; 3];
            for sy in 0..s {
                let row = (y * s + sy) as usize * samples.width as usize;
                for sx in 0..s {
                    let i = row + (x * s + sx) as usize;
                    if samples.inv_depth[i] > 0.0 {
                        covered += 1;
                        for (acc, &c) in sum.iter_mut().zip(&samples.colour[i]) {
                            *acc += u32::from(c);
                        }
                    }
                }
            }
            if covered == 0 {
                continue;
            }
            let Some(bg) = out.pixel(x, y) else { continue };
            let a = alpha * covered as f32 / per_pixel;
            let mesh = sum.map(|c| c as f32 / covered as f32);
            out.set_pixel(x, y, over(mesh, a, bg));
        }
    }
}

/// Porter–Duff "over" of an opaque colour with opacity `a` on a straight-alpha pixel.
fn over(colour: [f32; 3], a: f32, bg: [u8; 4]) -> [u8; 4] {
    let bg_a = f32::from(bg[3]) / 255.0;
    let out_a = a + bg_a * (1.0 - a);
    if out_a <= 0.0 {
        return bg;
    }
    let mix = |c: f32, b: u8| {
        let v = (c * a + f32::from(b) * bg_a * (1.0 - a)) / out_a;
        v.round().clamp(0.0, 255.0) as u8
    };
    [
        mix(colour[0], bg[0]),
        mix(colour[1], bg[1]),
        mix(colour[2], bg[2]),
        (out_a * 255.0).round().clamp(0.0, 255.0) as u8,
    ]
}

/// A camera-space vertex with the light intensity to interpolate.
#[derive(Debug, Clone, Copy)]
struct ClipVertex {
    p: [f32; 3],
    shade: f32,
}

/// Near plane and guard band as planes `a·x + b·y + c·z + d >= 0` in camera space, plus the
/// (supersampled) intrinsics they were built from.
struct Frustum {
    planes: [[f32; 4]; 5],
    k: Intrinsics,
}

impl Frustum {
    /// The guard band reaches one image side beyond every edge: wide enough that few triangles
    /// need side clipping, narrow enough for the fixed-point range.
    fn new(k: &Intrinsics, near: f32) -> Self {
        let g = k.width.max(k.height) as f32;
        let (w, h) = (k.width as f32, k.height as f32);
        Frustum {
            planes: [
                [0.0, 0.0, 1.0, -near],
                [k.fx, 0.0, k.cx + g, 0.0],      // u >= -g
                [-k.fx, 0.0, w + g - k.cx, 0.0], // u <= w + g
                [0.0, k.fy, k.cy + g, 0.0],      // v >= -g
                [0.0, -k.fy, h + g - k.cy, 0.0], // v <= h + g
            ],
            k: *k,
        }
    }
}

fn plane_distance(plane: &[f32; 4], p: [f32; 3]) -> f32 {
    plane[0] * p[0] + plane[1] * p[1] + plane[2] * p[2] + plane[3]
}

/// Calls `visit(x, y, 1/z, shade)` for every sample of the clipped triangle `tri`.
fn for_each_fragment(
    frustum: &Frustum,
    tri: [ClipVertex; 3],
    visit: &mut impl FnMut(u32, u32, f32, f32),
) {
    let mut all_inside = true;
    for plane in &frustum.planes {
        let d = tri.map(|v| plane_distance(plane, v.p));
        if d.iter().all(|&d| d < 0.0) {
            return;
        }
        all_inside &= d.iter().all(|&d| d >= 0.0);
    }
    let k = &frustum.k;
    if all_inside {
        if let [Some(a), Some(b), Some(c)] = tri.map(|v| project(k, &v)) {
            rasterise_triangle([a, b, c], k.width, k.height, visit);
        }
        return;
    }
    let mut poly = tri.to_vec();
    for (i, plane) in frustum.planes.iter().enumerate() {
        poly = clip_polygon(&poly, plane, i == 0);
        if poly.len() < 3 {
            return;
        }
    }
    let Some(screen) = poly.iter().map(|v| project(k, v)).collect::<Option<Vec<_>>>() else {
        return;
    };
    for i in 1..screen.len() - 1 {
        rasterise_triangle([screen[0], screen[i], screen[i + 1]], k.width, k.height, visit);
    }
}

/// Sutherland–Hodgman: the part of the convex polygon `poly` on the plane's positive side.
/// `near` marks the near plane, whose crossings are put exactly on it (z = near).
fn clip_polygon(poly: &[ClipVertex], plane: &[f32; 4], near: bool) -> Vec<ClipVertex> {
    let d: Vec<f32> = poly.iter().map(|v| plane_distance(plane, v.p)).collect();
    if d.iter().all(|&d| d >= 0.0) {
        return poly.to_vec();
    }
    let mut out = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let j = (i + 1) % poly.len();
        if d[i] >= 0.0 {
            out.push(poly[i]);
        }
        if (d[i] >= 0.0) != (d[j] >= 0.0) {
            let mut v = crossing(poly[i], poly[j], d[i], d[j]);
            if near {
                v.p[2] = -plane[3];
            }
            out.push(v);
        }
    }
    out
}

/// Where the edge `a`–`b` crosses the plane (`da`, `db` of opposite signs). The endpoints are
/// put in a fixed order first so the two triangles sharing the edge get the very same point,
/// which keeps the clipped edge crack-free.
fn crossing(a: ClipVertex, b: ClipVertex, da: f32, db: f32) -> ClipVertex {
    let key = |v: &ClipVertex| v.p.map(f32::to_bits);
    let (a, b, da, db) = if key(&a) <= key(&b) { (a, b, da, db) } else { (b, a, db, da) };
    let t = f64::from(da) / (f64::from(da) - f64::from(db));
    let lerp = |x: f32, y: f32| (f64::from(x) + t * (f64::from(y) - f64::from(x))) as f32;
    ClipVertex { p: [0, 1, 2].map(|i| lerp(a.p[i], b.p[i])), shade: lerp(a.shade, b.shade) }
}

/// A projected vertex: fixed-point position, `1/z` and `shade/z` (linear in screen space).
#[derive(Debug, Clone, Copy)]
struct ScreenVertex {
    x: i64,
    y: i64,
    inv_z: f32,
    shade_over_z: f32,
}

/// `None` when the vertex is not in front of the camera or lands outside the fixed-point
/// range (only possible for pathological input; the triangle is then skipped).
fn project(k: &Intrinsics, v: &ClipVertex) -> Option<ScreenVertex> {
    let [x, y, z] = v.p.map(f64::from);
    if z.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let sx = (f64::from(k.fx) * x / z + f64::from(k.cx)) * SUB as f64;
    let sy = (f64::from(k.fy) * y / z + f64::from(k.cy)) * SUB as f64;
    if !(sx.abs() < COORD_LIMIT && sy.abs() < COORD_LIMIT) {
        return None;
    }
    Some(ScreenVertex {
        x: sx.round() as i64,
        y: sy.round() as i64,
        inv_z: (1.0 / z) as f32,
        shade_over_z: (f64::from(v.shade) / z) as f32,
    })
}

/// An edge's function `E(p) = (b - a) × (p - a)` with its per-sample steps and top-left bias.
struct Edge {
    step_x: i64,
    step_y: i64,
    start: i64,
}

impl Edge {
    /// Edge `a → b` of a triangle with positive area, evaluated first at the sample `(px, py)`.
    fn new(a: &ScreenVertex, b: &ScreenVertex, px: i64, py: i64) -> Self {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        // Positive area with y down means the interior is on the side where E > 0; of the two
        // triangles sharing an edge, exactly one sees it as top (dy = 0, dx > 0) or left
        // (dy < 0), and only that one keeps samples lying exactly on it.
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        let bias = if top_left { 0 } else { -1 };
        Edge {
            step_x: -dy * SUB,
            step_y: dx * SUB,
            start: dx * (py - a.y) - dy * (px - a.x) + bias,
        }
    }
}

/// Fills the samples whose centres `(i + 0.5, j + 0.5)` are inside the triangle.
fn rasterise_triangle(
    v: [ScreenVertex; 3],
    width: u32,
    height: u32,
    visit: &mut impl FnMut(u32, u32, f32, f32),
) {
    let [a, mut b, mut c] = v;
    let mut area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if area == 0 {
        return;
    }
    if area < 0 {
        std::mem::swap(&mut b, &mut c);
        area = -area;
    }
    // Samples whose centre i·SUB + HALF lies within the vertices' box, inside the image.
    let first = |lo: i64| (lo - HALF + SUB - 1).div_euclid(SUB).max(0);
    let last = |hi: i64, n: u32| (hi - HALF).div_euclid(SUB).min(i64::from(n) - 1);
    let x0 = first(a.x.min(b.x).min(c.x));
    let x1 = last(a.x.max(b.x).max(c.x), width);
    let y0 = first(a.y.min(b.y).min(c.y));
    let y1 = last(a.y.max(b.y).max(c.y), height);
    if x0 > x1 || y0 > y1 {
        return;
    }
    let (px, py) = (x0 * SUB + HALF, y0 * SUB + HALF);
    // Edge opposite each vertex: its function is that vertex's barycentric weight × area.
    let edges = [Edge::new(&b, &c, px, py), Edge::new(&c, &a, px, py), Edge::new(&a, &b, px, py)];
    let inv_area = 1.0 / area as f64;
    let z = [a, b, c].map(|v| (f64::from(v.inv_z) * inv_area) as f32);
    let s = [a, b, c].map(|v| (f64::from(v.shade_over_z) * inv_area) as f32);
    let mut row = edges.each_ref().map(|e| e.start);
    for y in y0..=y1 {
        let mut w = row;
        for x in x0..=x1 {
            if (w[0] | w[1] | w[2]) >= 0 {
                let f = w.map(|w| w as f32);
                let inv_z = f[0] * z[0] + f[1] * z[1] + f[2] * z[2];
                let shade = (f[0] * s[0] + f[1] * s[1] + f[2] * s[2]) / inv_z;
                visit(x as u32, y as u32, inv_z, shade);
            }
            for (w, e) in w.iter_mut().zip(&edges) {
                *w += e.step_x;
            }
        }
        for (r, e) in row.iter_mut().zip(&edges) {
            *r += e.step_y;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pose;
    use crate::palette;
    use crate::test_meshes::{octahedron_at, pixels_of, square};

    const BLACK: [u8; 4] = [0, 0, 0, 255];

    /// Camera whose pixel coordinates equal camera-space x/y at z = 1 (f = 1, c = 0).
    fn unit_camera(width: u32, height: u32) -> Camera {
        Camera {
            intrinsics: Intrinsics { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0, width, height },
            pose: Pose::IDENTITY,
            near: 0.01,
        }
    }

    /// Opaque, one sample, flat, headlight: a face turned to the camera shows its exact colour.
    fn exact() -> RenderOptions {
        RenderOptions {
            alpha: 1.0,
            ssaa: 1,
            shading: Shading::Flat,
            light: Light::HEADLIGHT,
            canvas: BLACK,
        }
    }

    fn one_mesh<'a>(v: &'a [[f32; 3]], f: &'a [[u32; 3]], colour: [u8; 3]) -> Scene<'a> {
        Scene { meshes: vec![MeshInstance { vertices: v, faces: f, colour }] }
    }

    /// Pixels whose colour is not the canvas.
    fn drawn(img: &Image, canvas: [u8; 4]) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for y in 0..img.height() {
            for x in 0..img.width() {
                if img.pixel(x, y) != Some(canvas) {
                    out.push((x, y));
                }
            }
        }
        out
    }

    /// A background no renderer would produce by accident.
    fn noise(width: u32, height: u32) -> Image {
        let mut state = 0x2545_f491u32;
        let bytes = (0..width * height * 4)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state >> 24) as u8
            })
            .collect();
        Image::from_rgba8(width, height, bytes).expect("right length")
    }

    /// Coverage count per sample of the triangles, through the clipping path.
    fn coverage(camera: &Camera, v: &[[f32; 3]], f: &[[u32; 3]]) -> Vec<u32> {
        let k = camera.intrinsics;
        let frustum = Frustum::new(&k, camera.near);
        let mut count = vec![0u32; (k.width * k.height) as usize];
        for face in f {
            let tri = face.map(|i| ClipVertex { p: camera.to_camera(v[i as usize]), shade: 1.0 });
            for_each_fragment(&frustum, tri, &mut |x, y, inv_z, shade| {
                assert!(inv_z.is_finite() && inv_z > 0.0 && shade.is_finite());
                count[(y * k.width + x) as usize] += 1;
            });
        }
        count
    }

    #[test]
    fn triangle_covers_exactly_the_pixels_whose_centres_are_inside() {
        // Vertices on the 1/256 grid, so the fixed-point snap is exact.
        let tri: [[f32; 2]; 3] = [[3.25, 4.75], [27.875, 9.125], [11.5, 29.625]];
        let v: Vec<[f32; 3]> = tri.iter().map(|p| [p[0], p[1], 1.0]).collect();
        for faces in [[[0, 1, 2]], [[0, 2, 1]]] {
            let img = render(&one_mesh(&v, &faces, [255; 3]), &unit_camera(32, 32), &exact(), None)
                .expect("valid scene");
            let mut expected = Vec::new();
            for y in 0..32 {
                for x in 0..32 {
                    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                    let e: Vec<f64> = (0..3)
                        .map(|i| {
                            let (a, b) = (tri[i].map(f64::from), tri[(i + 1) % 3].map(f64::from));
                            (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])
                        })
                        .collect();
                    assert!(e.iter().all(|&e| e != 0.0), "test needs no centre on an edge");
                    if e.iter().all(|&e| e > 0.0) || e.iter().all(|&e| e < 0.0) {
                        expected.push((x, y));
                    }
                }
            }
            assert!(expected.len() > 150);
            assert_eq!(drawn(&img, BLACK), expected, "winding {faces:?}");
            assert!(expected.iter().all(|&(x, y)| img.pixel(x, y) == Some([255; 4])));
        }
    }

    #[test]
    fn two_triangles_of_a_square_cover_every_pixel_once() {
        let cam = unit_camera(16, 16);
        // Edges run through pixel centres: the top-left rule must settle every tie.
        let (v, _) = square(2.5, 2.5, 12.5, 12.5, 1.0);
        for f in [[[0u32, 1, 2], [0, 2, 3]], [[1, 2, 3], [3, 0, 1]], [[2, 1, 0], [0, 3, 2]]] {
            let count = coverage(&cam, &v, &f);
            for y in 0..16 {
                for x in 0..16 {
                    let inside = (2..=11).contains(&x) && (2..=11).contains(&y);
                    assert_eq!(count[(y * 16 + x) as usize], u32::from(inside), "({x}, {y}) {f:?}");
                }
            }
            assert_eq!(count.iter().sum::<u32>(), 100, "count = area");
        }
    }

    #[test]
    fn a_jittered_mixed_winding_grid_has_no_cracks_or_overlaps() {
        let cam = unit_camera(32, 32);
        let n = 7;
        let mut state = 12345u32;
        let mut jitter = || {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            ((state >> 16) % 512) as f32 / 256.0 - 1.0 // ±1 px on the 1/256 grid
        };
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let border = i == 0 || j == 0 || i == n || j == n;
                let (dx, dy) = if border { (0.0, 0.0) } else { (jitter(), jitter()) };
                v.push([1.5 + 4.0 * i as f32 + dx, 1.5 + 4.0 * j as f32 + dy, 1.0]);
            }
        }
        let mut f = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let a = j * (n + 1) + i;
                let (b, c, d) = (a + 1, a + n + 1, a + n + 2);
                // Alternate diagonal and winding from cell to cell.
                if (i + j) % 2 == 0 {
                    f.extend([[a, b, d], [a, c, d]]);
                } else {
                    f.extend([[b, a, c], [b, d, c]]);
                }
            }
        }
        let count = coverage(&cam, &v, &f);
        // The outer square [1.5, 29.5]² keeps its top and left border centres.
        for y in 0..32 {
            for x in 0..32 {
                let inside = (1..=28).contains(&x) && (1..=28).contains(&y);
                assert_eq!(count[(y * 32 + x) as usize], u32::from(inside), "({x}, {y})");
            }
        }
    }

    #[test]
    fn a_huge_quad_is_clipped_to_the_guard_band_without_cracks() {
        let cam = Camera::pinhole(50.0, 40, 30);
        let (v, f) = square(-100.0, -80.0, 120.0, 90.0, 5.0);
        assert!(coverage(&cam, &v, &f).iter().all(|&c| c == 1));
    }

    #[test]
    fn a_floor_through_the_camera_plane_covers_below_the_horizon_once() {
        // Floor y = 1 (1 m below the camera) from 50 m behind to 50 m ahead: its far edge is
        // the horizon at v = cy + f · 1/50 = 26; everything below is floor, once.
        let cam = Camera::pinhole(100.0, 64, 48);
        let v = [[-50.0, 1.0, -50.0], [50.0, 1.0, -50.0], [50.0, 1.0, 50.0], [-50.0, 1.0, 50.0]];
        for f in [[[0u32, 1, 2], [0, 2, 3]], [[1, 2, 3], [1, 3, 0]]] {
            let count = coverage(&cam, &v, &f);
            for y in 0..48 {
                for x in 0..64 {
                    let c = count[(y * 64 + x) as usize];
                    assert_eq!(c, u32::from(y >= 26), "({x}, {y}) {f:?}");
                }
            }
        }
    }

    /// xorshift32 in `[-1, 1)`.
    fn uniform(state: &mut u32) -> f32 {
        *state ^= *state << 13;
        *state ^= *state >> 17;
        *state ^= *state << 5;
        (*state >> 8) as f32 / (1u32 << 23) as f32 - 1.0
    }

    #[test]
    fn clipped_edge_crossings_do_not_depend_on_edge_direction() {
        // The two triangles sharing an edge walk it in opposite directions; both must get the
        // bit-identical crossing point or the clipped edge can crack. These edges (found by a
        // search over wide-range coordinates) round differently when interpolated from either
        // end, even in f64.
        let near = [0.0, 0.0, 1.0, -0.01];
        let edges = [
            ([3237.653, -1.866_773_7e-5, 918.3091], [-243.653_44, -1.086_035_6e-5, -0.033_798_08]),
            ([-1.434_247_7, 5.210_106, 1525.718], [0.514_004_47, -3.534_03e-5, -0.000_347_616_15]),
        ];
        for (a, b) in edges {
            let (a, b) = (ClipVertex { p: a, shade: 0.25 }, ClipVertex { p: b, shade: 0.75 });
            let (da, db) = (plane_distance(&near, a.p), plane_distance(&near, b.p));
            let naive = |a: ClipVertex, b: ClipVertex, da: f32, db: f32| {
                let t = f64::from(da) / (f64::from(da) - f64::from(db));
                [0, 1, 2].map(|k| {
                    (f64::from(a.p[k]) + t * (f64::from(b.p[k]) - f64::from(a.p[k]))) as f32
                })
            };
            assert_ne!(naive(a, b, da, db), naive(b, a, db, da), "the case must be sensitive");
            let (ab, ba) = (crossing(a, b, da, db), crossing(b, a, db, da));
            assert_eq!(ab.p.map(f32::to_bits), ba.p.map(f32::to_bits));
            assert_eq!(ab.shade.to_bits(), ba.shade.to_bits());
        }
    }

    #[test]
    fn near_plane_crossings_sit_exactly_on_the_plane() {
        let near = 0.01;
        let plane = [0.0, 0.0, 1.0, -near];
        let mut state = 99u32;
        for _ in 0..500 {
            let tri: Vec<ClipVertex> = (0..3)
                .map(|_| ClipVertex {
                    p: [uniform(&mut state), uniform(&mut state), 5.0 * uniform(&mut state)],
                    shade: 1.0,
                })
                .collect();
            for v in clip_polygon(&tri, &plane, true) {
                assert!(v.p[2] >= near, "{v:?}");
                let original = tri.iter().any(|t| t.p == v.p);
                assert!(original || v.p[2] == near, "{v:?}");
            }
        }
    }

    #[test]
    fn a_jittered_floor_through_the_camera_plane_has_no_cracks() {
        // Irregular triangles 1 m below the camera from 20 m behind to 30 m ahead: many shared
        // edges cross the near plane and the guard band, walked both ways.
        let cam = Camera::pinhole(60.0, 96, 64);
        let n = 24;
        let mut state = 4242u32;
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let border = i == 0 || j == 0 || i == n || j == n;
                let (dx, dz) = if border {
                    (0.0, 0.0)
                } else {
                    (0.7 * uniform(&mut state), 0.7 * uniform(&mut state))
                };
                let x = -30.0 + 60.0 * i as f32 / n as f32 + dx;
                let z = -20.0 + 50.0 * j as f32 / n as f32 + dz;
                v.push([x, 1.0, z]);
            }
        }
        let mut f = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let a = (j * (n + 1) + i) as u32;
                let (b, c, d) = (a + 1, a + n as u32 + 1, a + n as u32 + 2);
                if (i + j) % 2 == 0 {
                    f.extend([[a, b, d], [a, d, c]]);
                } else {
                    f.extend([[b, c, a], [b, d, c]]);
                }
            }
        }
        let count = coverage(&cam, &v, &f);
        // Horizon of the far edge z = 30: v = 32 + 60/30 = 34; the x extent ±30 m at 30 m is
        // ±60 px, beyond the image. Rows from 35 down are floor, each sample exactly once.
        for y in 0..64 {
            for x in 0..96 {
                let c = count[(y * 96 + x) as usize];
                assert!(c <= 1, "({x}, {y}) covered {c} times");
                if y >= 35 {
                    assert_eq!(c, 1, "crack at ({x}, {y})");
                }
                if y < 33 {
                    assert_eq!(c, 0, "({x}, {y}) above the horizon");
                }
            }
        }
    }

    #[test]
    fn the_nearer_mesh_wins_whatever_the_draw_order() {
        let cam = Camera::pinhole(100.0, 40, 40);
        // Near red square at z = 3 over the centre, far blue one at z = 5 over a wider area.
        let (vn, fnear) = square(-0.3, -0.3, 0.3, 0.3, 3.0);
        let (vf, ffar) = square(-0.5, -0.5, 0.5, 0.5, 5.0);
        let red = MeshInstance { vertices: &vn, faces: &fnear, colour: [255, 0, 0] };
        let blue = MeshInstance { vertices: &vf, faces: &ffar, colour: [0, 0, 255] };
        let bg = noise(40, 40);
        for meshes in [vec![red, blue], vec![blue, red]] {
            let img = render(&Scene { meshes }, &cam, &exact(), Some(&bg)).expect("valid");
            // Centre: both cover it, red is nearer.
            assert_eq!(img.pixel(20, 20), Some([255, 0, 0, 255]));
            // The near square spans 20 ± 10 px, the far one 20 ± 10 px too (0.5/5 = 0.3/3)...
            // so red covers all of blue's pixels: blue never shows.
            assert!(pixels_of(&img, [0, 0, 255]).is_empty());
        }
        // Shrink the near one: blue shows around it, red in the middle.
        let (vn, fnear) = square(-0.15, -0.15, 0.15, 0.15, 3.0);
        let red = MeshInstance { vertices: &vn, faces: &fnear, colour: [255, 0, 0] };
        for meshes in [vec![red, blue], vec![blue, red]] {
            let img = render(&Scene { meshes }, &cam, &exact(), Some(&bg)).expect("valid");
            assert_eq!(img.pixel(20, 20), Some([255, 0, 0, 255]));
            assert_eq!(img.pixel(12, 20), Some([0, 0, 255, 255]));
            assert_eq!(pixels_of(&img, [255, 0, 0]).len(), 100); // 10 × 10 px
            assert_eq!(pixels_of(&img, [0, 0, 255]).len(), 400 - 100); // 20 × 20 px − red
        }
    }

    #[test]
    fn the_background_is_bitwise_untouched_outside_the_meshes() {
        let cam = Camera::pinhole(100.0, 40, 30);
        let (v, f) = square(-0.2, -0.1, 0.3, 0.2, 2.0);
        let bg = noise(40, 30);
        for opts in [exact(), RenderOptions::default()] {
            let img = render(&one_mesh(&v, &f, [9, 200, 9]), &cam, &opts, Some(&bg))
                .expect("valid scene");
            // Projected box: u in 20 + 50·[-0.2, 0.3] = [10, 35], v in 15 + 50·[-0.1, 0.2].
            for y in 0..30 {
                for x in 0..40 {
                    let inside = (10..35).contains(&x) && (10..25).contains(&y);
                    assert_eq!(img.pixel(x, y) != bg.pixel(x, y), inside, "({x}, {y}) {opts:?}");
                }
            }
        }
        let empty = render(&Scene::default(), &cam, &RenderOptions::default(), Some(&bg));
        assert_eq!(empty.expect("empty scene"), bg);
        let canvas = render(&Scene::default(), &cam, &exact(), None).expect("empty scene");
        assert_eq!(canvas, Image::filled(40, 30, BLACK));
    }

    #[test]
    fn each_person_shows_in_their_own_colour() {
        let cam = Camera::pinhole(200.0, 120, 60);
        let people: Vec<_> = (0..3)
            .map(|i| square(-1.0 + 0.8 * i as f32, -0.2, -0.6 + 0.8 * i as f32, 0.2, 4.0))
            .collect();
        let scene = Scene {
            meshes: people
                .iter()
                .enumerate()
                .map(|(i, (v, f))| MeshInstance { vertices: v, faces: f, colour: palette(i) })
                .collect(),
        };
        let img = render(&scene, &cam, &exact(), None).expect("valid scene");
        for i in 0..3 {
            // Centre x of person i: 60 + 50 · (-0.8 + 0.8 i).
            let u = (60.0 + 50.0 * (-0.8 + 0.8 * i as f32)) as u32;
            let [r, g, b] = palette(i);
            assert_eq!(img.pixel(u, 30), Some([r, g, b, 255]), "person {i}");
        }
    }

    #[test]
    fn a_mesh_lands_where_its_vertices_project() {
        let cam = Camera::pinhole(1000.0, 640, 480);
        let (v, f) = octahedron_at([0.3, -0.2, 5.0], 0.1);
        let img =
            render(&one_mesh(&v, &f, [200, 100, 50]), &cam, &exact(), None).expect("valid scene");
        // Projected centre: (1000·0.3/5 + 320, 1000·(-0.2)/5 + 240) = (380, 200).
        let c = cam.project([0.3, -0.2, 5.0]).expect("in front");
        assert_eq!((c[0], c[1]), (380.0, 200.0));
        assert_ne!(img.pixel(380, 200), Some(BLACK));
        let px = drawn(&img, BLACK);
        let proj: Vec<[f32; 3]> = v.iter().map(|&p| cam.project(p).expect("in front")).collect();
        let lo = [0, 1].map(|k| proj.iter().map(|p| p[k]).fold(f32::MAX, f32::min));
        let hi = [0, 1].map(|k| proj.iter().map(|p| p[k]).fold(f32::MIN, f32::max));
        let box_lo = [px.iter().map(|p| p.0).min(), px.iter().map(|p| p.1).min()];
        let box_hi = [px.iter().map(|p| p.0).max(), px.iter().map(|p| p.1).max()];
        for k in 0..2 {
            // Pixel i spans [i, i + 1): the drawn box must match the projected one within 1 px.
            let (a, b) = (box_lo[k].expect("drawn") as f32, box_hi[k].expect("drawn") as f32 + 1.0);
            assert!((a - lo[k]).abs() <= 1.0 && (b - hi[k]).abs() <= 1.0, "{a} {b} {lo:?} {hi:?}");
        }
    }

    #[test]
    fn triangles_behind_or_through_the_camera_are_safe() {
        let cam = Camera::pinhole(100.0, 32, 32);
        let bg = noise(32, 32);
        let behind = [[0.0, 0.0, -1.0], [1.0, 0.0, -2.0], [0.0, 1.0, -1.0]];
        let img = render(&one_mesh(&behind, &[[0, 1, 2]], [255; 3]), &cam, &exact(), Some(&bg));
        assert_eq!(img.expect("valid scene"), bg);
        // A floor strip 0.2 m below the camera from 2 m ahead to 1 m behind it (its visible
        // part fills the bottom rows, v = 16 + 20/z), plus a sliver with one vertex exactly at
        // z = 0 and one exactly on the near plane.
        let through = [
            [0.0, 0.2, 2.0],
            [-3.0, 0.2, -1.0],
            [3.0, 0.2, -1.0],
            [0.0, 0.2, 0.0],
            [0.05, 0.2, 0.01],
        ];
        let faces = [[0, 1, 2], [0, 3, 4]];
        let img = render(&one_mesh(&through, &faces, [255, 255, 255]), &cam, &exact(), Some(&bg))
            .expect("valid scene");
        let mut changed = 0;
        for y in 0..32 {
            for x in 0..32 {
                let p = img.pixel(x, y).expect("in image");
                if p != bg.pixel(x, y).expect("in image") {
                    changed += 1;
                    // Flat grey: opaque, r = g = b (white scaled by the light), no garbage.
                    assert!(p[0] == p[1] && p[1] == p[2] && p[3] == 255, "{p:?}");
                }
            }
        }
        // Row 29 (centre 29.5, z = 20/13.5 ≈ 1.48 m) is floor across the whole width.
        assert!((0..32).all(|x| img.pixel(x, 29) != bg.pixel(x, 29)));
        assert!(changed >= 32 * 5, "the visible part is drawn: {changed}");
        // Nothing above the floor's nearest visible row (v = 26 at z = 2).
        assert!((0..32).all(|x| (0..25).all(|y| img.pixel(x, y) == bg.pixel(x, y))));
    }

    #[test]
    fn degenerate_triangles_draw_nothing() {
        let cam = unit_camera(16, 16);
        let v = [[2.0, 2.0, 1.0], [8.0, 8.0, 1.0], [14.0, 14.0, 1.0], [5.0, 9.0, 1.0]];
        let faces = [[0, 1, 2], [3, 3, 3], [0, 0, 3], [2, 1, 0]];
        let img = render(&one_mesh(&v, &faces, [255; 3]), &cam, &exact(), None).expect("valid");
        assert_eq!(img, Image::filled(16, 16, BLACK));
    }

    #[test]
    fn alpha_blends_over_the_background() {
        let cam = unit_camera(8, 8);
        let (v, f) = square(0.0, 0.0, 8.0, 8.0, 1.0);
        let bg = Image::filled(8, 8, [100, 50, 200, 255]);
        let opts = RenderOptions { alpha: 0.25, ..exact() };
        let img = render(&one_mesh(&v, &f, [200, 250, 0]), &cam, &opts, Some(&bg)).expect("ok");
        // 0.25 · mesh + 0.75 · bg.
        assert_eq!(img.pixel(3, 3), Some([125, 100, 150, 255]));
        // Over a transparent canvas the colour stays the mesh's and alpha becomes 0.25.
        let opts = RenderOptions { alpha: 0.25, canvas: [0; 4], ..exact() };
        let img = render(&one_mesh(&v, &f, [200, 250, 0]), &cam, &opts, None).expect("ok");
        assert_eq!(img.pixel(3, 3), Some([200, 250, 0, 64]));
    }

    #[test]
    fn supersampling_blends_edge_pixels_by_covered_share() {
        let cam = unit_camera(8, 4);
        // Left edge at x = 3.4: with 2×2 samples pixel 3 has sample centres at 3.25 (out) and
        // 3.75 (in), so half of it is covered.
        let (v, f) = square(3.4, 0.0, 8.0, 4.0, 1.0);
        let opts = RenderOptions { ssaa: 2, ..exact() };
        let img = render(&one_mesh(&v, &f, [255, 255, 255]), &cam, &opts, None).expect("ok");
        assert_eq!(img.pixel(2, 1), Some(BLACK));
        assert_eq!(img.pixel(3, 1), Some([128, 128, 128, 255]));
        assert_eq!(img.pixel(4, 1), Some([255; 4]));
    }

    #[test]
    fn lighting_is_two_sided_lambert() {
        let cam = unit_camera(8, 8);
        // A square tilted 60° about the y axis: |n · headlight| = cos 60° = 0.5.
        let (c, s) = (0.5f32, 0.75f32.sqrt());
        let light = Light { direction: [0.0, 0.0, -1.0], ambient: 0.2, diffuse: 0.6 };
        let tilted = [[0.0, 0.0, 1.0], [c, 0.0, 1.0 + s], [c, 1.0, 1.0 + s], [0.0, 1.0, 1.0]];
        for shading in [Shading::Flat, Shading::Smooth] {
            for faces in [[[0u32, 1, 2], [0, 2, 3]], [[0, 2, 1], [0, 3, 2]]] {
                let opts = RenderOptions { light, shading, ..exact() };
                let cam =
                    Camera { intrinsics: Intrinsics { fx: 8.0, fy: 8.0, ..cam.intrinsics }, ..cam };
                let img = render(&one_mesh(&tilted, &faces, [250, 100, 0]), &cam, &opts, None)
                    .expect("ok");
                // 0.2 + 0.6 · 0.5 = 0.5 of the colour, whichever way the faces wind.
                assert_eq!(img.pixel(1, 4), Some([125, 50, 0, 255]), "{shading:?} {faces:?}");
            }
        }
    }

    #[test]
    fn invalid_input_is_an_error() {
        let cam = Camera::pinhole(100.0, 16, 16);
        let (v, f) = square(-0.1, -0.1, 0.1, 0.1, 1.0);
        let scene = one_mesh(&v, &f, [1, 2, 3]);
        let bad_face = [[0, 1, 4]];
        assert!(matches!(
            render(&one_mesh(&v, &bad_face, [0; 3]), &cam, &exact(), None),
            Err(Error::FaceIndexOutOfRange { mesh: 0, face: 0, index: 4, vertex_count: 4 })
        ));
        let wrong_bg = Image::filled(15, 16, BLACK);
        assert!(matches!(
            render(&scene, &cam, &exact(), Some(&wrong_bg)),
            Err(Error::BackgroundSize { .. })
        ));
        for opts in [
            RenderOptions { alpha: 1.5, ..exact() },
            RenderOptions { alpha: f32::NAN, ..exact() },
            RenderOptions { ssaa: 0, ..exact() },
            RenderOptions { ssaa: 9, ..exact() },
            RenderOptions { light: Light { direction: [0.0; 3], ..Light::HEADLIGHT }, ..exact() },
        ] {
            assert!(render(&scene, &cam, &opts, None).is_err(), "{opts:?}");
        }
        let mut flat = cam;
        flat.intrinsics.fx = 0.0;
        assert!(render(&scene, &flat, &exact(), None).is_err());
        let mut zero = cam;
        zero.near = 0.0;
        assert!(render(&scene, &zero, &exact(), None).is_err());
    }

    #[test]
    fn side_view_shows_two_people_side_by_side_far_one_right() {
        let cam = Camera::pinhole(500.0, 200, 150);
        // Two upright "people" (octahedra, 0.3 m) straight ahead at 3 m and 6 m: in the front
        // view the near one hides the far one.
        let (vn, fnear) = octahedron_at([0.0, 0.0, 3.0], 0.3);
        let (vf, ffar) = octahedron_at([0.0, 0.0, 6.0], 0.3);
        let scene = Scene {
            meshes: vec![
                MeshInstance { vertices: &vn, faces: &fnear, colour: [255, 0, 0] },
                MeshInstance { vertices: &vf, faces: &ffar, colour: [0, 0, 255] },
            ],
        };
        let opts = RenderOptions {
            light: Light { ambient: 1.0, diffuse: 0.0, ..Light::HEADLIGHT },
            ..exact()
        };
        let front = render(&scene, &cam, &opts, None).expect("ok");
        assert!(pixels_of(&front, [0, 0, 255]).is_empty());
        let side_cam = cam.side_view(scene.vertices());
        let side = render(&scene, &side_cam, &opts, None).expect("ok");
        let centroid = |c| {
            let px = pixels_of(&side, c);
            assert!(!px.is_empty(), "{c:?} visible in the side view");
            let n = px.len() as f32;
            (
                px.iter().map(|p| p.0 as f32 + 0.5).sum::<f32>() / n,
                px.iter().map(|p| p.1 as f32 + 0.5).sum::<f32>() / n,
            )
        };
        let (un, vn_) = centroid([255, 0, 0]);
        let (uf, vf_) = centroid([0, 0, 255]);
        assert!(uf > un + 50.0, "far one to the right: {un} vs {uf}");
        assert!((vn_ - vf_).abs() < 1.0 && (vn_ - 75.0).abs() < 1.0, "same height, centred");
        // Where the side camera's projection says.
        let pn = side_cam.project([0.0, 0.0, 3.0]).expect("visible");
        let pf = side_cam.project([0.0, 0.0, 6.0]).expect("visible");
        assert!((un - pn[0]).abs() < 1.0 && (uf - pf[0]).abs() < 1.0, "{un} {uf} {pn:?} {pf:?}");
        // Everyone fits.
        assert!(drawn(&side, BLACK).iter().all(|&(x, y)| x > 0 && y > 0 && x < 199 && y < 149));
    }
}
