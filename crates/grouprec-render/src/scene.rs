//! What gets drawn: people's meshes borrowed from the caller, each with its own colour.

use crate::Error;

/// One triangle mesh (a person) to draw, borrowed from the caller.
#[derive(Debug, Clone, Copy)]
pub struct MeshInstance<'a> {
    /// Vertex positions in world space (camera space for the demo's front view), metres.
    pub vertices: &'a [[f32; 3]],
    /// Triangles as 0-based vertex indices; winding is not used for visibility.
    pub faces: &'a [[u32; 3]],
    /// Base (unlit) sRGB colour.
    pub colour: [u8; 3],
}

/// Everything one picture shows.
#[derive(Debug, Clone, Default)]
pub struct Scene<'a> {
    /// The meshes, in any order: the z-buffer decides what is in front.
    pub meshes: Vec<MeshInstance<'a>>,
}

impl Scene<'_> {
    /// All vertices of all meshes (e.g. for [`crate::Camera::side_view`]).
    pub fn vertices(&self) -> impl Iterator<Item = [f32; 3]> + '_ {
        self.meshes.iter().flat_map(|m| m.vertices.iter().copied())
    }
}

/// Unit vertex normals: the area-weighted sum of the normals of the faces around each vertex
/// (counter-clockwise faces seen from outside give outward normals). A vertex on no face, or
/// only on degenerate ones, gets `[0, 0, -1]` (towards the camera).
pub fn vertex_normals(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<Vec<[f32; 3]>, Error> {
    check_mesh(0, vertices, faces)?;
    Ok(vertex_normals_unchecked(vertices, faces))
}

/// [`vertex_normals`] for faces already checked by [`check_mesh`].
pub(crate) fn vertex_normals_unchecked(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut sum = vec![[0.0f32; 3]; vertices.len()];
    for f in faces {
        let [a, b, c] = f.map(|i| vertices[i as usize]);
        // The cross product's length is twice the area, so the sum is area-weighted.
        let n = cross(sub(b, a), sub(c, a));
        for &i in f {
            let s = &mut sum[i as usize];
            for k in 0..3 {
                s[k] += n[k];
            }
        }
    }
    sum.into_iter().map(|n| normalize(n).unwrap_or([0.0, 0.0, -1.0])).collect()
}

/// Errors on a face index past the vertex list or a non-finite vertex (`mesh` names the mesh).
pub(crate) fn check_mesh(
    mesh: usize,
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
) -> Result<(), Error> {
    if let Some(vertex) = vertices.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::NonFiniteVertex { mesh, vertex });
    }
    for (face, f) in faces.iter().enumerate() {
        if let Some(&index) = f.iter().find(|&&i| i as usize >= vertices.len()) {
            return Err(Error::FaceIndexOutOfRange {
                mesh,
                face,
                index,
                vertex_count: vertices.len(),
            });
        }
    }
    Ok(())
}

pub(crate) fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub(crate) fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `v / |v|`, or `None` for a zero (or non-finite) vector.
pub(crate) fn normalize(v: [f32; 3]) -> Option<[f32; 3]> {
    let len = dot(v, v).sqrt();
    (len > 0.0 && len.is_finite()).then(|| v.map(|x| x / len))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_meshes::octahedron;

    #[test]
    fn octahedron_vertex_normals_point_along_the_axes() {
        let (v, f) = octahedron();
        let n = vertex_normals(&v, &f).expect("valid mesh");
        for (p, n) in v.iter().zip(&n) {
            for k in 0..3 {
                assert!((p[k] - n[k]).abs() < 1e-6, "{p:?} vs {n:?}");
            }
        }
    }

    #[test]
    fn a_vertex_on_no_face_faces_the_camera() {
        let v = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [5.0, 5.0, 5.0]];
        let n = vertex_normals(&v, &[[0, 1, 2]]).expect("valid mesh");
        assert_eq!(n[3], [0.0, 0.0, -1.0]);
        // Right-hand rule: x × y = +z, i.e. away from the camera.
        assert_eq!(n[0], [0.0, 0.0, 1.0]);
    }

    #[test]
    fn bad_meshes_are_errors() {
        let v = [[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert_eq!(
            vertex_normals(&v, &[[0, 1, 2], [0, 3, 1]]),
            Err(Error::FaceIndexOutOfRange { mesh: 0, face: 1, index: 3, vertex_count: 3 })
        );
        let bad = [[0.0; 3], [1.0, f32::NAN, 0.0], [0.0, 1.0, 0.0]];
        assert_eq!(
            vertex_normals(&bad, &[[0, 1, 2]]),
            Err(Error::NonFiniteVertex { mesh: 0, vertex: 1 })
        );
    }

    #[test]
    fn scene_vertices_chain_all_meshes() {
        let a = [[1.0, 2.0, 3.0]];
        let b = [[4.0, 5.0, 6.0], [7.0, 8.0, 9.0]];
        let scene = Scene {
            meshes: vec![
                MeshInstance { vertices: &a, faces: &[], colour: [0; 3] },
                MeshInstance { vertices: &b, faces: &[], colour: [0; 3] },
            ],
        };
        assert_eq!(scene.vertices().count(), 3);
        assert_eq!(scene.vertices().last(), Some([7.0, 8.0, 9.0]));
    }
}
