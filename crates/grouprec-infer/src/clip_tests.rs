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
