//! Clips: track ids handed to the people the tracker matched, per-track sequences (one shape,
//! smoothed rotations and translation, short tracks left as predicted), and a clip of frames
//! through the pipeline with its files.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use grouprec_image::{Rgb, RgbImage};
use grouprec_model::ModelKind;
use grouprec_track::smooth::OneEuro;

use crate::clip::{ClipOptions, ClipRecord, ClipTracker, Smoothing};
use crate::reconstruct::{Person, Reconstruction};
use crate::schema::{GroupSlot, ImageResult};
use crate::{BoxSource, ModelWeights, PersonBox, Pipeline, PipelineOptions};

fn noise(i: usize) -> f32 {
    (((i as f64 * 12.9898).sin() * 43_758.545_3).rem_euclid(1.0) * 2.0 - 1.0) as f32
}

/// A person at `x` px with translation `z` m, pose noise `jitter` rad on every joint.
fn person(x: f64, score: f64, t: usize, jitter: f32, betas: f32) -> Person {
    let pose: Vec<f32> = (0..72).map(|k| 0.2 + jitter * noise(t * 72 + k)).collect();
    let translation = [0.01 * x as f32, 0.0, 5.0 + 0.05 * noise(7 * t + 1)];
    Person {
        bbox: [x, 100.0, x + 50.0, 250.0],
        score,
        group: GroupSlot { sample: 0, slot: 0 },
        pose: Some(pose),
        betas: Some(vec![betas; 10]),
        translation,
        joints_3d: vec![[translation[0] + 0.1, translation[1], translation[2]]; 26],
        keypoints_2d: vec![[0.0, 0.0]; 26],
        vertices: None,
        track_id: None,
    }
}

fn jitter(v: &[f32]) -> f32 {
    v.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).sum::<f32>() / (v.len() - 2) as f32
}

#[test]
fn people_get_the_ids_of_their_tracks_and_each_track_one_smoothed_sequence() {
    let mut clip = ClipTracker::new(ClipOptions::default());
    let mut ids = Vec::new();
    for t in 0..30 {
        let x = t as f64 * 6.0;
        let mut people = vec![
            person(100.0 + x, 0.9, t, 0.05, 1.0),
            person(600.0 - x, if t % 2 == 0 { 0.9 } else { 0.7 }, t + 100, 0.05, 2.0),
        ];
        if (10..13).contains(&t) {
            people.push(person(1200.0, 0.95, t, 0.0, 0.0)); // a passer-by for 3 frames
        }
        let mut rec = Reconstruction { people, ..Default::default() };
        clip.add(&mut rec);
        ids.push(rec.people.iter().map(|p| p.track_id).collect::<Vec<_>>());
    }
    // Both born on the first frame (confirmed at once); the passer-by confirmed on its
    // second frame.
    assert_eq!(ids[0], [Some(1), Some(2)]);
    assert_eq!(ids[10], [Some(1), Some(2), None]);
    assert_eq!(ids[11], [Some(1), Some(2), Some(3)]);
    assert!(ids.iter().skip(13).all(|f| f == &[Some(1), Some(2)]));
    let tracks = clip.finish();
    assert_eq!(
        tracks.iter().map(|t| (t.id, t.frames.len())).collect::<Vec<_>>(),
        [(1, 30), (2, 30), (3, 2)]
    );
    let (a, b, short) = (&tracks[0], &tracks[1], &tracks[2]);
    assert!(a.smoothed && b.smoothed && !short.smoothed, "short tracks are left as predicted");
    // one shape per track: the score-weighted mean (here constant)
    assert_eq!(a.betas.as_deref(), Some(&[1.0f32; 10][..]));
    assert_eq!(b.betas.as_deref(), Some(&[2.0f32; 10][..]));
    // smoothing on rotations and translation: less jitter than the predictions had
    let raw: Vec<f32> = (0..30).map(|t| person(0.0, 0.9, t, 0.05, 1.0).pose.unwrap()[5]).collect();
    let smoothed: Vec<f32> = a.poses.as_ref().unwrap().iter().map(|p| p[5]).collect();
    assert!(jitter(&smoothed) < 0.5 * jitter(&raw), "{} vs {}", jitter(&smoothed), jitter(&raw));
    let raw_z: Vec<f32> = (0..30).map(|t| person(0.0, 0.9, t, 0.0, 0.0).translation[2]).collect();
    let z: Vec<f32> = a.translation.iter().map(|t| t[2]).collect();
    assert!(jitter(&z) < 0.5 * jitter(&raw_z));
    // the joints are kept without translation
    assert!((a.joints[0][0][0] - 0.1).abs() < 0.05, "{:?}", a.joints[0][0]);
}

#[test]
fn smoothing_off_keeps_every_value_and_the_weighted_shape() {
    let options = ClipOptions { smoothing: Smoothing::Off, ..ClipOptions::default() };
    let mut clip = ClipTracker::new(options);
    let mut expected = Vec::new();
    for t in 0..6 {
        let p = person(100.0 + 3.0 * t as f64, if t < 3 { 0.9 } else { 0.6 }, t, 0.05, t as f32);
        expected.push(p.pose.clone().unwrap());
        clip.add(&mut Reconstruction { people: vec![p], ..Default::default() });
    }
    let tracks = clip.finish();
    assert_eq!(tracks.len(), 1);
    let poses = tracks[0].poses.as_ref().unwrap();
    assert_eq!(poses, &expected);
    assert!(!tracks[0].smoothed);
    // (0.9 · (0 + 1 + 2) + 0.6 · (3 + 4 + 5)) / (3 · 0.9 + 3 · 0.6)
    let mean = (0.9 * 3.0 + 0.6 * 12.0) / 4.5;
    assert!((tracks[0].betas.as_ref().unwrap()[0] - mean).abs() < 1e-5);
    // bad settings are refused with the flag's name
    let bad = ClipOptions {
        smoothing: Smoothing::OneEuro(OneEuro { min_cutoff: -1.0, ..OneEuro::default() }),
        ..ClipOptions::default()
    };
    assert!(bad.validate().unwrap_err().to_string().contains("min_cutoff"));
    let mut fps = ClipOptions::default();
    fps.tracker.frame_rate = 0.0;
    assert!(fps.validate().unwrap_err().to_string().contains("--fps"));
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-clip-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_clip_of_frames_writes_track_ids_tracks_and_the_clip_record() {
    let dir = scratch("frames");
    let frames_dir = dir.join("frames");
    std::fs::create_dir_all(&frames_dir).unwrap();
    let mut by_name = BTreeMap::new();
    let mut frames = Vec::new();
    for t in 0..8 {
        let name = format!("frame_{t:03}.png");
        let path = frames_dir.join(&name);
        if t == 4 {
            std::fs::write(&path, b"not a png").unwrap(); // a frame that cannot be read
        } else {
            RgbImage::from_fn(320, 240, |x, y| Rgb([(x % 250) as u8, (y % 200) as u8, 90]))
                .save(&path)
                .unwrap();
        }
        let x = 20.0 + 8.0 * t as f64;
        by_name.insert(
            name,
            vec![
                PersonBox { bbox: [x, 40.0, x + 50.0, 200.0], score: 0.9 },
                PersonBox { bbox: [250.0 - x, 30.0, 300.0 - x, 190.0], score: 0.8 },
            ],
        );
        frames.push(path);
    }
    let boxes = BoxSource::Given { origin: "boxes.json".into(), min_score: 0.0, by_name };
    let mut options = PipelineOptions::new(ModelKind::RelationJoint, ModelWeights::Random, boxes);
    options.pictures = false;
    let pipeline = Pipeline::load(options, &grouprec_device::flex()).unwrap();
    let out = dir.join("out");
    let mut heard = 0;
    let summary =
        pipeline.run_clip(&frames, &out, 3, &ClipOptions::default(), |_, _| heard += 1).unwrap();
    assert_eq!((summary.written, summary.failed.len(), heard), (7, 1, 8));
    assert!(summary.failed[0].0.ends_with("frame_004.png"));
    // both people tracked through the clip, the unreadable frame a gap in their frames
    let ids: Vec<u64> = summary.tracks.iter().map(|t| t.id).collect();
    assert_eq!(ids, [1, 2]);
    assert_eq!(summary.tracks[0].frames, [0, 1, 2, 3, 5, 6, 7]);
    let record: ClipRecord =
        serde_json::from_slice(&std::fs::read(out.join("clip.json")).unwrap()).unwrap();
    assert_eq!((record.frames.len(), record.tracks.len(), record.fps), (8, 2, 30.0));
    assert_eq!(record.frames[4].result, None);
    assert_eq!(record.frames[2].track_ids, [Some(1), Some(2)]);
    assert_eq!(record.tracks[0].file, "tracks/1.npz");
    assert!(record.smoothing.starts_with("one_euro("));
    let frame: ImageResult =
        serde_json::from_slice(&std::fs::read(out.join("frame_002.json")).unwrap()).unwrap();
    assert_eq!(frame.people.iter().map(|p| p.track_id).collect::<Vec<_>>(), [Some(1), Some(2)]);
    // the track file: the joint model's members
    let mut archive =
        zip::ZipArchive::new(std::fs::File::open(out.join("tracks/2.npz")).unwrap()).unwrap();
    let mut names: Vec<String> = archive.file_names().map(|n| n.unwrap().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["frames.npy", "joints.npy", "mocap_framerate.npy", "trans.npy"]);
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut archive.by_name("joints.npy").unwrap(), &mut bytes).unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(npy.shape(), [7, 14, 3]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A track of `t` frames with varied poses on the surrogate (whose `posedirs` are zero, so
/// the rig's linear blend skinning is the model's own).
fn smpl_track(t: usize) -> crate::clip::TrackSequence {
    crate::clip::TrackSequence {
        id: 3,
        frames: (0..t).map(|f| 2 + 2 * f).collect(),
        scores: vec![0.9; t],
        poses: Some((0..t).map(|f| (0..72).map(|k| 0.4 * noise(f * 72 + k)).collect()).collect()),
        betas: Some(vec![0.5, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        translation: (0..t).map(|f| [0.1 * f as f32, 0.2, 6.0]).collect(),
        joints: vec![Vec::new(); t],
        smoothed: true,
    }
}

#[test]
fn the_animated_gltf_skins_each_frame_as_the_body_model_poses_it() {
    use burn::prelude::*;
    use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};
    let body = BodyModel::surrogate();
    let track = smpl_track(4);
    let files =
        crate::clip::track_animations(std::slice::from_ref(&track), &body.data, 30.0, 20).unwrap();
    let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["tracks/3.bvh", "clip.glb"]);
    let glb = &files[1].1;
    let file = gltf::Gltf::from_slice(glb).expect("a valid glTF");
    let blob = file.blob.as_deref();
    let doc = &file.document;
    assert_eq!((doc.skins().count(), doc.animations().count()), (1, 1));
    let skin = doc.skins().next().unwrap();
    let joints: Vec<gltf::Node<'_>> = skin.joints().collect();
    assert_eq!(joints.len(), 24);
    let animation = doc.animations().next().unwrap();
    assert_eq!(animation.channels().count(), 24 + 2, "a rotation per joint, root, visibility");
    // Frame 2's sample of every channel.
    let k = 2;
    let mut rotation = vec![[0.0f32, 0.0, 0.0, 1.0]; 24];
    let mut root = [0.0f32; 3];
    let mut scale_keys = Vec::new();
    for channel in animation.channels() {
        let reader = channel.reader(|_| blob);
        let target = channel.target().node().index();
        let times: Vec<f32> = reader.read_inputs().unwrap().collect();
        match reader.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Rotations(r) => {
                assert_eq!(times, [2.0, 4.0, 6.0, 8.0].map(|f| f / 30.0));
                let j = joints.iter().position(|n| n.index() == target).unwrap();
                rotation[j] = r.into_f32().nth(k).unwrap();
            }
            gltf::animation::util::ReadOutputs::Translations(t) => {
                root = t.into_iter().nth(k).unwrap()
            }
            gltf::animation::util::ReadOutputs::Scales(s) => {
                scale_keys = times.into_iter().zip(s.map(|v| v[0])).collect::<Vec<_>>();
            }
            _ => panic!("morph-target weights in a skinned character"),
        }
    }
    // hidden before its first frame (2) and after its last (8) of the 20
    assert_eq!(scale_keys, [(0.0, 0.0), (2.0 / 30.0, 1.0), (9.0 / 30.0, 0.0)]);
    // Forward kinematics over the joint nodes, then skinning with the file's weights.
    let parents = grouprec_smpl::data::SMPL_PARENTS;
    let mut world: Vec<nalgebra::Matrix4<f32>> = Vec::with_capacity(24);
    for (j, node) in joints.iter().enumerate() {
        let (t, _, _) = node.transform().decomposed();
        let t = if j == 0 { root } else { t };
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            rotation[j][3],
            rotation[j][0],
            rotation[j][1],
            rotation[j][2],
        ));
        let local = nalgebra::Translation3::from(nalgebra::Vector3::from(t)).to_homogeneous()
            * q.to_homogeneous();
        world.push(match usize::try_from(parents[j]) {
            Ok(p) => world[p] * local,
            Err(_) => local,
        });
    }
    let ibm: Vec<[[f32; 4]; 4]> =
        skin.reader(|_| blob).read_inverse_bind_matrices().unwrap().collect();
    let mesh = doc.meshes().next().unwrap();
    let prim = mesh.primitives().next().unwrap();
    let reader = prim.reader(|_| blob);
    let rest: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
    let skin_joints: Vec<[u16; 4]> = reader.read_joints(0).unwrap().into_u16().collect();
    let skin_weights: Vec<[f32; 4]> = reader.read_weights(0).unwrap().into_f32().collect();
    let skinned: Vec<nalgebra::Vector3<f32>> = rest
        .iter()
        .zip(skin_joints.iter().zip(&skin_weights))
        .map(|(v, (js, ws))| {
            let p = nalgebra::Vector4::new(v[0], v[1], v[2], 1.0);
            let mut out = nalgebra::Vector4::zeros();
            for (j, w) in js.iter().zip(ws) {
                let m = world[usize::from(*j)] * nalgebra::Matrix4::from(ibm[usize::from(*j)]);
                out += *w * (m * p);
            }
            out.xyz()
        })
        .collect();
    // The body model's own mesh of the same pose, shape and translation.
    let device = grouprec_device::flex();
    let smpl = Smpl::new(&body, &device);
    let pose = track.poses.as_ref().unwrap()[k].clone();
    let out = smpl.forward(SmplInput {
        betas: Tensor::<1>::from_floats(track.betas.as_deref().unwrap(), &device).reshape([1, 10]),
        pose: Pose::AxisAngle(Tensor::<1>::from_floats(pose.as_slice(), &device).reshape([1, 72])),
        translation: Some(
            Tensor::<1>::from_floats(track.translation[k].as_slice(), &device).reshape([1, 3]),
        ),
    });
    let expected: Vec<f32> = out.vertices.into_data().iter::<f32>().collect();
    let worst = skinned
        .iter()
        .enumerate()
        .map(|(i, v)| (0..3).map(|c| (v[c] - expected[3 * i + c]).abs()).fold(0.0f32, f32::max))
        .fold(0.0f32, f32::max);
    // four strongest weights of each vertex (the surrogate's fifth onwards are left out)
    assert!(worst < 2e-3, "largest vertex difference {worst} m");
    // The BVH: SMPL's 24 joints, 4 frames at 30 fps.
    let bvh = String::from_utf8(files[0].1.clone()).unwrap();
    assert!(bvh.starts_with("HIERARCHY\nROOT pelvis\n"));
    assert_eq!(bvh.matches("JOINT ").count(), 23);
    assert!(bvh.contains("Frames: 4\nFrame Time: 0.03333333\n"));
}
