//! Clips: frames in order → each frame's people (the [`crate::Pipeline`]) → ByteTrack's track
//! ids (`grouprec_track`) → one sequence per track, smoothed → the clip's files.
//!
//! The tracker sees the boxes the model was given (the demo's person filter keeps scores ≥
//! 0.23, so ByteTrack's second association works on 0.23–`track_thresh`), with the detector's
//! scores. A person whose box is matched by a confirmed track gets its id (`track_id` in the
//! frame's JSON, its colour in the pictures); the others (a track's first frame, low-score boxes
//! no track wanted) have none.
//!
//! Each track becomes a sequence over the frames it was matched on: SMPL pose, one `betas`
//! (the score-weighted mean of its frames: a person's shape does not change), translation —
//! or, for the joint model, its body-frame joints. Smoothing ([`Smoothing::OneEuro`]) runs
//! over each sequence once the clip is done: on every joint's rotation (as a unit quaternion,
//! not on axis-angle components), on translation and on joints per coordinate, with the time
//! between the frames the track was seen on. A track seen on fewer than
//! [`ClipOptions::min_track_frames`] frames is written unsmoothed and listed as short. Frame
//! files (`<stem>.json`, pictures, meshes) hold the per-frame predictions as the model made
//! them; the track files hold the smoothed ones.
//!
//! Files: `tracks/<id>.npz` (`poses` `(T, 72)`, `betas` `(10,)`, `trans` `(T, 3)`, `frames`
//! `(T,)`, `mocap_framerate` `()`: AMASS's names; the joint model: `joints` `(T, J, 3)`,
//! `trans`, `frames`), and `clip.json` ([`ClipRecord`]). For the SMPL models also the
//! animations: `clip.glb` (every track a skinned character of its own shape, one animation
//! channel per joint plus the root's translation, shown only from its first to its last frame:
//! [`grouprec_render::write_animated_glb`]) and `tracks/<id>.bvh` (SMPL's joint tree, y-up as
//! glTF's; [`grouprec_render::write_bvh`]). Both skin linearly, without the body model's
//! pose-corrective blend shapes ([`grouprec_smpl::rig`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grouprec_render::{AnimatedCharacter, BvhMotion, palette, write_animated_glb, write_bvh};
use grouprec_smpl::SmplData;
use grouprec_smpl::rig::{Rig, SMPL_JOINT_NAMES};
use grouprec_track::smooth::{OneEuro, one_euro, one_euro_rotations};
use grouprec_track::{ByteTracker, Detection, TrackerConfig};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::InferError;
use crate::export::npz;
use crate::pipeline::{Pipeline, unique_stems, write_file};
use crate::reconstruct::Reconstruction;
use crate::schema::SCHEMA_VERSION;

/// How the sequences are smoothed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Smoothing {
    /// As predicted.
    Off,
    /// The One-Euro filter with these parameters (rotations in rad/s, translation and joints
    /// in m/s for `beta`).
    OneEuro(OneEuro),
}

/// Everything a clip run is configured by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClipOptions {
    /// ByteTrack's settings (its demo's by default); `frame_rate` is the clip's.
    pub tracker: TrackerConfig,
    /// The sequences' smoothing.
    pub smoothing: Smoothing,
    /// Tracks seen on fewer frames are written as predicted and listed as short.
    pub min_track_frames: usize,
    /// Encode the frames' overlays (or skeletons) as `clip_overlay.mp4` when `ffmpeg` is on
    /// the `PATH` and pictures are written.
    pub mp4: bool,
}

impl Default for ClipOptions {
    fn default() -> Self {
        Self {
            tracker: TrackerConfig::default(),
            smoothing: Smoothing::OneEuro(OneEuro::default()),
            min_track_frames: 5,
            mp4: true,
        }
    }
}

impl ClipOptions {
    /// Checks the settings: a positive frame rate and thresholds in `[0, 1]`, valid filter
    /// parameters.
    pub fn validate(&self) -> Result<(), InferError> {
        let t = &self.tracker;
        if !(t.frame_rate.is_finite() && t.frame_rate > 0.0) {
            return Err(InferError::Options(format!("--fps {}: must be > 0", t.frame_rate)));
        }
        for (name, v) in [("--track-thresh", t.track_thresh), ("--match-thresh", t.match_thresh)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(InferError::Options(format!("{name} {v}: must be in [0, 1]")));
            }
        }
        if let Smoothing::OneEuro(p) = self.smoothing {
            p.validate().map_err(InferError::Options)?;
        }
        Ok(())
    }

    /// Seconds per frame.
    fn frame_seconds(&self) -> f64 {
        1.0 / self.tracker.frame_rate
    }
}

/// One person of one frame on its track.
#[derive(Debug, Clone)]
struct Sample {
    frame: usize,
    score: f64,
    pose: Option<Vec<f32>>,
    betas: Option<Vec<f32>>,
    translation: [f32; 3],
    /// Joints without the translation.
    joints: Vec<[f32; 3]>,
}

/// One track through the clip.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSequence {
    /// Track id.
    pub id: u64,
    /// Frames (0-based positions in the clip) it was matched on, ascending.
    pub frames: Vec<usize>,
    /// Detector score per frame.
    pub scores: Vec<f64>,
    /// SMPL axis-angle pose per frame (72), for the SMPL models.
    pub poses: Option<Vec<Vec<f32>>>,
    /// One shape for the track: the score-weighted mean of its frames' `betas`.
    pub betas: Option<Vec<f32>>,
    /// Camera-frame translation per frame.
    pub translation: Vec<[f32; 3]>,
    /// Body-frame joints per frame (the joint model's output; the SMPL models' Halpe-26).
    pub joints: Vec<Vec<[f32; 3]>>,
    /// Whether the sequence was smoothed (off, or too short).
    pub smoothed: bool,
}

/// Tracks a clip frame by frame ([`Self::add`]), then makes its sequences ([`Self::finish`]).
#[derive(Debug, Clone)]
pub struct ClipTracker {
    options: ClipOptions,
    tracker: ByteTracker,
    frames: usize,
    samples: BTreeMap<u64, Vec<Sample>>,
}

impl ClipTracker {
    /// A tracker before the clip's first frame.
    pub fn new(options: ClipOptions) -> Self {
        Self {
            tracker: ByteTracker::new(options.tracker),
            options,
            frames: 0,
            samples: BTreeMap::new(),
        }
    }

    /// The next frame's people (boxes and scores as the detector gave them): each person's
    /// `track_id` is set (`None`: on no confirmed track), the tracks extended. A frame that
    /// could not be read is an empty reconstruction (the tracks age as ByteTrack's would).
    pub fn add(&mut self, rec: &mut Reconstruction) {
        let detections: Vec<Detection> =
            rec.people.iter().map(|p| Detection { tlbr: p.bbox, score: p.score }).collect();
        let frame = self.frames;
        self.frames += 1;
        for person in &mut rec.people {
            person.track_id = None;
        }
        for target in self.tracker.update(&detections) {
            let Some(person) = rec.people.get_mut(target.detection) else { continue };
            person.track_id = Some(target.id);
            let t = person.translation;
            self.samples.entry(target.id).or_default().push(Sample {
                frame,
                score: person.score,
                pose: person.pose.clone(),
                betas: person.betas.clone(),
                translation: t,
                joints: person
                    .joints_3d
                    .iter()
                    .map(|j| [j[0] - t[0], j[1] - t[1], j[2] - t[2]])
                    .collect(),
            });
        }
    }

    /// Frames added so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Every track's sequence, by id, smoothed as configured.
    pub fn finish(self) -> Vec<TrackSequence> {
        let options = self.options;
        self.samples.into_iter().map(|(id, samples)| sequence(id, &samples, &options)).collect()
    }
}

/// The score-weighted mean of the frames' shapes.
fn mean_betas(samples: &[Sample]) -> Option<Vec<f32>> {
    let first = samples.first()?.betas.as_ref()?;
    let mut sum = vec![0.0f64; first.len()];
    let mut weight = 0.0;
    for s in samples {
        let b = s.betas.as_ref()?;
        let w = s.score.max(1e-6);
        for (acc, v) in sum.iter_mut().zip(b) {
            *acc += w * f64::from(*v);
        }
        weight += w;
    }
    Some(sum.into_iter().map(|v| (v / weight) as f32).collect())
}

/// `values[t][k]` per `k`, each smoothed over `times`.
fn smooth_columns<const N: usize>(values: &[[f32; N]], times: &[f64], p: OneEuro) -> Vec<[f32; N]> {
    let columns: Vec<Vec<f64>> = (0..N)
        .map(|k| {
            let column: Vec<f64> = values.iter().map(|v| f64::from(v[k])).collect();
            one_euro(&column, times, p)
        })
        .collect();
    (0..values.len()).map(|t| std::array::from_fn(|k| columns[k][t] as f32)).collect()
}

/// Axis-angle poses (`3·J` each) smoothed joint by joint on the rotation sphere.
fn smooth_poses(poses: &[Vec<f32>], times: &[f64], p: OneEuro) -> Vec<Vec<f32>> {
    let joints = poses.first().map_or(0, |q| q.len() / 3);
    let mut out = vec![vec![0.0f32; joints * 3]; poses.len()];
    for j in 0..joints {
        let rotations: Vec<UnitQuaternion<f64>> = poses
            .iter()
            .map(|q| {
                let v = Vector3::new(q[3 * j], q[3 * j + 1], q[3 * j + 2]).map(f64::from);
                UnitQuaternion::from_scaled_axis(v)
            })
            .collect();
        for (t, r) in one_euro_rotations(&rotations, times, p).into_iter().enumerate() {
            let v = r.scaled_axis();
            out[t][3 * j..3 * j + 3].copy_from_slice(&[v.x as f32, v.y as f32, v.z as f32]);
        }
    }
    out
}

fn sequence(id: u64, samples: &[Sample], options: &ClipOptions) -> TrackSequence {
    let frames: Vec<usize> = samples.iter().map(|s| s.frame).collect();
    let times: Vec<f64> = frames.iter().map(|&f| f as f64 * options.frame_seconds()).collect();
    let poses: Option<Vec<Vec<f32>>> = samples.iter().map(|s| s.pose.clone()).collect();
    let translation: Vec<[f32; 3]> = samples.iter().map(|s| s.translation).collect();
    let joints: Vec<Vec<[f32; 3]>> = samples.iter().map(|s| s.joints.clone()).collect();
    let filter = match options.smoothing {
        Smoothing::OneEuro(p) if samples.len() >= options.min_track_frames.max(2) => Some(p),
        _ => None,
    };
    let (poses, translation, joints) = match filter {
        None => (poses, translation, joints),
        Some(p) => {
            let j = joints.first().map_or(0, Vec::len);
            let mut smoothed_joints = vec![Vec::with_capacity(j); joints.len()];
            for k in 0..j {
                let column: Vec<[f32; 3]> = joints.iter().map(|v| v[k]).collect();
                for (t, v) in smooth_columns(&column, &times, p).into_iter().enumerate() {
                    smoothed_joints[t].push(v);
                }
            }
            (
                poses.map(|q| smooth_poses(&q, &times, p)),
                smooth_columns(&translation, &times, p),
                smoothed_joints,
            )
        }
    };
    TrackSequence {
        id,
        scores: samples.iter().map(|s| s.score).collect(),
        betas: mean_betas(samples),
        frames,
        poses,
        translation,
        joints,
        smoothed: filter.is_some(),
    }
}

/// A track's `.npz` (the module docs' members).
pub fn track_npz(track: &TrackSequence, fps: f64) -> Result<Vec<u8>, InferError> {
    let t = track.frames.len() as u64;
    let frames: Vec<f32> = track.frames.iter().map(|&f| f as f32).collect();
    let trans: Vec<f32> = track.translation.iter().flatten().copied().collect();
    let rate = [fps as f32];
    match (&track.poses, &track.betas) {
        (Some(poses), Some(betas)) => {
            let flat: Vec<f32> = poses.iter().flatten().copied().collect();
            let width = poses.first().map_or(72, Vec::len) as u64;
            npz(&[
                ("poses", &[t, width], &flat),
                ("betas", &[betas.len() as u64], betas),
                ("trans", &[t, 3], &trans),
                ("frames", &[t], &frames),
                ("mocap_framerate", &[], &rate),
            ])
        }
        _ => {
            let j = track.joints.first().map_or(0, Vec::len) as u64;
            let joints: Vec<f32> = track.joints.iter().flatten().flatten().copied().collect();
            npz(&[
                ("joints", &[t, j, 3], &joints),
                ("trans", &[t, 3], &trans),
                ("frames", &[t], &frames),
                ("mocap_framerate", &[], &rate),
            ])
        }
    }
}

/// A track's motion on `rig`: per frame each joint's rotation `[x, y, z, w]` (from its
/// axis-angle pose) and the root joint's camera-frame position (rest root + translation).
/// `None` for a track without SMPL poses.
fn rig_motion(track: &TrackSequence, rig: &Rig) -> Option<RigMotion> {
    let poses = track.poses.as_ref()?;
    let rotations = poses
        .iter()
        .map(|p| {
            (0..rig.joints.len())
                .map(|j| {
                    let v = Vector3::new(p[3 * j], p[3 * j + 1], p[3 * j + 2]).map(f64::from);
                    let q = UnitQuaternion::from_scaled_axis(v);
                    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
                })
                .collect()
        })
        .collect();
    let root = rig.joints[0];
    let positions =
        track.translation.iter().map(|t| std::array::from_fn(|c| root[c] + t[c])).collect();
    Some(RigMotion { rotations, positions })
}

/// A track's motion on its rig ([`rig_motion`]).
struct RigMotion {
    /// Per frame, per joint, `[x, y, z, w]`.
    rotations: Vec<Vec<[f32; 4]>>,
    /// Per frame, the root joint's camera-frame position.
    positions: Vec<[f32; 3]>,
}

/// The animations of the SMPL tracks (module docs): `clip.glb` and a BVH per track, as
/// `(file name, bytes)`; nothing for the joint model.
pub fn track_animations(
    tracks: &[TrackSequence],
    body: &SmplData,
    fps: f64,
    frames: usize,
) -> Result<Vec<(String, Vec<u8>)>, InferError> {
    let encode = |e: grouprec_render::Error| InferError::Encode(e.to_string());
    let mut files = Vec::new();
    let mut rigs = Vec::new();
    for track in tracks {
        let (Some(betas), Some(_)) = (&track.betas, &track.poses) else { continue };
        let rig = Rig::new(body, betas);
        let Some(RigMotion { rotations, positions }) = rig_motion(track, &rig) else { continue };
        // BVH: y-up, as glTF's root node turns the camera frame (x, y, z) → (x, −y, −z); a
        // rotation R becomes F·R·F, the quaternion (x, −y, −z, w).
        let flip = |p: [f32; 3]| [p[0], -p[1], -p[2]];
        let offsets: Vec<[f32; 3]> = rig.offsets().into_iter().map(flip).collect();
        let bvh_rotations: Vec<Vec<[f32; 4]>> = rotations
            .iter()
            .map(|r| r.iter().map(|q| [q[0], -q[1], -q[2], q[3]]).collect())
            .collect();
        let bvh_positions: Vec<[f32; 3]> = positions.iter().copied().map(flip).collect();
        let bvh = write_bvh(&BvhMotion {
            joint_names: &SMPL_JOINT_NAMES,
            parents: &rig.parents,
            offsets: &offsets,
            frame_time: 1.0 / fps,
            root_positions: &bvh_positions,
            rotations: &bvh_rotations,
        })
        .map_err(encode)?;
        files.push((format!("tracks/{}.bvh", track.id), bvh.into_bytes()));
        rigs.push((track, rig, rotations, positions));
    }
    if rigs.is_empty() {
        return Ok(files);
    }
    let times: Vec<Vec<f32>> = rigs
        .iter()
        .map(|(t, ..)| t.frames.iter().map(|&f| (f as f64 / fps) as f32).collect())
        .collect();
    let characters: Vec<AnimatedCharacter<'_>> = rigs
        .iter()
        .zip(&times)
        .map(|((track, rig, rotations, positions), times)| {
            let last = track.frames.last().copied().unwrap_or_default();
            AnimatedCharacter {
                name: format!("track_{}", track.id),
                vertices: &rig.vertices,
                faces: &rig.faces,
                joint_names: &SMPL_JOINT_NAMES,
                parents: &rig.parents,
                joints: &rig.joints,
                skin: (&rig.skin_joints, &rig.skin_weights),
                times,
                rotations,
                root_positions: positions,
                hidden_from: (last + 1 < frames).then(|| ((last + 1) as f64 / fps) as f32),
                colour: palette(track.id as usize),
            }
        })
        .collect();
    files.push(("clip.glb".into(), write_animated_glb(&characters).map_err(encode)?));
    Ok(files)
}

/// `clip.json`: the frames with their people's track ids, the tracks, and the settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipRecord {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// Frames per second.
    pub fps: f64,
    /// Every frame, in clip order.
    pub frames: Vec<ClipFrame>,
    /// Every track, by id.
    pub tracks: Vec<ClipTrack>,
    /// ByteTrack's settings.
    pub tracker: TrackerRecord,
    /// `off` or `one_euro(min_cutoff, beta, d_cutoff)`.
    pub smoothing: String,
}

/// A frame of the clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipFrame {
    /// Position in the clip.
    pub index: usize,
    /// The frame's image.
    pub image: String,
    /// Its result file (`<stem>.json`), relative to the output folder; `None` if it failed.
    pub result: Option<String>,
    /// Track id of each person of the frame's result, in its order (`None`: on no track).
    pub track_ids: Vec<Option<u64>>,
}

/// A track of the clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipTrack {
    /// Id.
    pub id: u64,
    /// First frame it was matched on.
    pub first_frame: usize,
    /// Last frame.
    pub last_frame: usize,
    /// Frames it was matched on.
    pub length: usize,
    /// Whether it was smoothed (`false`: smoothing off, or shorter than the minimum).
    pub smoothed: bool,
    /// Its file, relative to the output folder.
    pub file: String,
}

/// ByteTrack's settings as run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackerRecord {
    /// `track_thresh`.
    pub track_thresh: f64,
    /// `track_buffer` (frames at 30 fps).
    pub track_buffer: usize,
    /// `match_thresh`.
    pub match_thresh: f64,
    /// Tracks shorter than this many frames are not smoothed.
    pub min_track_frames: usize,
}

/// What [`Pipeline::run_clip`] did.
#[derive(Debug, Default)]
pub struct ClipSummary {
    /// Frames whose files were written.
    pub written: usize,
    /// Frames that failed, each error naming its image (the tracks went on without them).
    pub failed: Vec<(PathBuf, InferError)>,
    /// The tracks.
    pub tracks: Vec<TrackSequence>,
    /// Tracks too short to smooth.
    pub short: Vec<u64>,
    /// `clip_overlay.mp4` when it was written; `None` when not asked for, no pictures, or no
    /// `ffmpeg` ([`Self::mp4_skipped`] says which).
    pub mp4: Option<PathBuf>,
    /// Why no MP4 was written although asked for.
    pub mp4_skipped: Option<String>,
}

impl Pipeline {
    /// Runs the frames of a clip in order, `batch_images` per forward pass: each frame's files
    /// as [`Pipeline::run`] writes them (with track ids), then `tracks/<id>.npz` and
    /// `clip.json` under `dir`. `on_frame` hears of each frame once it is done. A failure of the
    /// model itself stops the run.
    pub fn run_clip(
        &self,
        frames: &[PathBuf],
        dir: &Path,
        batch_images: usize,
        options: &ClipOptions,
        mut on_frame: impl FnMut(&Path, Result<usize, &InferError>),
    ) -> Result<ClipSummary, InferError> {
        options.validate()?;
        std::fs::create_dir_all(dir).map_err(|e| InferError::io(dir, "creating", e))?;
        let stems = unique_stems(frames);
        let mut tracker = ClipTracker::new(*options);
        let mut summary = ClipSummary::default();
        let mut records = Vec::with_capacity(frames.len());
        for start in (0..frames.len()).step_by(batch_images.max(1)) {
            let end = (start + batch_images.max(1)).min(frames.len());
            let outputs = self.run_images(&frames[start..end])?;
            for (k, output) in outputs.into_iter().enumerate() {
                let index = start + k;
                let stem = &stems[index];
                let mut record = ClipFrame {
                    index,
                    image: frames[index].display().to_string(),
                    result: None,
                    track_ids: Vec::new(),
                };
                let written = output.and_then(|mut out| {
                    tracker.add(&mut out.reconstruction);
                    for (person, result) in
                        out.reconstruction.people.iter().zip(&mut out.result.people)
                    {
                        result.track_id = person.track_id;
                    }
                    record.track_ids =
                        out.reconstruction.people.iter().map(|p| p.track_id).collect();
                    self.write_outputs(&out, dir, stem)?;
                    Ok(out.reconstruction.people.len())
                });
                match written {
                    Ok(people) => {
                        record.result = Some(format!("{stem}.json"));
                        summary.written += 1;
                        on_frame(&frames[index], Ok(people));
                    }
                    Err(e) => {
                        if tracker.frames() == index {
                            // unread: an empty frame keeps the tracks' clock
                            tracker.add(&mut Reconstruction::default());
                        }
                        on_frame(&frames[index], Err(&e));
                        summary.failed.push((frames[index].clone(), e));
                    }
                }
                records.push(record);
            }
        }
        let fps = options.tracker.frame_rate;
        let tracks = tracker.finish();
        let mut listed = Vec::with_capacity(tracks.len());
        for track in &tracks {
            let file = format!("tracks/{}.npz", track.id);
            write_file(dir, Path::new(&file), &track_npz(track, fps)?)?;
            if !track.smoothed && options.smoothing != Smoothing::Off {
                summary.short.push(track.id);
            }
            listed.push(ClipTrack {
                id: track.id,
                first_frame: track.frames.first().copied().unwrap_or_default(),
                last_frame: track.frames.last().copied().unwrap_or_default(),
                length: track.frames.len(),
                smoothed: track.smoothed,
                file,
            });
        }
        let record = ClipRecord {
            schema_version: SCHEMA_VERSION,
            fps,
            frames: records,
            tracks: listed,
            tracker: TrackerRecord {
                track_thresh: options.tracker.track_thresh,
                track_buffer: options.tracker.track_buffer,
                match_thresh: options.tracker.match_thresh,
                min_track_frames: options.min_track_frames,
            },
            smoothing: match options.smoothing {
                Smoothing::Off => "off".into(),
                Smoothing::OneEuro(p) => {
                    format!("one_euro({}, {}, {})", p.min_cutoff, p.beta, p.d_cutoff)
                }
            },
        };
        let json =
            serde_json::to_vec_pretty(&record).map_err(|e| InferError::Encode(e.to_string()))?;
        write_file(dir, Path::new("clip.json"), &json)?;
        for (name, bytes) in track_animations(&tracks, self.body_model(), fps, frames.len())? {
            write_file(dir, Path::new(&name), &bytes)?;
        }
        if options.mp4 && self.pictures() {
            let suffix = match self.model().head.config.head_kind {
                grouprec_model::HeadKind::Smpl => "_overlay.png",
                grouprec_model::HeadKind::Joints => "_skeleton.png",
            };
            let pictures: Vec<PathBuf> = record
                .frames
                .iter()
                .filter(|f| f.result.is_some())
                .map(|f| dir.join(format!("{}{suffix}", stems[f.index])))
                .filter(|p| p.is_file())
                .collect();
            let video = dir.join("clip_overlay.mp4");
            if pictures.is_empty() {
                summary.mp4_skipped = Some("no frame was written".into());
            } else if crate::video::encode_mp4(&pictures, fps, &video)? {
                summary.mp4 = Some(video);
            } else {
                summary.mp4_skipped =
                    Some("no `ffmpeg` on the PATH (install FFmpeg for clip_overlay.mp4)".into());
            }
        }
        summary.tracks = tracks;
        Ok(summary)
    }
}
