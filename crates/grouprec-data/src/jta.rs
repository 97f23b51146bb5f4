//! JTA: `annotations/<split>/seq_<k>.json` (or `seq_<k>.npy`), each an
//! N×10 table of rows `[frame (1-based), person_id, joint_type (0–21), x2d, y2d, x3d, y3d,
//! z3d, occluded, self_occluded]`, 2D in pixels of the 1920×1080 frames, 3D in metres in the
//! camera frame; intrinsics fx = fy = 1158, c = (960, 540) for every sequence.
//!
//! **Protocol** (LoCO `testing_set.py`): the test split is every sequence of
//! `annotations/test` (the even numbers 256–510) at frames 10, 20, …, 900, i.e.
//! `frame_step = 10`; other splits default to every frame. A person whose 22 joints are all
//! `occluded` is dropped (`to_poses.py`'s `Pose.invisible`). Which frames and which other
//! people are kept is [`JtaProtocol`]: LoCO's (the test split's default) emits every frame up
//! to 900 — annotated or not — and keeps people with no evaluation joint on screen as
//! [`FrameAnnotation::ground_truth_only`]: their joints fail the on-screen test, so they add
//! nothing to the F1 ground truth, and LoCO, which detects people in the image, never
//! predicts them — a sample made from their off-screen box would only add 14 false-positive
//! joints; [`JtaProtocol::Annotated`] (the other splits' default) stops at the last annotated
//! frame and drops people with nothing on screen.
//!
//! Per person: [`PersonAnnotation::joints_3d`] (JTA-22) has conf 1 for joints on screen —
//! `0 ≤ int(x2d) ≤ 1920` and `0 ≤ int(y2d) ≤ 1080`, occluded joints **kept**, as LoCO's
//! evaluation keeps them; [`PersonAnnotation::keypoints_2d`] (JTA-22) has conf 1 for joints on
//! screen and neither occluded nor self-occluded; the box is the extent of the on-screen
//! joints (of every annotated joint when none is on screen), grown by 10 % on each side.
//! Joints a person has no row for are zeros with conf 0. The raw rows are also given as the
//! evaluation skeleton, as the official test pkl stores `JTA_joints_3d` / `JTA_joints_2d`:
//! [`PersonAnnotation::eval_joints_3d`] (3D, conf 1 = the joint has a row) and
//! [`PersonAnnotation::eval_keypoints_2d`] (2D positions, same conf), so the evaluation
//! applies its on-screen test to both sources alike.
//! Images are expected at `frames/<split>/seq_<k>/<frame>.jpg`.
//!
//! Frames are kept compact in memory (22 × 5 `f32` + flags per person); the full train
//! split at every frame is about 3 GB, so pass a `frame_step` there.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grouprec_smpl::joints::JTA_22_TO_JTA_14;

use crate::annotation::{
    Dataset, FrameAnnotation, Intrinsics, JointLayout, Joints3d, Keypoints2d, PersonAnnotation,
    Split,
};
use crate::{DataError, frame_out_of_range};

/// JTA's focal length in pixels.
pub const JTA_FOCAL: f64 = 1158.0;
/// JTA frame width.
pub const JTA_WIDTH: u32 = 1920;
/// JTA frame height.
pub const JTA_HEIGHT: u32 = 1080;
/// Joints per JTA person.
pub const JTA_JOINTS: usize = 22;
/// Frames per JTA sequence (30 s at 30 fps): LoCO's test frames run up to this one.
pub const JTA_FRAMES: u32 = 900;

/// Which frames and people a JTA split yields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JtaProtocol {
    /// LoCO's test protocol: frames up to [`JTA_FRAMES`] (frames without annotation rows are
    /// empty frames); people with no evaluation joint on screen kept as ground truth only.
    Loco,
    /// Frames up to the last annotated one; people with no joint on screen dropped.
    Annotated,
}

/// How to open JTA.
#[derive(Debug, Clone, PartialEq)]
pub struct JtaOptions {
    /// Dataset name.
    pub name: String,
    /// JTA root (holding `annotations/`).
    pub root: PathBuf,
    /// Split (`annotations/train|val|test`).
    pub split: Split,
    /// Sequences (`seq_256`, …); `None` = every file of the split.
    pub sequences: Option<Vec<String>>,
    /// Keep frames whose number is a multiple of this; `None` = the protocol's (test 10,
    /// others 1).
    pub frame_step: Option<usize>,
    /// Frames and people; `None` = [`JtaProtocol::Loco`] for the test split,
    /// [`JtaProtocol::Annotated`] for the others.
    pub protocol: Option<JtaProtocol>,
}

#[derive(Debug, Clone)]
struct CompactPerson {
    id: i64,
    /// `[x2d, y2d, x3d, y3d, z3d]` per joint.
    joints: Box<[[f32; 5]; JTA_JOINTS]>,
    /// Bit 0: has a row, bit 1: occluded, bit 2: self-occluded.
    flags: [u8; JTA_JOINTS],
}

#[derive(Debug, Clone)]
struct CompactFrame {
    sequence: usize,
    number: u32,
    people: Vec<CompactPerson>,
}

/// JTA annotations of one split.
#[derive(Debug, Clone)]
pub struct Jta {
    name: String,
    split: Split,
    root: PathBuf,
    sequences: Vec<String>,
    frames: Vec<CompactFrame>,
    protocol: JtaProtocol,
}

/// A JTA row `[frame, person_id, joint_type, x2d, y2d, x3d, y3d, z3d, occ, self_occ]`.
pub type JtaRow = [f64; 10];

impl Jta {
    /// Reads every selected sequence file.
    pub fn open(options: &JtaOptions) -> Result<Self, DataError> {
        let dir = options.root.join("annotations").join(options.split.to_string());
        let sequences = match &options.sequences {
            Some(list) => list.clone(),
            None => list_sequences(&dir)?,
        };
        let test = options.split == Split::Test;
        let step = options.frame_step.unwrap_or(if test { 10 } else { 1 }).max(1);
        let protocol = options.protocol.unwrap_or(if test {
            JtaProtocol::Loco
        } else {
            JtaProtocol::Annotated
        });
        let mut frames = Vec::new();
        for (si, seq) in sequences.iter().enumerate() {
            let (path, rows) = read_sequence(&dir, seq)?;
            frames.extend(compact_frames(&path, si, &rows, step, protocol)?);
        }
        Ok(Self {
            name: options.name.clone(),
            split: options.split,
            root: options.root.clone(),
            sequences,
            frames,
            protocol,
        })
    }
}

fn seq_number(name: &str) -> Option<u64> {
    name.strip_prefix("seq_")?.parse().ok()
}

/// `seq_*.json` / `seq_*.npy` stems of a split directory, by sequence number.
fn list_sequences(dir: &Path) -> Result<Vec<String>, DataError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut names: Vec<String> = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| DataError::io(dir, e))?.path();
        let ext = path.extension().and_then(|e| e.to_str());
        if !matches!(ext, Some("json" | "npy")) {
            continue;
        }
        if let Some(stem) = path.file_stem().and_then(|s| s.to_str())
            && seq_number(stem).is_some()
            && !names.iter().any(|n| n == stem)
        {
            names.push(stem.to_owned());
        }
    }
    names.sort_by_key(|n| seq_number(n));
    Ok(names)
}

/// Reads `seq.json`, else `seq.npy`.
pub fn read_sequence(dir: &Path, seq: &str) -> Result<(PathBuf, Vec<JtaRow>), DataError> {
    let json = dir.join(format!("{seq}.json"));
    if json.exists() {
        let bytes = std::fs::read(&json).map_err(|e| DataError::io(&json, e))?;
        let rows: Vec<JtaRow> = serde_json::from_slice(&bytes)
            .map_err(|source| DataError::Json { path: json.clone(), source })?;
        return Ok((json, rows));
    }
    let npy = dir.join(format!("{seq}.npy"));
    if !npy.exists() {
        return Err(DataError::io(
            &json,
            std::io::Error::new(std::io::ErrorKind::NotFound, "neither .json nor .npy"),
        ));
    }
    let array = crate::values::read_npy(&npy)?;
    if array.shape.len() != 2 || array.shape[1] != 10 {
        return Err(DataError::field(
            &npy,
            "array",
            "shape",
            format!("{:?}, expected [N, 10]", array.shape),
        ));
    }
    let rows = array.data.chunks_exact(10).map(|r| std::array::from_fn(|i| r[i])).collect();
    Ok((npy, rows))
}

fn compact_frames(
    path: &Path,
    sequence: usize,
    rows: &[JtaRow],
    step: usize,
    protocol: JtaProtocol,
) -> Result<Vec<CompactFrame>, DataError> {
    // frame → person id → person, people in order of first appearance.
    let mut by_frame: BTreeMap<u32, Vec<CompactPerson>> = BTreeMap::new();
    let mut max_frame = 0u32;
    for (ri, r) in rows.iter().enumerate() {
        let record = format!("row {ri}");
        if let Some(bad) = r.iter().position(|x| !x.is_finite()) {
            return Err(DataError::field(path, &record, COLUMNS[bad], "not a finite number"));
        }
        let int = |c: usize, lo: f64, hi: f64| {
            let x = r[c];
            if x.fract() == 0.0 && x >= lo && x <= hi {
                Ok(x)
            } else {
                Err(DataError::field(
                    path,
                    &record,
                    COLUMNS[c],
                    format!("{x} is not an integer in {lo}..={hi}"),
                ))
            }
        };
        // Every frame number up to the largest becomes a frame, so the largest is bounded: a
        // JTA sequence has 900 (found by fuzzing: one row numbered 4e9 made 4e9 frames).
        let frame = int(0, 1.0, f64::from(MAX_FRAME))? as u32;
        let id = int(1, -(2f64.powi(53)), 2f64.powi(53))? as i64;
        let joint = int(2, 0.0, (JTA_JOINTS - 1) as f64)? as usize;
        let occ = int(8, 0.0, 1.0)? as u8;
        let self_occ = int(9, 0.0, 1.0)? as u8;
        max_frame = max_frame.max(frame);
        let people = by_frame.entry(frame).or_default();
        let k = match people.iter().position(|p| p.id == id) {
            Some(k) => k,
            None => {
                people.push(CompactPerson {
                    id,
                    joints: Box::new([[0.0; 5]; JTA_JOINTS]),
                    flags: [0; JTA_JOINTS],
                });
                people.len() - 1
            }
        };
        let p = &mut people[k];
        p.joints[joint] = [r[3] as f32, r[4] as f32, r[5] as f32, r[6] as f32, r[7] as f32];
        p.flags[joint] = 1 | (occ << 1) | (self_occ << 2);
    }
    let step = step as u32;
    let last = match protocol {
        JtaProtocol::Loco => max_frame.max(JTA_FRAMES),
        JtaProtocol::Annotated => max_frame,
    };
    Ok((1..=last)
        .filter(|f| f % step == 0)
        .map(|number| CompactFrame {
            sequence,
            number,
            people: by_frame.remove(&number).unwrap_or_default(),
        })
        .collect())
}

/// Largest frame number a JTA row may carry: 100 × the 900 frames of a JTA sequence.
const MAX_FRAME: u32 = 90_000;

const COLUMNS: [&str; 10] = [
    "frame",
    "person_id",
    "joint_type",
    "x2d",
    "y2d",
    "x3d",
    "y3d",
    "z3d",
    "occluded",
    "self_occluded",
];

/// LoCO's on-screen test: `0 ≤ int(x) ≤ 1920` and `0 ≤ int(y) ≤ 1080` (`int` truncates).
pub fn on_screen(x: f64, y: f64) -> bool {
    let (x, y) = (x.trunc(), y.trunc());
    (0.0..=f64::from(JTA_WIDTH)).contains(&x) && (0.0..=f64::from(JTA_HEIGHT)).contains(&y)
}

fn grow(extent: [f64; 4], q: &[f64]) -> [f64; 4] {
    [extent[0].min(q[0]), extent[1].min(q[1]), extent[2].max(q[0]), extent[3].max(q[1])]
}

/// Where a JTA person goes in its frame.
enum Kept {
    /// A person samples are built for.
    Person(PersonAnnotation),
    /// Ground truth only ([`FrameAnnotation::ground_truth_only`]).
    GroundTruthOnly(PersonAnnotation),
}

fn person_annotation(p: &CompactPerson, protocol: JtaProtocol) -> Option<Kept> {
    let present = |j: usize| p.flags[j] & 1 != 0;
    let occluded = |j: usize| p.flags[j] & 2 != 0;
    if (0..JTA_JOINTS).all(occluded) {
        return None;
    }
    let mut kp = Vec::with_capacity(JTA_JOINTS);
    let mut j3 = Vec::with_capacity(JTA_JOINTS);
    let mut eval_2d = Vec::with_capacity(JTA_JOINTS);
    let mut eval_3d = Vec::with_capacity(JTA_JOINTS);
    let empty = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    let (mut extent, mut all) = (empty, empty);
    for (j, q) in p.joints.iter().enumerate() {
        let q = q.map(f64::from);
        let screen = present(j) && on_screen(q[0], q[1]);
        let visible = screen && p.flags[j] & 6 == 0;
        let row = f64::from(u8::from(present(j)));
        kp.push([q[0], q[1], f64::from(u8::from(visible))]);
        j3.push([q[2], q[3], q[4], f64::from(u8::from(screen))]);
        eval_2d.push([q[0], q[1], row]);
        eval_3d.push([q[2], q[3], q[4], row]);
        if screen {
            extent = grow(extent, &q);
        }
        if present(j) {
            all = grow(all, &q);
        }
    }
    if !extent[0].is_finite() {
        // Nothing on screen: LoCO keeps the person (every joint fails the on-screen test).
        if protocol == JtaProtocol::Annotated || !all[0].is_finite() {
            return None;
        }
        extent = all;
    }
    let scored = JTA_22_TO_JTA_14.iter().any(|&j| j3[j][3] > 0.0);
    let (mx, my) = (0.1 * (extent[2] - extent[0]), 0.1 * (extent[3] - extent[1]));
    let person = PersonAnnotation {
        id: p.id.to_string(),
        bbox: Some([extent[0] - mx, extent[1] - my, extent[2] + mx, extent[3] + my]),
        keypoints_2d: Some(Keypoints2d { layout: JointLayout::Jta22, points: kp }),
        joints_3d: Some(Joints3d { layout: JointLayout::Jta22, points: j3 }),
        eval_joints_3d: Some(Joints3d { layout: JointLayout::Jta22, points: eval_3d }),
        eval_keypoints_2d: Some(Keypoints2d { layout: JointLayout::Jta22, points: eval_2d }),
        ..Default::default()
    };
    Some(if scored || protocol == JtaProtocol::Annotated {
        Kept::Person(person)
    } else {
        Kept::GroundTruthOnly(person)
    })
}

impl Dataset for Jta {
    fn name(&self) -> &str {
        &self.name
    }

    fn split(&self) -> Split {
        self.split
    }

    fn len(&self) -> usize {
        self.frames.len()
    }

    fn frame(&self, index: usize) -> Result<FrameAnnotation, DataError> {
        let f = self
            .frames
            .get(index)
            .ok_or_else(|| frame_out_of_range(&self.name, index, self.frames.len()))?;
        let seq = &self.sequences[f.sequence];
        let (mut people, mut ground_truth_only) = (Vec::new(), Vec::new());
        for p in &f.people {
            match person_annotation(p, self.protocol) {
                Some(Kept::Person(a)) => people.push(a),
                Some(Kept::GroundTruthOnly(a)) => ground_truth_only.push(a),
                None => {}
            }
        }
        Ok(FrameAnnotation {
            dataset: self.name.clone(),
            sequence: seq.clone(),
            frame: f.number.to_string(),
            image: Some(self.root.join(format!("frames/{}/{seq}/{}.jpg", self.split, f.number))),
            width: JTA_WIDTH,
            height: JTA_HEIGHT,
            intrinsics: Some(Intrinsics { fx: JTA_FOCAL, fy: JTA_FOCAL, cx: 960.0, cy: 540.0 }),
            people,
            ground_truth_only,
            ..Default::default()
        })
    }
}
