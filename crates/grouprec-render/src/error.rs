//! The one error type of the crate: bad input is reported, never a panic.

/// What can be wrong with the meshes, images or options handed in.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A face names a vertex the mesh does not have.
    #[error(
        "mesh {mesh}: face {face} refers to vertex {index}, but the mesh has {vertex_count} vertices"
    )]
    FaceIndexOutOfRange {
        /// Index of the mesh in the input list.
        mesh: usize,
        /// Index of the face in that mesh.
        face: usize,
        /// The offending (0-based) vertex index.
        index: u32,
        /// How many vertices the mesh has.
        vertex_count: usize,
    },
    /// A vertex has a NaN or infinite coordinate.
    #[error("mesh {mesh}: vertex {vertex} has a non-finite coordinate")]
    NonFiniteVertex {
        /// Index of the mesh in the input list.
        mesh: usize,
        /// Index of the vertex in that mesh.
        vertex: usize,
    },
    /// glTF accessors hold at least one element, so a GLB mesh needs vertices and faces.
    #[error("mesh {mesh} has no vertices or no faces")]
    EmptyMesh {
        /// Index of the mesh in the input list.
        mesh: usize,
    },
    /// A skeleton edge names a joint that is not in the point list.
    #[error("skeleton edge {edge} refers to joint {index}, but there are {joint_count} joints")]
    EdgeIndexOutOfRange {
        /// Index of the edge.
        edge: usize,
        /// The offending joint index.
        index: usize,
        /// How many 2D points were given.
        joint_count: usize,
    },
    /// The background's size is not the camera's image size.
    #[error("background is {got_width}x{got_height}, the camera's image is {width}x{height}")]
    BackgroundSize {
        /// Camera image width.
        width: u32,
        /// Camera image height.
        height: u32,
        /// Background width.
        got_width: u32,
        /// Background height.
        got_height: u32,
    },
    /// An RGBA8 buffer's length is not `width * height * 4`.
    #[error("an RGBA8 buffer of {len} bytes does not hold {width}x{height} pixels")]
    BufferSize {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// Length of the buffer handed in.
        len: usize,
    },
    /// A camera, render option or style value is out of its range.
    #[error("invalid {what}: {why}")]
    Invalid {
        /// Which value.
        what: &'static str,
        /// What its range is.
        why: String,
    },
    /// GLB lengths are `u32`, so a file cannot exceed 4 GiB.
    #[error("the GLB would be {bytes} bytes, over the format's 4 GiB limit")]
    GlbTooLarge {
        /// Size the file would have.
        bytes: u64,
    },
}
