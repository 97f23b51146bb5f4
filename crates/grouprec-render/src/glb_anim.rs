//! Binary glTF 2.0 of animated, skinned characters: per character a skeleton of joint nodes,
//! a mesh skinned to it (four joints per vertex), and one animation with a rotation channel
//! per joint, a translation channel on the root joint and a step-interpolated scale channel
//! that shows the character only while it is seen — what a tracked person of a clip becomes.
//!
//! Axes as [`crate::write_glb`]: the skeletons in the camera frame under the
//! [`crate::ROOT_NODE_NAME`] node, which turns them to glTF's y-up. The skinned mesh nodes are
//! roots of the scene, as the glTF specification asks (a skinned mesh follows its joints, not
//! its node's parents). The skin's inverse bind matrices are the rest pose's joint positions
//! negated (joints at rest carry no rotation), so a viewer's skinning is the body model's
//! linear blend skinning.

use serde_json::{Value, json};

use crate::Error;
use crate::glb::{
    ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, FLOAT, ROOT_NODE_NAME, ROUGHNESS, TRIANGLES, UNSIGNED_INT,
    assemble, bounds, push_view, srgb_to_linear, vec3_bytes,
};
use crate::scene::{check_mesh, vertex_normals_unchecked};

const UNSIGNED_BYTE: u32 = 5121;

/// One animated character for [`write_animated_glb`].
#[derive(Debug, Clone)]
pub struct AnimatedCharacter<'a> {
    /// Name of its root node, mesh, skin and animation (e.g. `track_3`).
    pub name: String,
    /// Rest-pose vertices (body frame, metres).
    pub vertices: &'a [[f32; 3]],
    /// Triangles.
    pub faces: &'a [[u32; 3]],
    /// Joint names.
    pub joint_names: &'a [&'a str],
    /// Parent of each joint (`None`: the root; a parent precedes its children).
    pub parents: &'a [Option<usize>],
    /// Rest-pose joint positions (body frame).
    pub joints: &'a [[f32; 3]],
    /// Per vertex its four joints and their weights (summing to 1).
    pub skin: (&'a [[u8; 4]], &'a [[f32; 4]]),
    /// Sample times, seconds, strictly increasing.
    pub times: &'a [f32],
    /// Per sample, per joint, its rotation relative to its parent as a unit quaternion
    /// `[x, y, z, w]`.
    pub rotations: &'a [Vec<[f32; 4]>],
    /// Per sample, the root joint's position (camera frame).
    pub root_positions: &'a [[f32; 3]],
    /// When it disappears (shown from its first sample to here); `None`: to the end.
    pub hidden_from: Option<f32>,
    /// sRGB colour.
    pub colour: [u8; 3],
}

fn invalid(name: &str, why: String) -> Error {
    Error::Invalid { what: "animated character", why: format!("{name}: {why}") }
}

fn check(c: &AnimatedCharacter<'_>, index: usize) -> Result<(), Error> {
    check_mesh(index, c.vertices, c.faces)?;
    if c.vertices.is_empty() || c.faces.is_empty() {
        return Err(Error::EmptyMesh { mesh: index });
    }
    let j = c.joints.len();
    if j == 0 || c.parents.len() != j || c.joint_names.len() != j || j > 256 {
        return Err(invalid(&c.name, format!("{j} joints, {} parents", c.parents.len())));
    }
    if c.parents.iter().enumerate().any(|(k, p)| p.is_some_and(|p| p >= k)) {
        return Err(invalid(&c.name, "a parent must precede its child".into()));
    }
    if c.skin.0.len() != c.vertices.len() || c.skin.1.len() != c.vertices.len() {
        return Err(invalid(&c.name, "one skin entry per vertex".into()));
    }
    if c.skin.0.iter().flatten().any(|&k| usize::from(k) >= j) {
        return Err(invalid(&c.name, "a skin joint out of range".into()));
    }
    let t = c.times.len();
    if t == 0 || c.rotations.len() != t || c.root_positions.len() != t {
        return Err(invalid(&c.name, format!("{t} times, {} rotations", c.rotations.len())));
    }
    if c.times.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        || c.times.iter().any(|x| !x.is_finite())
    {
        return Err(invalid(&c.name, "sample times must increase strictly".into()));
    }
    if c.rotations.iter().any(|r| r.len() != j) {
        return Err(invalid(&c.name, "one rotation per joint per sample".into()));
    }
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !c.rotations.iter().flatten().all(|q| finite(q))
        || !c.root_positions.iter().all(|p| finite(p))
    {
        return Err(invalid(&c.name, "a non-finite sample".into()));
    }
    if c.hidden_from
        .is_some_and(|h| h.partial_cmp(&c.times[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(invalid(&c.name, "hidden before it is shown".into()));
    }
    Ok(())
}

/// Encodes the characters as one `.glb` (module docs). Errors name the character and what is
/// wrong: empty or out-of-range meshes, a bad tree, sample counts that disagree, non-finite
/// or non-increasing samples.
pub fn write_animated_glb(characters: &[AnimatedCharacter<'_>]) -> Result<Vec<u8>, Error> {
    let mut bin = Vec::new();
    let (mut views, mut accessors, mut nodes) = (Vec::new(), Vec::new(), Vec::new());
    let (mut meshes, mut materials, mut skins, mut animations) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    nodes.push(json!({ "name": ROOT_NODE_NAME, "rotation": [1.0, 0.0, 0.0, 0.0] }));
    let mut roots = Vec::new();
    let mut mesh_nodes = Vec::new();
    for (ci, c) in characters.iter().enumerate() {
        check(c, ci)?;
        let mut accessor = |bytes: Vec<u8>, target: Option<u32>, meta: Value| -> usize {
            let view = push_view(&mut bin, &mut views, bytes, target);
            let mut a = meta;
            a["bufferView"] = json!(view);
            accessors.push(a);
            accessors.len() - 1
        };
        // Mesh.
        let normals = vertex_normals_unchecked(c.vertices, c.faces);
        let (min, max) = bounds(c.vertices);
        let count = c.vertices.len();
        let position = accessor(
            vec3_bytes(c.vertices),
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": count, "type": "VEC3", "min": min, "max": max}),
        );
        let normal = accessor(
            vec3_bytes(&normals),
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": count, "type": "VEC3"}),
        );
        let joints0 = accessor(
            c.skin.0.iter().flatten().copied().collect(),
            Some(ARRAY_BUFFER),
            json!({"componentType": UNSIGNED_BYTE, "count": count, "type": "VEC4"}),
        );
        let weights0 = accessor(
            c.skin.1.iter().flatten().flat_map(|w| w.to_le_bytes()).collect(),
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": count, "type": "VEC4"}),
        );
        let indices = accessor(
            c.faces.iter().flatten().flat_map(|i| i.to_le_bytes()).collect(),
            Some(ELEMENT_ARRAY_BUFFER),
            json!({"componentType": UNSIGNED_INT, "count": c.faces.len() * 3, "type": "SCALAR"}),
        );
        let [r, g, b] = c.colour.map(srgb_to_linear);
        materials.push(json!({
            "name": c.name,
            "pbrMetallicRoughness": {
                "baseColorFactor": [r, g, b, 1.0], "metallicFactor": 0.0,
                "roughnessFactor": ROUGHNESS,
            },
            "doubleSided": true,
        }));
        meshes.push(json!({
            "name": c.name,
            "primitives": [{
                "attributes": {
                    "POSITION": position, "NORMAL": normal, "JOINTS_0": joints0,
                    "WEIGHTS_0": weights0,
                },
                "indices": indices, "material": ci, "mode": TRIANGLES,
            }],
        }));
        // Skeleton: the character node, its joints (rest offsets), the skinned mesh node.
        let character = nodes.len();
        roots.push(character);
        let first_joint = character + 1;
        let offsets: Vec<[f32; 3]> = c
            .joints
            .iter()
            .zip(c.parents)
            .map(|(j, p)| match p {
                Some(p) => std::array::from_fn(|k| j[k] - c.joints[*p][k]),
                None => *j,
            })
            .collect();
        nodes.push(json!({ "name": c.name }));
        for (k, name) in c.joint_names.iter().enumerate() {
            let children: Vec<usize> = (0..c.joints.len())
                .filter(|&m| c.parents[m] == Some(k))
                .map(|m| first_joint + m)
                .collect();
            let mut node =
                json!({ "name": format!("{}_{name}", c.name), "translation": offsets[k] });
            if !children.is_empty() {
                node["children"] = json!(children);
            }
            nodes.push(node);
        }
        mesh_nodes.push(nodes.len());
        nodes.push(json!({ "name": format!("{}_mesh", c.name), "mesh": ci, "skin": ci }));
        let top: Vec<usize> = (0..c.joints.len())
            .filter(|&k| c.parents[k].is_none())
            .map(|k| first_joint + k)
            .collect();
        nodes[character]["children"] = json!(top);
        let inverse_bind: Vec<u8> = c
            .joints
            .iter()
            .flat_map(|j| {
                // column-major 4×4: identity with translation −j
                [
                    1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -j[0], -j[1],
                    -j[2], 1.0,
                ]
            })
            .flat_map(|x: f32| x.to_le_bytes())
            .collect();
        let ibm = accessor(
            inverse_bind,
            None,
            json!({"componentType": FLOAT, "count": c.joints.len(), "type": "MAT4"}),
        );
        skins.push(json!({
            "name": c.name,
            "inverseBindMatrices": ibm,
            "joints": (first_joint..first_joint + c.joints.len()).collect::<Vec<_>>(),
            "skeleton": first_joint,
        }));
        // Animation.
        let t = c.times.len();
        let (t0, t1) = (c.times[0], c.times[t - 1]);
        let times = accessor(
            c.times.iter().flat_map(|x| x.to_le_bytes()).collect(),
            None,
            json!({"componentType": FLOAT, "count": t, "type": "SCALAR", "min": [t0], "max": [t1]}),
        );
        let mut samplers = Vec::new();
        let mut channels = Vec::new();
        for k in 0..c.joints.len() {
            let values = accessor(
                c.rotations.iter().flat_map(|r| r[k]).flat_map(|x| x.to_le_bytes()).collect(),
                None,
                json!({"componentType": FLOAT, "count": t, "type": "VEC4"}),
            );
            samplers.push(json!({ "input": times, "output": values, "interpolation": "LINEAR" }));
            channels.push(json!({
                "sampler": samplers.len() - 1,
                "target": { "node": first_joint + k, "path": "rotation" },
            }));
        }
        let root = (0..c.joints.len()).find(|&k| c.parents[k].is_none()).unwrap_or(0);
        let root_values = accessor(
            vec3_bytes(c.root_positions),
            None,
            json!({"componentType": FLOAT, "count": t, "type": "VEC3"}),
        );
        samplers.push(json!({ "input": times, "output": root_values, "interpolation": "LINEAR" }));
        channels.push(json!({
            "sampler": samplers.len() - 1,
            "target": { "node": first_joint + root, "path": "translation" },
        }));
        // Visibility: scale 0 before the first sample (from 0 s) and from `hidden_from`.
        let mut keys: Vec<(f32, f32)> = Vec::new();
        if t0 > 0.0 {
            keys.push((0.0, 0.0));
        }
        keys.push((t0, 1.0));
        if let Some(h) = c.hidden_from {
            keys.push((h, 0.0));
        }
        let key_times = accessor(
            keys.iter().flat_map(|k| k.0.to_le_bytes()).collect(),
            None,
            json!({
                "componentType": FLOAT, "count": keys.len(), "type": "SCALAR",
                "min": [keys[0].0], "max": [keys[keys.len() - 1].0],
            }),
        );
        let scales = accessor(
            keys.iter().flat_map(|k| [k.1; 3]).flat_map(|x| x.to_le_bytes()).collect(),
            None,
            json!({"componentType": FLOAT, "count": keys.len(), "type": "VEC3"}),
        );
        samplers.push(json!({ "input": key_times, "output": scales, "interpolation": "STEP" }));
        channels.push(json!({
            "sampler": samplers.len() - 1,
            "target": { "node": character, "path": "scale" },
        }));
        animations.push(json!({ "name": c.name, "samplers": samplers, "channels": channels }));
    }
    if !roots.is_empty() {
        nodes[0]["children"] = json!(roots);
    }
    let mut doc = json!({
        "asset": { "version": "2.0", "generator": "grouprec-render" },
        "scene": 0,
        "scenes": [{ "nodes": std::iter::once(0).chain(mesh_nodes).collect::<Vec<_>>() }],
        "nodes": nodes,
    });
    if !characters.is_empty() {
        doc["meshes"] = Value::Array(meshes);
        doc["materials"] = Value::Array(materials);
        doc["skins"] = Value::Array(skins);
        doc["animations"] = Value::Array(animations);
        doc["accessors"] = Value::Array(accessors);
        doc["bufferViews"] = Value::Array(views);
        doc["buffers"] = json!([{ "byteLength": bin.len() }]);
    }
    assemble(&doc.to_string(), &bin)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn a_two_joint_character_is_valid_gltf_and_bad_samples_are_named() {
        let vertices = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.5, 0.0], [0.1, 0.5, 0.0]];
        let faces = [[0, 1, 2], [1, 3, 2]];
        let skin_joints = [[0, 1, 0, 0]; 4];
        let skin_weights = [
            [1.0, 0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.5, 0.5, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
        ];
        let rotations = vec![vec![[0.0, 0.0, 0.0, 1.0]; 2]; 3];
        let c = AnimatedCharacter {
            name: "track_1".into(),
            vertices: &vertices,
            faces: &faces,
            joint_names: &["root", "top"],
            parents: &[None, Some(0)],
            joints: &[[0.05, 0.0, 0.0], [0.05, 0.5, 0.0]],
            skin: (&skin_joints, &skin_weights),
            times: &[0.0, 0.1, 0.2],
            rotations: &rotations,
            root_positions: &[[0.0, 0.0, 5.0]; 3],
            hidden_from: Some(0.3),
            colour: [200, 100, 50],
        };
        let glb = write_animated_glb(std::slice::from_ref(&c)).unwrap();
        let file = ::gltf::Gltf::from_slice(&glb).expect("valid glTF");
        let scene = file.document.default_scene().unwrap();
        let roots: Vec<_> = scene.nodes().map(|n| n.name().unwrap_or("").to_owned()).collect();
        assert_eq!(roots, [ROOT_NODE_NAME, "track_1_mesh"], "skinned mesh nodes are roots");
        let anim = file.document.animations().next().unwrap();
        assert_eq!(anim.channels().count(), 2 + 2);
        // inconsistent samples are refused, naming the character
        let short = vec![vec![[0.0, 0.0, 0.0, 1.0]; 2]; 2];
        let bad = AnimatedCharacter { rotations: &short, ..c.clone() };
        let err = write_animated_glb(&[bad]).unwrap_err().to_string();
        assert!(err.contains("track_1") && err.contains("3 times, 2 rotations"), "{err}");
        let bad = AnimatedCharacter { times: &[0.0, 0.2, 0.1], ..c.clone() };
        assert!(write_animated_glb(&[bad]).unwrap_err().to_string().contains("increase strictly"));
        let bad = AnimatedCharacter { parents: &[Some(1), None], ..c };
        assert!(write_animated_glb(&[bad]).unwrap_err().to_string().contains("precede"));
    }
}
