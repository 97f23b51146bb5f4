//! Binary glTF 2.0 (`.glb`) of a crowd: one scene, one named node and mesh per person.
//!
//! Axis convention: the vertex data is written **unchanged** in camera space (x right, y down,
//! z forward — the same numbers as the per-person OBJ files), and a root node named
//! [`ROOT_NODE_NAME`] rotates it 180° about x (quaternion `[1, 0, 0, 0]`), which maps
//! `(x, y, z)` to `(x, −y, −z)`: glTF's y-up, camera-looks-down-−z frame. Viewers show the
//! people upright, facing the default glTF camera as they faced the photo's camera.

use serde_json::{Value, json};

use crate::Error;
use crate::scene::{check_mesh, vertex_normals_unchecked};

/// Name of the root node that carries the camera-space → glTF axis flip.
pub const ROOT_NODE_NAME: &str = "camera_to_gltf";

/// glTF constants (glTF 2.0 specification §3.6, §5.1).
pub(crate) const FLOAT: u32 = 5126;
pub(crate) const UNSIGNED_INT: u32 = 5125;
pub(crate) const ARRAY_BUFFER: u32 = 34962;
pub(crate) const ELEMENT_ARRAY_BUFFER: u32 = 34963;
pub(crate) const TRIANGLES: u32 = 4;
const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: &[u8; 4] = b"JSON";
const CHUNK_BIN: &[u8; 4] = b"BIN\0";

/// Roughness of every person's material: matte, like skin and clothes.
pub(crate) const ROUGHNESS: f32 = 0.8;

/// One person for [`write_glb`].
#[derive(Debug, Clone)]
pub struct GlbMesh<'a> {
    /// Name of the node, mesh and material (e.g. `person_0`).
    pub name: String,
    /// Camera-space vertex positions, metres.
    pub vertices: &'a [[f32; 3]],
    /// Triangles, 0-based vertex indices.
    pub faces: &'a [[u32; 3]],
    /// sRGB base colour.
    pub colour: [u8; 3],
}

/// Encodes the people as one `.glb`: per person a node, a mesh with one triangle primitive
/// (`POSITION` with its min/max, unit vertex `NORMAL`, `u32` indices) and a double-sided
/// metallic-0 / roughness-0.8 PBR material whose `baseColorFactor` is the colour converted from
/// sRGB to linear (glTF factors are linear), all under the axis-flip root node (see the module
/// docs). Errors on an empty, out-of-range or non-finite mesh, or a file over 4 GiB.
pub fn write_glb(meshes: &[GlbMesh]) -> Result<Vec<u8>, Error> {
    let mut bin = Vec::new();
    let mut buffer_views = Vec::new();
    let mut accessors = Vec::new();
    let mut gltf_meshes = Vec::new();
    let mut materials = Vec::new();
    let mut nodes = vec![json!({
        "name": ROOT_NODE_NAME,
        "rotation": [1.0, 0.0, 0.0, 0.0],
    })];
    for (i, m) in meshes.iter().enumerate() {
        check_mesh(i, m.vertices, m.faces)?;
        if m.vertices.is_empty() || m.faces.is_empty() {
            return Err(Error::EmptyMesh { mesh: i });
        }
        let normals = vertex_normals_unchecked(m.vertices, m.faces);
        let (min, max) = bounds(m.vertices);
        let position =
            push_view(&mut bin, &mut buffer_views, vec3_bytes(m.vertices), Some(ARRAY_BUFFER));
        let normal =
            push_view(&mut bin, &mut buffer_views, vec3_bytes(&normals), Some(ARRAY_BUFFER));
        let index_bytes = m.faces.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
        let index = push_view(&mut bin, &mut buffer_views, index_bytes, Some(ELEMENT_ARRAY_BUFFER));
        let first = accessors.len();
        accessors.push(json!({
            "bufferView": position, "componentType": FLOAT, "count": m.vertices.len(),
            "type": "VEC3", "min": min, "max": max,
        }));
        accessors.push(json!({
            "bufferView": normal, "componentType": FLOAT, "count": normals.len(), "type": "VEC3",
        }));
        accessors.push(json!({
            "bufferView": index, "componentType": UNSIGNED_INT, "count": m.faces.len() * 3,
            "type": "SCALAR",
        }));
        gltf_meshes.push(json!({
            "name": m.name,
            "primitives": [{
                "attributes": { "POSITION": first, "NORMAL": first + 1 },
                "indices": first + 2,
                "material": i,
                "mode": TRIANGLES,
            }],
        }));
        let [r, g, b] = m.colour.map(srgb_to_linear);
        materials.push(json!({
            "name": m.name,
            "pbrMetallicRoughness": {
                "baseColorFactor": [r, g, b, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": ROUGHNESS,
            },
            // Winding of predicted meshes is not guaranteed; never cull.
            "doubleSided": true,
        }));
        nodes.push(json!({ "name": m.name, "mesh": i }));
    }
    if !meshes.is_empty() {
        nodes[0]["children"] = json!((1..=meshes.len()).collect::<Vec<_>>());
    }
    let mut doc = json!({
        "asset": { "version": "2.0", "generator": "grouprec-render" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": nodes,
    });
    // Top-level arrays must not be empty (minItems 1), so they are only written when used.
    if !meshes.is_empty() {
        doc["meshes"] = Value::Array(gltf_meshes);
        doc["materials"] = Value::Array(materials);
        doc["accessors"] = Value::Array(accessors);
        doc["bufferViews"] = Value::Array(buffer_views);
        doc["buffers"] = json!([{ "byteLength": bin.len() }]);
    }
    assemble(&doc.to_string(), &bin)
}

/// Appends `bytes` to the BIN buffer as a new buffer view; returns the view's index. Every
/// element is 4 bytes, so views stay 4-byte aligned without padding. `target` is the view's
/// vertex or index target; `None` for data no draw call reads (animation samples, inverse
/// bind matrices), whose views carry none.
pub(crate) fn push_view(
    bin: &mut Vec<u8>,
    views: &mut Vec<Value>,
    bytes: Vec<u8>,
    target: Option<u32>,
) -> usize {
    let mut view = json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len() });
    if let Some(target) = target {
        view["target"] = json!(target);
    }
    views.push(view);
    bin.extend_from_slice(&bytes);
    views.len() - 1
}

pub(crate) fn vec3_bytes(v: &[[f32; 3]]) -> Vec<u8> {
    v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect()
}

/// Per-axis min and max (of a non-empty list), the values glTF requires on `POSITION`.
pub(crate) fn bounds(v: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    v.iter().fold(([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]), |(lo, hi), p| {
        ([0, 1, 2].map(|i| lo[i].min(p[i])), [0, 1, 2].map(|i| hi[i].max(p[i])))
    })
}

/// The sRGB transfer function, inverted (IEC 61966-2-1).
pub(crate) fn srgb_to_linear(c: u8) -> f32 {
    let c = f64::from(c) / 255.0;
    let linear = if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) };
    linear as f32
}

/// GLB container (glTF 2.0 specification §4.4): 12-byte header, JSON chunk padded with
/// spaces, then the BIN chunk (if any) padded with zeros, each chunk length a multiple of 4.
pub(crate) fn assemble(json: &str, bin: &[u8]) -> Result<Vec<u8>, Error> {
    let pad = |n: usize| (4 - n % 4) % 4;
    let json_len = json.len() + pad(json.len());
    let bin_len = bin.len() + pad(bin.len());
    let bin_chunk = if bin.is_empty() { 0 } else { 8 + bin_len };
    let total = 12 + 8 + json_len + bin_chunk;
    let as_u32 =
        |n: usize| u32::try_from(n).map_err(|_| Error::GlbTooLarge { bytes: total as u64 });
    let total_u32 = as_u32(total)?;
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(GLB_MAGIC);
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total_u32.to_le_bytes());
    out.extend_from_slice(&as_u32(json_len)?.to_le_bytes());
    out.extend_from_slice(CHUNK_JSON);
    out.extend_from_slice(json.as_bytes());
    out.resize(out.len() + pad(json.len()), b' ');
    if !bin.is_empty() {
        out.extend_from_slice(&as_u32(bin_len)?.to_le_bytes());
        out.extend_from_slice(CHUNK_BIN);
        out.extend_from_slice(bin);
        out.resize(out.len() + pad(bin.len()), 0);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::palette;
    use crate::test_meshes::{TestMesh, octahedron_at, square};

    fn u32_at(b: &[u8], at: usize) -> u32 {
        u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
    }

    /// Two people: an octahedron and a square at different places and colours.
    fn crowd() -> (Vec<TestMesh>, Vec<[u8; 3]>) {
        let people =
            vec![octahedron_at([0.3, -0.2, 5.0], 0.25), square(-1.0, -0.5, -0.2, 0.75, 7.5)];
        (people, vec![palette(0), [255, 0, 128]])
    }

    fn encode(people: &[TestMesh], colours: &[[u8; 3]]) -> Vec<u8> {
        let meshes: Vec<GlbMesh> = people
            .iter()
            .zip(colours)
            .enumerate()
            .map(|(i, ((v, f), &colour))| GlbMesh {
                name: format!("person_{i}"),
                vertices: v,
                faces: f,
                colour,
            })
            .collect();
        write_glb(&meshes).expect("valid meshes")
    }

    #[test]
    fn glb_container_is_aligned_and_padded() {
        let (people, colours) = crowd();
        let glb = encode(&people, &colours);
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(u32_at(&glb, 4), 2);
        assert_eq!(u32_at(&glb, 8) as usize, glb.len());
        let json_len = u32_at(&glb, 12) as usize;
        assert_eq!(&glb[16..20], b"JSON");
        assert_eq!(json_len % 4, 0);
        let json = std::str::from_utf8(&glb[20..20 + json_len]).expect("UTF-8 JSON");
        let doc: Value = serde_json::from_str(json.trim_end_matches(' ')).expect("JSON");
        assert!(json.len() - json.trim_end_matches(' ').len() < 4);
        let bin_at = 20 + json_len;
        assert_eq!(bin_at % 4, 0);
        let bin_len = u32_at(&glb, bin_at) as usize;
        assert_eq!(&glb[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(bin_len % 4, 0);
        assert_eq!(bin_at + 8 + bin_len, glb.len());
        // 6 + 4 vertices × (position + normal) × 12 bytes, (8 + 2) faces × 12 bytes.
        assert_eq!(bin_len, 10 * 24 + 10 * 12);
        assert_eq!(doc["buffers"][0]["byteLength"], json!(bin_len));
    }

    #[test]
    fn gltf_crate_reads_back_every_person_exactly() {
        let (people, colours) = crowd();
        let glb = encode(&people, &colours);
        let file = ::gltf::Gltf::from_slice(&glb).expect("a valid glTF");
        let blob = file.blob.as_deref();
        let doc = &file.document;
        assert_eq!(doc.scenes().count(), 1);
        assert_eq!(doc.meshes().count(), 2);
        assert_eq!(doc.nodes().count(), 3);

        let scene = doc.default_scene().expect("a default scene");
        let roots: Vec<_> = scene.nodes().collect();
        assert_eq!(roots.len(), 1);
        let root = &roots[0];
        assert_eq!(root.name(), Some(ROOT_NODE_NAME));
        let (t, r, s) = root.transform().decomposed();
        assert_eq!((t, r, s), ([0.0; 3], [1.0, 0.0, 0.0, 0.0], [1.0; 3]));

        let children: Vec<_> = root.children().collect();
        assert_eq!(children.len(), 2);
        for (i, node) in children.iter().enumerate() {
            let name = format!("person_{i}");
            assert_eq!(node.name(), Some(name.as_str()));
            let mesh = node.mesh().expect("a mesh per person");
            assert_eq!(mesh.name(), Some(name.as_str()));
            let prims: Vec<_> = mesh.primitives().collect();
            assert_eq!(prims.len(), 1);
            let prim = &prims[0];
            assert_eq!(prim.mode(), ::gltf::mesh::Mode::Triangles);
            let reader = prim.reader(|b| match b.source() {
                ::gltf::buffer::Source::Bin => blob,
                ::gltf::buffer::Source::Uri(_) => None,
            });
            let (v, f) = &people[i];
            let positions: Vec<[f32; 3]> = reader.read_positions().expect("positions").collect();
            assert_eq!(&positions, v, "data is camera space, flipped by the root node only");
            let indices: Vec<u32> = reader.read_indices().expect("indices").into_u32().collect();
            assert_eq!(indices, f.iter().flatten().copied().collect::<Vec<_>>());
            let normals: Vec<[f32; 3]> = reader.read_normals().expect("normals").collect();
            assert_eq!(normals.len(), v.len());
            for n in &normals {
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                assert!((len - 1.0).abs() < 1e-5);
            }
            let bb = prim.bounding_box();
            let expect_min = [0, 1, 2].map(|k| v.iter().map(|p| p[k]).fold(f32::MAX, f32::min));
            let expect_max = [0, 1, 2].map(|k| v.iter().map(|p| p[k]).fold(f32::MIN, f32::max));
            assert_eq!((bb.min, bb.max), (expect_min, expect_max));

            let pbr = prim.material().pbr_metallic_roughness();
            let c = colours[i].map(srgb_to_linear);
            assert_eq!(pbr.base_color_factor(), [c[0], c[1], c[2], 1.0]);
            assert_eq!(pbr.metallic_factor(), 0.0);
            assert_eq!(pbr.roughness_factor(), ROUGHNESS);
            assert!(prim.material().double_sided());
        }
    }

    #[test]
    fn octahedron_min_max_are_its_extremes() {
        let (people, colours) = crowd();
        let glb = encode(&people, &colours);
        let json_len = u32_at(&glb, 12) as usize;
        let doc: Value = serde_json::from_slice(&glb[20..20 + json_len]).expect("JSON");
        let acc = &doc["accessors"][0];
        let num = |v: &Value| v.as_f64().expect("number") as f32;
        let min: Vec<f32> = acc["min"].as_array().expect("min").iter().map(num).collect();
        let max: Vec<f32> = acc["max"].as_array().expect("max").iter().map(num).collect();
        // Centre (0.3, -0.2, 5) ± 0.25 on each axis, to f32.
        assert_eq!(min, vec![0.3 - 0.25, -0.2 - 0.25, 5.0 - 0.25]);
        assert_eq!(max, vec![0.3 + 0.25, -0.2 + 0.25, 5.0 + 0.25]);
    }

    #[test]
    fn srgb_to_linear_matches_the_standard() {
        assert_eq!(srgb_to_linear(0), 0.0);
        assert_eq!(srgb_to_linear(255), 1.0);
        assert!((srgb_to_linear(128) - 0.215_860_5).abs() < 1e-6);
        assert!((srgb_to_linear(10) - 10.0 / 255.0 / 12.92).abs() < 1e-7);
    }

    #[test]
    fn no_people_is_a_valid_empty_scene() {
        let glb = write_glb(&[]).expect("empty crowd");
        let file = ::gltf::Gltf::from_slice(&glb).expect("a valid glTF");
        assert_eq!(file.document.meshes().count(), 0);
        assert_eq!(file.document.nodes().count(), 1);
        assert!(file.blob.is_none());
        assert_eq!(u32_at(&glb, 8) as usize, glb.len());
    }

    #[test]
    fn bad_people_are_errors() {
        let (v, f) = octahedron_at([0.0; 3], 1.0);
        let mesh =
            |vertices, faces| GlbMesh { name: "p".to_owned(), vertices, faces, colour: [1, 2, 3] };
        let ok = mesh(&v, &f);
        assert_eq!(write_glb(&[ok.clone(), mesh(&v, &[])]), Err(Error::EmptyMesh { mesh: 1 }));
        assert!(matches!(
            write_glb(&[ok, mesh(&v, &[[0, 1, 6]])]),
            Err(Error::FaceIndexOutOfRange { mesh: 1, index: 6, .. })
        ));
        let nan = [[f32::NAN; 3]];
        assert!(matches!(
            write_glb(&[mesh(&nan, &[[0, 0, 0]])]),
            Err(Error::NonFiniteVertex { mesh: 0, vertex: 0 })
        ));
    }
}
