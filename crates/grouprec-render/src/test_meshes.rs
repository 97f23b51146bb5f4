//! Small analytic meshes shared by the unit tests.

/// Vertices and faces of one test mesh.
pub(crate) type TestMesh = (Vec<[f32; 3]>, Vec<[u32; 3]>);

/// Octahedron of circumradius `r` centred on `c`, faces counter-clockwise seen from outside
/// (right-handed), vertices `±x, ±y, ±z` in that order.
pub(crate) fn octahedron_at(c: [f32; 3], r: f32) -> TestMesh {
    let v = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ]
    .map(|d: [f32; 3]| [c[0] + r * d[0], c[1] + r * d[1], c[2] + r * d[2]])
    .to_vec();
    let f = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    (v, f)
}

/// Unit octahedron at the origin.
pub(crate) fn octahedron() -> TestMesh {
    octahedron_at([0.0; 3], 1.0)
}

/// Axis-aligned square `[x0, x1] × [y0, y1]` at depth `z`, as two triangles split along the
/// `(x0, y0)–(x1, y1)` diagonal.
pub(crate) fn square(x0: f32, y0: f32, x1: f32, y1: f32, z: f32) -> TestMesh {
    let v = vec![[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]];
    (v, vec![[0, 1, 2], [0, 2, 3]])
}

/// The pixels of `img` that are exactly the opaque colour `c`, row by row.
pub(crate) fn pixels_of(img: &crate::Image, c: [u8; 3]) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for y in 0..img.height() {
        for x in 0..img.width() {
            if img.pixel(x, y) == Some([c[0], c[1], c[2], 255]) {
                out.push((x, y));
            }
        }
    }
    out
}
