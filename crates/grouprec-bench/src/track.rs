//! `track`: ByteTrack and the One-Euro smoothing of `grouprec infer --track` on synthetic clips
//! whose truth is known — surrogate people walking across a square at random headings and
//! speeds (so they cross and occlude each other), posed by a walking cycle, seen by a pinhole
//! camera.
//!
//! What is simulated, and why: no trained detector or GroupRec weights can be loaded offline,
//! so the detector is the truth's boxes (from the posed meshes) with position noise, misses,
//! occlusion (a person more than 70 % covered by a nearer one is not detected; a partly covered
//! one scores lower) and false positives; the network's predictions are the truth's pose,
//! shape and translation with per-frame noise (rotation noise per joint, a depth error that
//! grows with distance). Both go through the code `infer --track` runs:
//! `grouprec_infer::clip::ClipTracker` (ByteTrack, then the per-track sequences).
//!
//! Rows: MOTA, IDF1, ID switches, FP / FN (CLEAR-MOT and ID measures, IoU ≥ 0.5 against the
//! truth's boxes, the tracked detection's box as the track's); per smoothing setting the
//! root-relative MPJPE of the 24 joints (mm) and the acceleration error (mm / frame², HMMR /
//! VIBE's "Accel") over every tracked person-frame; then the tracker's time per frame for
//! crowds of 10 to 1,000.

use std::time::Instant;

use burn::prelude::*;
use clap::Args;
use grouprec_infer::clip::{ClipOptions, ClipTracker, Smoothing, TrackSequence};
use grouprec_infer::reconstruct::{Person, Reconstruction};
use grouprec_infer::schema::GroupSlot;
use grouprec_rng::{unit_f64, xoshiro256_next, xoshiro256_seed};
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};
use grouprec_track::assignment::linear_assignment;
use grouprec_track::smooth::OneEuro;
use grouprec_track::{ByteTracker, Detection, TrackerConfig, iou_plus_one};

/// `grouprec-bench track` options.
#[derive(Debug, Args)]
pub struct TrackArgs {
    /// People per clip.
    #[arg(long, default_value_t = 12)]
    pub people: usize,
    /// Frames per clip.
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Clips (seeds 1..=N), reported as mean ± s.e.
    #[arg(long, default_value_t = 5)]
    pub clips: u64,
    /// Frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Rotation noise of the simulated predictions, radians per joint (1 σ).
    #[arg(long, default_value_t = 0.05)]
    pub pose_noise: f64,
    /// Depth noise of the simulated predictions, a fraction of the depth (1 σ).
    #[arg(long, default_value_t = 0.01)]
    pub depth_noise: f64,
    /// Box corner noise of the simulated detector, a fraction of the box height (1 σ).
    #[arg(long, default_value_t = 0.02)]
    pub box_noise: f64,
    /// Probability that a visible person is missed.
    #[arg(long, default_value_t = 0.05)]
    pub miss: f64,
    /// False-positive detections per frame (expected).
    #[arg(long, default_value_t = 0.3)]
    pub false_positives: f64,
    /// Crowd sizes of the timing rows.
    #[arg(long, value_delimiter = ',', default_value = "10,100,1000")]
    pub sizes: Vec<usize>,
}

const WIDTH: f64 = 1280.0;
const HEIGHT: f64 = 720.0;
const FOCAL: f64 = 1000.0;

struct Rng([u64; 4]);

impl Rng {
    fn uniform(&mut self) -> f64 {
        unit_f64(xoshiro256_next(&mut self.0))
    }
    fn normal(&mut self) -> f64 {
        // Box–Muller
        let (u, v) = (self.uniform().max(1e-12), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// One walker: start on the ground, velocity, phase of the walking cycle, shape.
struct Walker {
    start: [f64; 2],
    velocity: [f64; 2],
    phase: f64,
    betas: [f32; 10],
}

fn walkers(n: usize, rng: &mut Rng) -> Vec<Walker> {
    (0..n)
        .map(|_| {
            let heading = rng.uniform() * 2.0 * std::f64::consts::PI;
            let speed = 0.6 + 0.8 * rng.uniform();
            Walker {
                start: [-7.0 + 14.0 * rng.uniform(), 8.0 + 14.0 * rng.uniform()],
                velocity: [speed * heading.cos(), 0.4 * speed * heading.sin()],
                phase: rng.uniform() * 6.0,
                betas: std::array::from_fn(|k| if k < 3 { rng.normal() as f32 } else { 0.0 }),
            }
        })
        .collect()
}

/// A walker's pose (72 axis-angle), translation and heading at time `t` seconds: upright in the
/// camera frame (x right, y down, z forward), facing the way it walks, legs and arms swinging.
fn walker_state(w: &Walker, t: f64) -> ([f32; 72], [f32; 3]) {
    let [x0, z0] = w.start;
    let (x, z) = (x0 + w.velocity[0] * t, z0 + w.velocity[1] * t);
    let heading = w.velocity[0].atan2(w.velocity[1]);
    // root: 180° about x (SMPL's y-up body into the y-down camera frame), then the heading
    // about the camera's vertical
    let flip = nalgebra::UnitQuaternion::from_axis_angle(
        &nalgebra::Vector3::x_axis(),
        std::f64::consts::PI,
    );
    let turn = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), -heading);
    let root = (turn * flip).scaled_axis();
    let mut pose = [0.0f32; 72];
    pose[..3].copy_from_slice(&[root.x as f32, root.y as f32, root.z as f32]);
    let s = (2.0 * std::f64::consts::PI * 0.9 * t + w.phase).sin();
    let set = |pose: &mut [f32; 72], joint: usize, angle: f64| pose[3 * joint] = angle as f32;
    set(&mut pose, 1, 0.45 * s); // left hip
    set(&mut pose, 2, -0.45 * s); // right hip
    set(&mut pose, 4, 0.5 * (1.0 - s).max(0.0)); // left knee bends on the back swing
    set(&mut pose, 5, 0.5 * (1.0 + s).max(0.0));
    set(&mut pose, 16, -0.35 * s); // arms against the legs
    set(&mut pose, 17, 0.35 * s);
    (pose, [x as f32, 0.45, z as f32])
}

/// A body to pose: SMPL axis-angle pose, translation, shape.
type BodyState = ([f32; 72], [f32; 3], [f32; 10]);

/// A truth person of one frame: id, box, root-relative joints.
struct TruthPerson {
    id: usize,
    bbox: [f64; 4],
    joints: Vec<[f32; 3]>,
}

/// One tracked person-frame against its truth.
struct Row {
    frame: usize,
    id: usize,
    pred: Vec<[f32; 3]>,
    truth: Vec<[f32; 3]>,
}

/// SMPL of `n` people on the host: joints `[n][24]` and boxes from the projected meshes.
fn posed(
    smpl: &Smpl,
    device: &Device,
    people: &[BodyState],
) -> (Vec<Vec<[f32; 3]>>, Vec<[f64; 4]>) {
    let n = people.len();
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    let flat = |f: fn(&BodyState) -> Vec<f32>| -> Vec<f32> { people.iter().flat_map(f).collect() };
    let out = smpl.forward(SmplInput {
        betas: Tensor::<1>::from_floats(flat(|p| p.2.to_vec()).as_slice(), device).reshape([n, 10]),
        pose: Pose::AxisAngle(
            Tensor::<1>::from_floats(flat(|p| p.0.to_vec()).as_slice(), device).reshape([n, 72]),
        ),
        translation: Some(
            Tensor::<1>::from_floats(flat(|p| p.1.to_vec()).as_slice(), device).reshape([n, 3]),
        ),
    });
    let joints: Vec<f32> = out.joints.into_data().iter::<f32>().collect();
    let verts: Vec<f32> = out.vertices.into_data().iter::<f32>().collect();
    let nv = verts.len() / (3 * n);
    let joints = joints
        .chunks_exact(24 * 3)
        .map(|j| j.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
        .collect();
    let boxes = verts
        .chunks_exact(nv * 3)
        .map(|v| {
            v.chunks_exact(3).fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, c| {
                let (x, y, z) = (f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
                let (u, w) = (FOCAL * x / z + WIDTH / 2.0, FOCAL * y / z + HEIGHT / 2.0);
                [b[0].min(u), b[1].min(w), b[2].max(u), b[3].max(w)]
            })
        })
        .collect();
    (joints, boxes)
}

/// The part of box `a` covered by `b`.
fn covered(a: [f64; 4], b: [f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    w * h / ((a[2] - a[0]) * (a[3] - a[1])).max(1e-9)
}

/// One clip's truth and what the simulated detector and network give for it.
struct Clip {
    /// Per frame: (truth id, box, root-relative joints) of each person in the image.
    truth: Vec<Vec<TruthPerson>>,
    /// Per frame: the detections as reconstructed people, and the truth id of each (`None`:
    /// a false positive).
    frames: Vec<(Reconstruction, Vec<Option<usize>>)>,
}

fn simulate(args: &TrackArgs, seed: u64, smpl: &Smpl, device: &Device) -> Clip {
    let mut rng = Rng(xoshiro256_seed(seed));
    let people = walkers(args.people, &mut rng);
    let mut clip = Clip { truth: Vec::new(), frames: Vec::new() };
    for f in 0..args.frames {
        let t = f as f64 / args.fps;
        let states: Vec<BodyState> = people
            .iter()
            .map(|w| {
                let (pose, trans) = walker_state(w, t);
                (pose, trans, w.betas)
            })
            .collect();
        let (joints, boxes) = posed(smpl, device, &states);
        let inside = |b: &[f64; 4]| b[2] > 0.0 && b[0] < WIDTH && b[3] > 0.0 && b[1] < HEIGHT;
        let mut truth = Vec::new();
        let mut detected: Vec<(usize, [f64; 4], f64)> = Vec::new();
        for k in 0..people.len() {
            if !inside(&boxes[k]) || states[k].1[2] < 2.0 {
                continue;
            }
            let root = joints[k][0];
            truth.push(TruthPerson {
                id: k,
                bbox: boxes[k],
                joints: joints[k].iter().map(|j| std::array::from_fn(|c| j[c] - root[c])).collect(),
            });
            let occlusion = (0..people.len())
                .filter(|&m| m != k && states[m].1[2] < states[k].1[2])
                .map(|m| covered(boxes[k], boxes[m]))
                .fold(0.0, f64::max);
            if occlusion > 0.7 || rng.uniform() < args.miss {
                continue;
            }
            let h = boxes[k][3] - boxes[k][1];
            let b: [f64; 4] =
                std::array::from_fn(|c| boxes[k][c] + args.box_noise * h * rng.normal());
            let score = (0.9 - 0.5 * occlusion + 0.05 * rng.normal()).clamp(0.05, 0.99);
            detected.push((k, b, score));
        }
        // The network's predictions: the truth with noise.
        let predicted: Vec<BodyState> = detected
            .iter()
            .map(|&(k, _, _)| {
                let (pose, trans, betas) = states[k];
                let mut noisy = pose;
                for j in 0..24 {
                    let v = nalgebra::Vector3::new(pose[3 * j], pose[3 * j + 1], pose[3 * j + 2])
                        .map(f64::from);
                    let e = nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal())
                        * args.pose_noise;
                    let q = nalgebra::UnitQuaternion::from_scaled_axis(e)
                        * nalgebra::UnitQuaternion::from_scaled_axis(v);
                    let a = q.scaled_axis();
                    noisy[3 * j..3 * j + 3].copy_from_slice(&[a.x as f32, a.y as f32, a.z as f32]);
                }
                let z = f64::from(trans[2]);
                let dz = args.depth_noise * z * rng.normal();
                let scale = ((z + dz) / z) as f32;
                let trans = [trans[0] * scale, trans[1] * scale, trans[2] * scale];
                (noisy, trans, betas.map(|b| b + 0.1 * rng.normal() as f32))
            })
            .collect();
        let (pred_joints, _) = posed(smpl, device, &predicted);
        let mut people_out: Vec<Person> = detected
            .iter()
            .zip(&predicted)
            .zip(&pred_joints)
            .map(|((&(_, b, score), p), j)| person(b, score, p, j.clone()))
            .collect();
        let mut ids: Vec<Option<usize>> = detected.iter().map(|d| Some(d.0)).collect();
        // False positives: a few random boxes at low scores.
        while rng.uniform() < args.false_positives / (1.0 + args.false_positives) {
            let (x, y, h) =
                (rng.uniform() * WIDTH, rng.uniform() * HEIGHT * 0.6, 60.0 + 200.0 * rng.uniform());
            let (pose, trans) = walker_state(&people[0], t);
            let betas = people[0].betas;
            let b = [x, y, x + 0.4 * h, y + h];
            people_out.push(person(
                b,
                0.15 + 0.4 * rng.uniform(),
                &(pose, trans, betas),
                vec![[0.0; 3]; 24],
            ));
            ids.push(None);
        }
        clip.truth.push(truth);
        clip.frames.push((Reconstruction { people: people_out, ..Default::default() }, ids));
    }
    clip
}

fn person(bbox: [f64; 4], score: f64, p: &BodyState, joints: Vec<[f32; 3]>) -> Person {
    Person {
        bbox,
        score,
        group: GroupSlot { sample: 0, slot: 0 },
        pose: Some(p.0.to_vec()),
        betas: Some(p.2.to_vec()),
        translation: p.1,
        joints_3d: joints,
        keypoints_2d: Vec::new(),
        vertices: None,
        track_id: None,
    }
}

/// CLEAR-MOT and ID measures of one clip.
#[derive(Debug, Default, Clone, Copy)]
struct MotCounts {
    gt: usize,
    fp: usize,
    fn_: usize,
    idsw: usize,
    id_tp: usize,
    predictions: usize,
}

impl MotCounts {
    fn mota(&self) -> f64 {
        1.0 - (self.fn_ + self.fp + self.idsw) as f64 / self.gt.max(1) as f64
    }
    fn idf1(&self) -> f64 {
        2.0 * self.id_tp as f64 / (self.gt + self.predictions).max(1) as f64
    }
}

/// Runs the clip through the tracker; returns the measures and the tracks (with each track's
/// truth id per frame).
fn run_clip(
    clip: &Clip,
    smoothing: Smoothing,
    fps: f64,
) -> (MotCounts, Vec<TrackSequence>, TruthOf) {
    let mut options = ClipOptions { smoothing, ..ClipOptions::default() };
    options.tracker = TrackerConfig { frame_rate: fps, ..TrackerConfig::default() };
    let mut tracker = ClipTracker::new(options);
    let mut counts = MotCounts::default();
    let mut last_match: std::collections::BTreeMap<usize, u64> = Default::default();
    // pairs (truth id, track id) → frames matched, for the ID measures
    let mut pair_frames: std::collections::BTreeMap<(usize, u64), usize> = Default::default();
    let mut truth_of = TruthOf::new();
    for (f, (rec, ids)) in clip.frames.iter().enumerate() {
        let mut rec = rec.clone();
        tracker.add(&mut rec);
        for (p, id) in rec.people.iter().zip(ids) {
            if let (Some(track), Some(gid)) = (p.track_id, id) {
                truth_of.insert((track, f), *gid);
            }
        }
        let tracked: Vec<(u64, [f64; 4])> =
            rec.people.iter().filter_map(|p| p.track_id.map(|id| (id, p.bbox))).collect();
        let truth = &clip.truth[f];
        let cost: Vec<f64> = truth
            .iter()
            .flat_map(|g| tracked.iter().map(move |(_, b)| 1.0 - iou_plus_one(g.bbox, *b)))
            .collect();
        let a = linear_assignment(&cost, truth.len(), tracked.len(), 0.5);
        counts.gt += truth.len();
        counts.predictions += tracked.len();
        counts.fn_ += a.unmatched_rows.len();
        counts.fp += a.unmatched_cols.len();
        for &(g, t) in &a.matches {
            let (gid, tid) = (truth[g].id, tracked[t].0);
            if last_match.insert(gid, tid).is_some_and(|prev| prev != tid) {
                counts.idsw += 1;
            }
            *pair_frames.entry((gid, tid)).or_default() += 1;
        }
    }
    // IDTP: the best one-to-one pairing of truth ids and track ids by frames matched.
    let gids: Vec<usize> = pair_frames
        .keys()
        .map(|k| k.0)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let tids: Vec<u64> = pair_frames
        .keys()
        .map(|k| k.1)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let most = pair_frames.values().copied().max().unwrap_or(0) as f64 + 1.0;
    let cost: Vec<f64> = gids
        .iter()
        .flat_map(|g| tids.iter().map(move |t| (*g, *t)))
        .map(|k| most - pair_frames.get(&k).copied().unwrap_or(0) as f64)
        .collect();
    let a = linear_assignment(&cost, gids.len(), tids.len(), most);
    counts.id_tp = a
        .matches
        .iter()
        .map(|&(g, t)| pair_frames.get(&(gids[g], tids[t])).copied().unwrap_or(0))
        .sum();
    (counts, tracker.finish(), truth_of)
}

/// Root-relative MPJPE (mm) and acceleration error (mm / frame²) of the tracks' joints
/// against the truth person each frame of a track was detected from (`truth_of[(track,
/// frame)]`), the acceleration over three consecutive frames of one truth person.
fn joint_errors(clip: &Clip, tracks: &[TrackSequence], truth_of: &TruthOf) -> (f64, f64) {
    let (mut err_sum, mut err_n, mut acc_sum, mut acc_n) = (0.0, 0usize, 0.0, 0usize);
    for track in tracks {
        let mut rows: Vec<Row> = Vec::new();
        for (k, &f) in track.frames.iter().enumerate() {
            let Some(&gid) = truth_of.get(&(track.id, f)) else { continue };
            let Some(truth) = clip.truth[f].iter().find(|t| t.id == gid) else { continue };
            let root = track.joints[k][0];
            let pred = track.joints[k].iter().map(|j| std::array::from_fn(|c| j[c] - root[c]));
            rows.push(Row { frame: f, id: gid, pred: pred.collect(), truth: truth.joints.clone() });
        }
        for r in &rows {
            err_sum += r.pred.iter().zip(&r.truth).map(|(a, b)| dist(*a, *b)).sum::<f64>() / 24.0;
            err_n += 1;
        }
        for w in rows.windows(3) {
            if w[2].frame != w[0].frame + 2 || w[0].id != w[2].id || w[1].id != w[0].id {
                continue; // not three consecutive frames of one person
            }
            let accel = |pick: fn(&Row) -> &Vec<[f32; 3]>, j: usize| -> [f64; 3] {
                std::array::from_fn(|c| {
                    f64::from(pick(&w[2])[j][c]) - 2.0 * f64::from(pick(&w[1])[j][c])
                        + f64::from(pick(&w[0])[j][c])
                })
            };
            let e: f64 = (0..24)
                .map(|j| {
                    let (a, b) = (accel(|r| &r.pred, j), accel(|r| &r.truth, j));
                    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
                })
                .sum::<f64>()
                / 24.0;
            acc_sum += e;
            acc_n += 1;
        }
    }
    (1000.0 * err_sum / err_n.max(1) as f64, 1000.0 * acc_sum / acc_n.max(1) as f64)
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f64 {
    (0..3).map(|c| (f64::from(a[c]) - f64::from(b[c])).powi(2)).sum::<f64>().sqrt()
}

/// `(track id, frame)` → the truth id of the detection the track took on that frame.
type TruthOf = std::collections::BTreeMap<(u64, usize), usize>;

fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, (var / n).sqrt())
}

/// Tracker time per frame for a crowd of `n` walking on a grid (detections given).
fn tracker_ms_per_frame(n: usize, frames: usize) -> f64 {
    let side = (n as f64).sqrt().ceil() as usize;
    let mut tracker = ByteTracker::new(TrackerConfig::default());
    let dets = |f: usize| -> Vec<Detection> {
        (0..n)
            .map(|k| {
                let (gx, gy) = ((k % side) as f64, (k / side) as f64);
                let x = 20.0 + gx * 60.0 + 0.5 * f as f64;
                let y = 20.0 + gy * 130.0;
                Detection { tlbr: [x, y, x + 40.0, y + 110.0], score: 0.9 }
            })
            .collect()
    };
    tracker.update(&dets(0));
    let start = Instant::now();
    for f in 1..=frames {
        tracker.update(&dets(f));
    }
    1000.0 * start.elapsed().as_secs_f64() / frames as f64
}

pub fn run(args: &TrackArgs) -> anyhow::Result<()> {
    let device = grouprec_device::flex();
    let body = BodyModel::surrogate();
    let smpl = Smpl::new(&body, &device);
    let settings = [
        ("raw (--smooth off)", Smoothing::Off),
        ("One-Euro (default)", Smoothing::OneEuro(OneEuro::default())),
    ];
    let mut mota = Vec::new();
    let mut idf1 = Vec::new();
    let mut idsw = Vec::new();
    let mut errs: Vec<Vec<(f64, f64)>> = vec![Vec::new(); settings.len()];
    let mut totals = MotCounts::default();
    for seed in 1..=args.clips {
        let clip = simulate(args, seed, &smpl, &device);
        for (s, (_, smoothing)) in settings.iter().enumerate() {
            let (counts, tracks, truth_of) = run_clip(&clip, *smoothing, args.fps);
            if s == 0 {
                mota.push(100.0 * counts.mota());
                idf1.push(100.0 * counts.idf1());
                idsw.push(counts.idsw as f64);
                totals.gt += counts.gt;
                totals.fp += counts.fp;
                totals.fn_ += counts.fn_;
            }
            errs[s].push(joint_errors(&clip, &tracks, &truth_of));
        }
    }
    println!(
        "synthetic clips: {} × {} frames at {} fps, {} walkers each; detector: box noise {} h, \
         miss {}, > 70 % occluded unseen, {} false positives / frame; predictions: {} rad per \
         joint, {} × depth",
        args.clips,
        args.frames,
        args.fps,
        args.people,
        args.box_noise,
        args.miss,
        args.false_positives,
        args.pose_noise,
        args.depth_noise
    );
    println!("\n| tracking (ByteTrack, demo defaults) | mean ± s.e. over clips |\n|---|---:|");
    for (name, v) in [("MOTA %", &mota), ("IDF1 %", &idf1), ("ID switches per clip", &idsw)] {
        let (m, se) = mean_se(v);
        println!("| {name} | {m:.1} ± {se:.1} |");
    }
    println!(
        "| truth person-frames / missed / false positives (all clips) | {} / {} / {} |",
        totals.gt, totals.fn_, totals.fp
    );
    println!(
        "\n| smoothing | MPJPE (root-relative) mm | accel. error mm/frame² |\n|---|---:|---:|"
    );
    for (s, (name, _)) in settings.iter().enumerate() {
        let e: Vec<f64> = errs[s].iter().map(|e| e.0).collect();
        let a: Vec<f64> = errs[s].iter().map(|e| e.1).collect();
        let ((em, es), (am, ase)) = (mean_se(&e), mean_se(&a));
        println!("| {name} | {em:.1} ± {es:.1} | {am:.2} ± {ase:.2} |");
    }
    println!("\n| people per frame | tracker ms / frame |\n|---:|---:|");
    for &n in &args.sizes {
        println!("| {n} | {:.3} |", tracker_ms_per_frame(n, 100));
    }
    Ok(())
}
