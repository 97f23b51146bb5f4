//! Rendered crowds: keypoints lie on their person's pixels, hidden ones get confidence 0, the
//! written set reads back through the official reader and is reused while its record holds.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use grouprec_data::annotation::{Dataset, Split};
use grouprec_data::official::OfficialPkl;
use grouprec_smpl::BodyModel;

use super::*;
use crate::synthetic::{CrowdGenerator, SyntheticConfig};

fn generator_config() -> SyntheticConfig {
    SyntheticConfig {
        image_w: 320,
        image_h: 240,
        groups: (2, 3),
        group_size: (2, 4),
        feature_dim: 16,
        ..SyntheticConfig::default()
    }
}

fn scene(seed: u64) -> (SyntheticScene, Figure) {
    let body = BodyModel::surrogate();
    let device = grouprec_device::flex();
    let g = CrowdGenerator::new(generator_config(), &body, &device).expect("generator");
    (g.scene(&mut HostRng::seeded(seed)), Figure::new(&body.data))
}

#[test]
fn visible_keypoints_lie_on_their_persons_pixels() {
    let mut annotated = 0;
    let mut visible = 0;
    for seed in 0..4 {
        let (s, figure) = scene(seed);
        let r = render_scene(&s, &figure, 1.6, &mut HostRng::seeded(seed), 1).expect("render");
        let w = s.image_w as usize;
        assert_eq!(r.labels.len(), w * s.image_h as usize);
        for p in &r.people {
            let i: u32 = p.id.parse().expect("scene index");
            let kp = p.keypoints_2d.as_ref().expect("keypoints");
            assert_eq!(kp.points.len(), 26);
            for k in kp.points.iter().filter(|k| k[2] > 0.0) {
                assert_eq!(r.labels[k[1] as usize * w + k[0] as usize], i, "{k:?} of {i}");
                visible += 1;
            }
            // The box holds every visible keypoint.
            let [x1, y1, x2, y2] = p.bbox.expect("box");
            for k in kp.points.iter().filter(|k| k[2] > 0.0) {
                assert!(
                    k[0] >= x1 - 1.0 && k[0] <= x2 + 1.0 && k[1] >= y1 - 1.0 && k[1] <= y2 + 1.0
                );
            }
            annotated += 1;
        }
        // The photo is not the background alone: the people's pixels differ from it.
        let drawn = r.labels.iter().filter(|&&l| l != u32::MAX).count();
        assert!(drawn > 100, "seed {seed}: {drawn} person pixels");
    }
    assert!(annotated >= 8 && visible >= annotated * 10, "{annotated} people, {visible} visible");
}

#[test]
fn a_person_behind_another_loses_the_keypoints_it_hides() {
    let (mut s, figure) = scene(3);
    s.people.truncate(2);
    // The second person straight behind the first, two metres further.
    let front = s.people[0].clone();
    let mut back = front.clone();
    let dz = 2.0;
    back.translation[2] += dz;
    back.joints_cam = front.joints_cam.iter().map(|j| [j[0], j[1], j[2] + dz]).collect();
    s.people[1] = back;
    let r = render_scene(&s, &figure, 1.6, &mut HostRng::seeded(1), 1).expect("render");
    let conf = |i: usize| -> Vec<f64> {
        let mut c = vec![0.0; 26];
        if let Some(p) = r.people.iter().find(|p| p.id == i.to_string()) {
            c = p.keypoints_2d.as_ref().expect("kp").points.iter().map(|k| k[2]).collect();
        }
        c
    };
    let (a, b) = (conf(0), conf(1));
    let seen_a = a.iter().filter(|&&c| c > 0.0).count();
    let seen_b = b.iter().filter(|&&c| c > 0.0).count();
    assert!(seen_a >= 10, "the front person shows {seen_a} keypoints");
    assert!(seen_b < seen_a, "the hidden person shows {seen_b} of {seen_a}");
    // Every keypoint of the person behind whose pixel shows the front person has confidence 0.
    let w = s.image_w as usize;
    let f = f64::from(s.focal);
    let mut covered = 0;
    for (j, q) in s.people[1].joints_cam.iter().enumerate() {
        let u = f * f64::from(q[0]) / f64::from(q[2]) + f64::from(s.image_w) / 2.0;
        let v = f * f64::from(q[1]) / f64::from(q[2]) + f64::from(s.image_h) / 2.0;
        if u >= 0.0 && v >= 0.0 && r.labels.get(v as usize * w + u as usize) == Some(&0) {
            assert_eq!(b[j], 0.0, "joint {j} is covered by the front person");
            covered += 1;
        }
    }
    assert!(covered >= 5, "{covered} keypoints covered");
}

#[test]
fn the_written_set_reads_back_and_is_reused() {
    let dir = std::env::temp_dir().join(format!("grouprec-rendered-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let synthetic = SyntheticData {
        train_scenes: 2,
        val_scenes: 1,
        test_scenes: 1,
        seed: 5,
        generator: generator_config(),
    };
    let rendered = RenderedData { cache: dir.clone(), ssaa: 1, look_seed: 2 };
    let body = BodyModel::surrogate();
    let device = grouprec_device::flex();
    let mut calls = 0;
    let s = write_rendered(&synthetic, &rendered, &body, &device, &mut |_, total| {
        calls += 1;
        assert_eq!(total, 4);
    })
    .expect("render");
    assert!(s.rendered);
    assert_eq!(calls, 4);
    // The scenes are the synthetic splits' own: the same people (before the visibility cut).
    let g = CrowdGenerator::new(synthetic.generator.clone(), &body, &device).expect("generator");
    let mut rng = HostRng::seeded(synthetic.seed);
    let first = g.scene(&mut rng.fork());
    let train = OfficialPkl::open_dir(DATASET, &s.splits[0], Split::Train).expect("train.pkl");
    assert_eq!(train.len(), 2);
    let frame = train.frame(0).expect("frame");
    assert!(frame.image.as_ref().is_some_and(|p| p.is_file()));
    assert_eq!((frame.width, frame.height), (320, 240));
    let p = &frame.people[0];
    let i: usize = p.id.parse().expect("index");
    let smpl = p.smpl.as_ref().expect("smpl");
    let truth = &first.people[i];
    for (a, b) in smpl.pose.iter().zip(&truth.pose) {
        assert!((a - f64::from(*b)).abs() < 1e-6);
    }
    let t = smpl.translation.expect("trans");
    assert!((t[2] - f64::from(truth.translation[2])).abs() < 1e-6);
    assert!(
        p.keypoints_2d
            .as_ref()
            .is_some_and(|k| k.points.iter().any(|q| q[2] == 0.0 || q[2] == 1.0))
    );
    // The boxes file holds the annotation's boxes, as `infer --boxes` reads it.
    let boxes = grouprec_data::detections::parse_detections(&s.splits[0].join(BOXES_FILE))
        .expect("boxes.json");
    let first_image = boxes.iter().find(|d| d.file_name == "00000.png").expect("00000.png");
    assert_eq!(first_image.people.len(), frame.people.len());
    for (d, a) in first_image.people.iter().zip(&frame.people) {
        let (d, a) = (d.bbox.expect("box"), a.bbox.expect("box"));
        assert!((0..4).all(|k| (d[k] - a[k]).abs() < 1e-9), "{d:?} vs {a:?}");
    }
    for (k, split) in [(1, Split::Test), (2, Split::Test)] {
        let pkl = OfficialPkl::open_dir(DATASET, &s.splits[k], split).expect("pkl");
        assert_eq!(pkl.len(), 1);
    }
    // Reused while the record holds; rendered again when it does not.
    let again =
        write_rendered(&synthetic, &rendered, &body, &device, &mut |_, _| {}).expect("reuse");
    assert!(!again.rendered);
    assert_eq!(again.counts, s.counts);
    let other = RenderedData { look_seed: 3, ..rendered };
    let redone = write_rendered(&synthetic, &other, &body, &device, &mut |_, _| {}).expect("redo");
    assert!(redone.rendered);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `source = "rendered"` end to end: the loader crops the rendered photos, and two training
/// steps on one batch move the backbone's first convolution and lower the loss.
#[test]
fn one_end_to_end_step_on_rendered_photos_moves_the_backbone() {
    let dir = std::env::temp_dir().join(format!("grouprec-rendered-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let text = format!(
        r#"
[run]
mode = "end_to_end"
batch_size = 2
seed = 3
progress_lines = 1
noise = "off"

[model]
model = "relation"
backbone = "resnet18"
feature_dim = 512
scales = [1, 3]
slots = 4
appearance_dim = 32
hidden_dim = 16

[optimizer]
lr = 1e-4

[data]
source = "rendered"

[data.rendered]
cache = "{}"
ssaa = 1

[data.synthetic]
train_scenes = 2
val_scenes = 0
test_scenes = 0
seed = 4

[data.synthetic.generator]
image_w = 320
image_h = 240
feature_dim = 16
groups = [1, 1]
group_size = [2, 3]
"#,
        dir.join("set").display()
    );
    let c =
        crate::config::TrainConfig::from_toml(&text, Path::new("rendered.toml")).expect("config");
    let body = crate::trainer::body_model(&c).expect("body");
    let device = grouprec_device::flex();
    let d = crate::trainer::TrainData::from_config(&c, &body, &device).expect("data");
    assert!(d.val.is_empty() && d.test.is_empty());
    let (_, mut batches) = d.train.batches(None, 2, crate::trainer::padding(&c));
    let batch = batches.next().expect("a batch").expect("collate");
    assert!(batch.crops.is_some(), "end to end: the loader cut crops");
    let _run = crate::e2e_tests::run_lock();
    // An epoch of three batches: the three steps below.
    let mut t = crate::trainer::Trainer::new(c, &device, 6).expect("trainer");
    t.quiet = true;
    let conv1 = |t: &crate::trainer::Trainer| match &t.model().backbone {
        Some(grouprec_model::full::Backbone::Resnet18(r)) => {
            r.conv1.weight.val().into_data().iter::<f32>().collect::<Vec<f32>>()
        }
        _ => panic!("a ResNet-18 backbone"),
    };
    t.start_epoch();
    let first = t.step(&batch).expect("step").total();
    let before = conv1(&t);
    let second = t.step(&batch).expect("step").total();
    let third = t.step(&batch).expect("step").total();
    assert_ne!(conv1(&t), before, "the first convolution did not move");
    assert!(third < first && first.is_finite(), "loss {first} → {second} → {third}");
    // Pictures of more samples than a loader batch holds (here 1), each over its photo.
    let mut one = t.config().clone();
    one.run.batch_size = 1;
    let d1 = crate::trainer::TrainData::from_config(&one, &body, &device).expect("data");
    let scenes = dir.join("scenes");
    let written = t.write_scene_pictures(&d1.train, &scenes, 2).expect("pictures");
    let images = d1.train.first_images(2).expect("images");
    assert_eq!(images.len(), 2);
    assert!(images.iter().all(|p| p.as_ref().is_some_and(|p| p.is_file())));
    assert_eq!(written.len(), 2, "{written:?}");
    let picture = image::open(&written[0]).expect("png").to_rgb8();
    let photo = image::open(images[0].as_ref().unwrap()).expect("photo").to_rgb8();
    // The top-left panel is the photo, scaled to the panel's width (480 px) below the 28 px
    // header; a pixel of its sky, clear of the panel's label.
    let s = 480.0 / photo.width() as f32;
    let (x, y) = (300u32, 40u32);
    let want = photo.get_pixel((x as f32 / s) as u32, (y as f32 / s) as u32);
    let got = picture.get_pixel(x, 28 + y);
    let close = (0..3).all(|c| (i32::from(want[c]) - i32::from(got[c])).abs() < 24);
    assert!(close, "photo pixel {want:?}, picture pixel {got:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_face_is_drawn_once_with_hair_behind_the_face() {
    let (s, figure) = scene(5);
    let total = figure.faces().len();
    for p in &s.people {
        let parts = figure.split(p);
        assert_eq!(parts.iter().map(Vec::len).sum::<usize>(), total);
        for (k, part) in parts.iter().enumerate() {
            assert!(!part.is_empty(), "part {k} has no faces");
        }
        let centroid = |faces: &[[u32; 3]]| {
            let mut c = [0.0f64; 3];
            for f in faces {
                for &i in f {
                    let v = p.vertices_body[i as usize];
                    for a in 0..3 {
                        c[a] += f64::from(v[a]) / (3 * faces.len()) as f64;
                    }
                }
            }
            c
        };
        let (face, hair) = (centroid(&parts[0]), centroid(&parts[1]));
        let (nose, ears) = (p.joints_body[0], [p.joints_body[3], p.joints_body[4]]);
        let forward: Vec<f64> =
            (0..3).map(|a| f64::from(nose[a]) - f64::from(ears[0][a] + ears[1][a]) / 2.0).collect();
        let along = (0..3).map(|a| (face[a] - hair[a]) * forward[a]).sum::<f64>();
        assert!(along > 0.0, "the face skin should be in front of the hair: {along}");
    }
}

#[test]
fn a_wall_stands_behind_the_people_on_the_ground() {
    // Backdrops drawn until one has a wall and one has none (about half of them do).
    let mut rng = HostRng::seeded(3);
    let (ground_y, farthest) = (1.6, 12.0);
    let draws: Vec<Backdrop> =
        (0..16).map(|_| Backdrop::draw(ground_y, farthest, &mut rng)).collect();
    let walled = draws.iter().filter(|b| b.wall.is_some()).count();
    assert!((3..=13).contains(&walled), "{walled} of 16 backdrops have a wall");
    let with = draws.iter().find(|b| b.wall.is_some()).expect("a backdrop with a wall");
    let wall = with.wall.expect("the wall");
    assert!(wall.depth >= farthest + 2.0 && wall.depth <= farthest + 12.0, "{}", wall.depth);
    // A ray just above the horizon meets the wall: its colour is a brick's or the mortar's,
    // hazed; without the wall the same ray shows the sky's lowest colour.
    let hazed = |c: [u8; 3]| {
        let fade = (wall.depth / HAZE_DEPTH).min(1.0);
        [0, 1, 2].map(|k| (f64::from(c[k]) * (1.0 - fade) + f64::from(with.haze[k]) * fade) as u8)
    };
    let on_wall = with.colour_at(0.013, -0.001, 1.0);
    let (x, up) = (0.013 * wall.depth, ground_y + 0.001 * wall.depth);
    assert_eq!(on_wall, hazed(wall.colour_at(x, up)));
    let open = Backdrop { wall: None, ..with.clone() };
    assert_eq!(open.colour_at(0.013, -0.001, 1.0), with.sky_low);
    // Below the horizon, ground nearer than the wall is ground; farther, it is hidden.
    let near = ground_y / (wall.depth * 0.5);
    assert_eq!(with.colour_at(0.0, near, 1.0), open.colour_at(0.0, near, 1.0));
    let far = ground_y / (wall.depth * 2.0);
    assert_ne!(with.colour_at(0.0, far, 1.0), open.colour_at(0.0, far, 1.0));
}

#[test]
fn bricks_are_laid_in_running_bond_with_mortar_between() {
    let wall = Wall {
        depth: 20.0,
        brick: [0.6, 0.25],
        mortar: 0.1,
        brick_colour: [150, 60, 40],
        mortar_colour: [200, 200, 190],
        shade_seed: 5,
    };
    // Joints: the bottom of every row, a brick's ends.
    assert_eq!(wall.colour_at(0.3, 0.005), wall.mortar_colour);
    assert_eq!(wall.colour_at(0.001, 0.125), wall.mortar_colour);
    // The middle of a brick is brick-coloured, its shade within ±20 %.
    let c = wall.colour_at(0.3, 0.125);
    assert_ne!(c, wall.mortar_colour);
    for k in 0..3 {
        let ratio = f64::from(c[k]) / f64::from(wall.brick_colour[k]);
        assert!((0.78..=1.21).contains(&ratio), "{c:?}");
    }
    // The next row is shifted by half a brick: its joint sits under the brick's middle.
    assert_eq!(wall.colour_at(0.3, 0.375), wall.mortar_colour);
    assert_ne!(wall.colour_at(0.0, 0.375), wall.mortar_colour);
    // Bricks differ in shade, and each keeps its own wherever it is sampled.
    let shades: std::collections::BTreeSet<[u8; 3]> =
        (0..20).map(|i| wall.colour_at(0.3 + 0.6 * f64::from(i), 0.125)).collect();
    assert!(shades.len() > 10, "{shades:?}");
    assert_eq!(wall.colour_at(0.25, 0.1), wall.colour_at(0.35, 0.15));
}
