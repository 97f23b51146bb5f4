use super::*;
use grouprec_data::sample::collate;

fn device() -> Device {
    grouprec_device::flex()
}

fn generator() -> CrowdGenerator {
    CrowdGenerator::surrogate(SyntheticConfig::default(), &device()).expect("generator")
}

fn scenes(g: &CrowdGenerator, seed: u64, count: usize) -> Vec<SyntheticScene> {
    let mut rng = HostRng::seeded(seed);
    (0..count).map(|_| g.scene(&mut rng)).collect()
}

#[test]
fn rotation_helpers_round_trip_and_orient_is_upright() {
    for aa in [[0.3, -0.2, 0.1], [0.0, 3.0, 0.0], [3.1, 0.05, 0.0], [0.0, 0.0, 0.0]] {
        let r = axis_angle_to_matrix(&aa);
        let back = axis_angle_to_matrix(&matrix_to_axis_angle(&r));
        for i in 0..3 {
            for j in 0..3 {
                assert!((r[i][j] - back[i][j]).abs() < 1e-6, "{aa:?}");
            }
        }
    }
    // yaw 0: body y-up → camera y-down, body +z (facing) → camera −z (towards the camera)
    let r = axis_angle_to_matrix(&global_orient(0.0));
    assert!((r[1][1] + 1.0).abs() < 1e-9 && (r[2][2] + 1.0).abs() < 1e-9);
    let r = axis_angle_to_matrix(&global_orient(1.0));
    assert!((r[1][1] + 1.0).abs() < 1e-9, "still upright with yaw");
}

#[test]
fn deterministic_for_a_seed() {
    let g = generator();
    let a = scenes(&g, 5, 2);
    let b = scenes(&g, 5, 2);
    assert_eq!(a, b);
    let c = scenes(&g, 6, 2);
    assert_ne!(a, c);
    // a restored RNG mid-run continues with the same scene
    let mut rng = HostRng::seeded(5);
    let _ = g.scene(&mut rng);
    let mut restored = HostRng::from_state(rng.state());
    assert_eq!(g.scene(&mut rng), g.scene(&mut restored));
}

#[test]
fn groups_share_pose_and_orientation() {
    let g = generator();
    for s in scenes(&g, 11, 4) {
        assert!(!s.people.is_empty());
        for a in &s.people {
            for b in s.people.iter().filter(|b| b.group == a.group) {
                assert_eq!(a.canonical, b.canonical);
                let dyaw = (a.yaw - b.yaw).sin().abs();
                assert!(dyaw < 1.5, "group yaw spread {dyaw}");
                let dpose = a.pose[3..]
                    .iter()
                    .zip(&b.pose[3..])
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0f32, f32::max);
                assert!(dpose < 0.6, "body pose differs by {dpose}");
            }
        }
    }
}

#[test]
fn people_stand_on_the_ground_plane_at_valid_depths() {
    let g = generator();
    let ground = g.config().ground_y as f32;
    for s in scenes(&g, 3, 4) {
        for p in &s.people {
            assert!((p.sole_y - ground).abs() < 1e-4, "sole {} vs {ground}", p.sole_y);
            let z = p.translation[2];
            assert!((4.0..=15.0).contains(&z), "depth {z}");
            for a in ANKLES {
                let y = p.joints_cam[a][1];
                assert!(y < ground && ground - y < 0.35, "ankle {a} at {y}, ground {ground}");
            }
            // camera-frame joints = body joints + translation
            for (jc, jb) in p.joints_cam.iter().zip(&p.joints_body) {
                for k in 0..3 {
                    assert!((jc[k] - jb[k] - p.translation[k]).abs() < 1e-4);
                }
            }
            // head above the feet (y down)
            assert!(p.joints_cam[halpe::HEAD_TOP][1] < p.joints_cam[halpe::PELVIS][1]);
        }
    }
}

#[test]
fn keypoints_boxes_and_crops_are_consistent() {
    let g = generator();
    for s in scenes(&g, 21, 4) {
        let (w, h) = (s.image_w as f32, s.image_h as f32);
        for p in &s.people {
            let [x1, y1, x2, y2] = p.bbox;
            assert!(x1 < x2 && y1 < y2);
            assert!((p.center[0] - (x1 + x2) / 2.0).abs() < 1e-3);
            assert!((p.scale - 1.2 * (x2 - x1).max(y2 - y1) / 200.0).abs() < 1e-5);
            for (k, jc) in p.keypoints_2d.iter().zip(&p.joints_cam) {
                assert!(
                    k[0] >= x1 - 1e-3
                        && k[0] <= x2 + 1e-3
                        && k[1] >= y1 - 1e-3
                        && k[1] <= y2 + 1e-3
                );
                // projection with the scene focal and the image-centre principal point
                let u = s.focal * jc[0] / jc[2] + w / 2.0;
                assert!((u - k[0]).abs() < 1e-2);
                let inside = k[0] >= 0.0 && k[0] < w && k[1] >= 0.0 && k[1] < h;
                if !inside {
                    assert_eq!(k[2], 0.0, "outside the image ⇒ conf 0");
                } else {
                    assert!(k[2] >= 0.0 && k[2] < 1.0);
                }
            }
            assert_eq!(p.feature.len(), 2048);
        }
    }
}

#[test]
fn occluded_people_get_lower_confidence_and_noisier_features() {
    let cfg = SyntheticConfig { groups: (2, 4), group_size: (3, 5), ..SyntheticConfig::default() };
    let g = CrowdGenerator::surrogate(cfg, &device()).expect("generator");
    let mut rng = HostRng::seeded(77);
    let (mut occ, mut clear) = (Vec::new(), Vec::new());
    for _ in 0..6 {
        for p in g.scene(&mut rng).people {
            let visible: Vec<f32> =
                p.keypoints_2d.iter().filter(|k| k[2] > 0.0).map(|k| k[2]).collect();
            if visible.is_empty() {
                continue;
            }
            let mean_conf = visible.iter().sum::<f32>() / visible.len() as f32;
            // residual on the kept dimensions
            let (mut err, mut cnt) = (0.0f64, 0usize);
            for (x, c) in p.feature.iter().zip(&p.feature_clean) {
                if *x != 0.0 {
                    err += f64::from(x - c).powi(2);
                    cnt += 1;
                }
            }
            let rms = (err / cnt.max(1) as f64).sqrt();
            let entry = (mean_conf, rms, p.feature_kept, p.feature_noise_std);
            if p.occlusion > 0.5 {
                occ.push(entry);
            } else if p.occlusion == 0.0 {
                clear.push(entry);
            }
        }
    }
    assert!(!occ.is_empty() && !clear.is_empty(), "{} occluded, {} clear", occ.len(), clear.len());
    let mean = |v: &[(f32, f64, f32, f32)], f: fn(&(f32, f64, f32, f32)) -> f64| {
        v.iter().map(f).sum::<f64>() / v.len() as f64
    };
    assert!(mean(&occ, |e| f64::from(e.0)) < mean(&clear, |e| f64::from(e.0)) - 0.2);
    assert!(mean(&occ, |e| e.1) > 2.0 * mean(&clear, |e| e.1));
    assert!(mean(&occ, |e| f64::from(e.2)) < mean(&clear, |e| f64::from(e.2)));
    // unoccluded: σ₀ and ≈ 75 % kept
    for e in &clear {
        assert!((e.3 - 0.1).abs() < 1e-6);
        assert!((e.2 - 0.75).abs() < 0.05, "kept {}", e.2);
    }
}

#[test]
fn samples_carry_the_official_ground_truth() {
    let g = generator();
    let s = scenes(&g, 9, 3);
    let slots = 3;
    let samples: Vec<GroupSample> = s
        .iter()
        .enumerate()
        .flat_map(|(i, sc)| sc.to_samples(slots, "synthetic", &i.to_string()))
        .collect();
    let total: usize = s.iter().map(|sc| sc.people.len()).sum();
    assert_eq!(samples.iter().map(|x| x.people.len()).sum::<usize>(), total);
    assert!(samples.iter().all(|x| (1..=slots).contains(&x.people.len())));
    let first = &s[0].people[0];
    let p = &samples[0].people[0];
    assert_eq!(p.feature, first.feature);
    assert_eq!(p.focal, s[0].focal);
    assert!(
        (p.keypoints_2d[0][0] - (first.keypoints_2d[0][0] - first.center[0]) / 256.0).abs() < 1e-6
    );
    assert_eq!(p.keypoints_2d[0][2], first.keypoints_2d[0][2]);
    assert_eq!(p.joints_3d[3][3], 1.0);
    assert_eq!(p.cam_t, first.translation);
    assert!(p.has_smpl && p.has_3d);
    assert_eq!(samples[0].source.chunk, 0);
    let batch = collate(&samples[..3], slots).expect("collate");
    assert_eq!(batch.num_people(), samples[..3].iter().map(|x| x.people.len()).sum::<usize>());
}

#[test]
fn gt_vertices_reproduce_the_body_model_at_gt_params() {
    // The batch's GT vertices (SMPL at GT pose/betas) are the generator's body-frame mesh, and
    // the generator's GT joints are the Halpe regressor on it.
    let g = generator();
    let s = scenes(&g, 13, 1);
    let samples = s[0].to_samples(s[0].people.len(), "synthetic", "0");
    let batch = collate(&samples, s[0].people.len()).expect("collate");
    let device = device();
    let smpl = Smpl::new(&BodyModel::surrogate(), &device);
    let t = batch.targets(&device, &smpl);
    let nv = smpl.num_vertices();
    let verts: Vec<f32> =
        s[0].people.iter().flat_map(|p| p.vertices_body.iter().flatten().copied()).collect();
    let want =
        Tensor::<1>::from_floats(verts.as_slice(), &device).reshape([s[0].people.len(), nv, 3]);
    let d: f32 = (want - t.gt_vertices.clone()).abs().max().into_scalar();
    assert!(d < 1e-5, "{d}");
    let out = smpl.forward(SmplInput {
        betas: t.gt_betas.clone(),
        pose: Pose::AxisAngle(t.gt_pose.clone()),
        translation: None,
    });
    let j = out.halpe.expect("halpe");
    let gt_j = t.gt_joints.slice(s![.., .., 0..3]);
    let dj: f32 = (j - gt_j).abs().max().into_scalar();
    assert!(dj < 1e-5, "{dj}");
}

#[test]
fn scene_statistics_are_plausible() {
    let g = generator();
    let s = scenes(&g, 101, 20);
    let people: Vec<&SyntheticPerson> = s.iter().flat_map(|s| &s.people).collect();
    let inside = people
        .iter()
        .filter(|p| {
            p.center[0] >= 0.0 && p.center[0] < 1920.0 && p.center[1] >= 0.0 && p.center[1] < 1080.0
        })
        .count();
    let occluded = people.iter().filter(|p| p.occlusion > 0.0).count();
    let heights: Vec<f32> = people.iter().map(|p| p.bbox[3] - p.bbox[1]).collect();
    eprintln!(
        "{} people in 20 scenes, {inside} centred in the image, {occluded} partly occluded, box heights {:?}..{:?}",
        people.len(),
        heights.iter().copied().fold(f32::INFINITY, f32::min),
        heights.iter().copied().fold(0.0f32, f32::max)
    );
    assert!(people.len() >= 20 && people.len() <= 20 * 20);
    assert!(inside as f64 >= 0.9 * people.len() as f64);
    assert!(occluded > 0 && occluded < people.len());
    // a 1.7 m person at 4–15 m with f ≈ 2203 px is ≈ 250–950 px tall
    assert!(heights.iter().all(|&h| (100.0..1300.0).contains(&h)));
}

/// The large-crowd preset of `configs/large_crowd_*.toml` at a small feature width.
fn large_crowd() -> SyntheticConfig {
    SyntheticConfig {
        people: Some((20, 300)),
        group_size: (2, 40),
        order: PersonOrder::Boxes,
        depth: (4.0, 40.0),
        feature_dim: 16,
        ..SyntheticConfig::default()
    }
}

#[test]
fn large_crowds_hold_20_to_300_people_in_groups_of_2_to_40_listed_left_to_right() {
    let g = CrowdGenerator::surrogate(large_crowd(), &device()).expect("generator");
    let mut cut = 0;
    let mut chunks = 0;
    for (i, s) in scenes(&g, 3, 4).iter().enumerate() {
        let n = s.people.len();
        assert!((20..=300).contains(&n), "scene {i}: {n} people");
        let groups = s.people.iter().map(|p| p.group).max().expect("people") + 1;
        for k in 0..groups {
            let members: Vec<&SyntheticPerson> = s.people.iter().filter(|p| p.group == k).collect();
            assert!((2..=40).contains(&members.len()), "scene {i} group {k}: {}", members.len());
            // a group shares its pose and (up to the yaw noise) its orientation
            let canon = members[0].canonical;
            assert!(members.iter().all(|p| p.canonical == canon));
            let yaw = members[0].yaw;
            assert!(members.iter().all(|p| (p.yaw - yaw).abs() < 2.0), "scene {i} group {k}");
        }
        assert!(
            s.people.windows(2).all(|w| w[0].bbox[0] <= w[1].bbox[0]),
            "scene {i}: not left to right"
        );
        // chunks of 8 in this order cut groups: most chunks hold people of several groups
        for c in s.people.chunks(8) {
            let mut ids: Vec<usize> = c.iter().map(|p| p.group).collect();
            ids.sort_unstable();
            ids.dedup();
            chunks += 1;
            cut += usize::from(ids.len() > 1);
        }
        // the whole scene is one sample
        let whole = s.to_samples(n, "t", "0");
        assert_eq!((whole.len(), whole[0].people.len(), whole[0].source.first), (1, n, 0));
        let eight = s.to_samples(8, "t", "0");
        assert_eq!(eight.last().map(|c| c.source.first), Some((n - 1) / 8 * 8));
    }
    assert!(cut * 2 > chunks, "{cut} of {chunks} chunks mix groups");
    // the order only reorders: generation order gives the same people
    let gen_order = CrowdGenerator::surrogate(
        SyntheticConfig { order: PersonOrder::Generation, ..large_crowd() },
        &device(),
    )
    .expect("generator");
    let (a, b) = (&scenes(&g, 3, 1)[0], &scenes(&gen_order, 3, 1)[0]);
    let key = |p: &SyntheticPerson| (p.translation.map(f32::to_bits), p.group);
    let mut ka: Vec<_> = a.people.iter().map(key).collect();
    let kb: Vec<_> = b.people.iter().map(key).collect();
    assert!(b.people.windows(2).all(|w| w[0].group <= w[1].group), "generation: group by group");
    ka.sort_unstable();
    let mut kb_sorted = kb.clone();
    kb_sorted.sort_unstable();
    assert_eq!(ka, kb_sorted);
}

#[test]
fn group_sizes_stay_in_range_and_sum_to_the_total() {
    let mut rng = HostRng::seeded(11);
    for total in [2, 3, 20, 41, 42, 79, 300] {
        for _ in 0..20 {
            let sizes = group_sizes(total, (2, 40), &mut rng);
            assert_eq!(sizes.iter().sum::<usize>(), total);
            assert!(sizes.iter().all(|s| (2..=40).contains(s)), "{total}: {sizes:?}");
        }
    }
    let bad = SyntheticConfig { people: Some((1, 5)), group_size: (2, 4), ..large_crowd() };
    assert!(CrowdGenerator::surrogate(bad, &device()).is_err());
    let bad = SyntheticConfig { people: Some((10, 20)), group_size: (5, 6), ..large_crowd() };
    assert!(CrowdGenerator::surrogate(bad, &device()).is_err());
}

/// Whether the large crowds' groups are what the two relation modes see: the share of a
/// person's graph-mates that belong to its own group, for the official chunks of 8 in box
/// order and for the whole-crowd neighbourhoods (the model's own neighbour rule, k = 8).
/// `cargo test -p grouprec-train neighbourhoods_hold_more -- --nocapture` prints the numbers.
#[test]
fn neighbourhoods_hold_more_group_mates_than_chunks_of_8() {
    use grouprec_model::relation::sparse::{Crowd, neighbourhoods};
    let g = CrowdGenerator::surrogate(large_crowd(), &device()).expect("generator");
    let (mut chunk_same, mut chunk_all, mut nb_same, mut nb_all) = (0usize, 0usize, 0, 0);
    let mut chance = 0.0;
    let mut people = 0usize;
    for s in scenes(&g, 1, 3) {
        let n = s.people.len();
        for c in s.people.chunks(8) {
            for p in c {
                chunk_same += c.iter().filter(|q| q.group == p.group).count() - 1;
                chunk_all += c.len() - 1;
            }
        }
        let valid = vec![1.0f32; n];
        let center: Vec<f32> = s.people.iter().flat_map(|p| p.center).collect();
        let scale: Vec<f32> = s.people.iter().map(|p| p.scale).collect();
        let crowd = Crowd::new(&valid, &center, &scale, [1, n]);
        for nb in neighbourhoods(&crowd, 8).expect("neighbourhoods") {
            let members: Vec<usize> = nb.slots.iter().flatten().copied().collect();
            let centre = nb.slots[nb.centres[0]].expect("centre");
            let group = s.people[crowd.people[centre].slot].group;
            nb_same += members
                .iter()
                .filter(|&&m| m != centre && s.people[crowd.people[m].slot].group == group)
                .count();
            nb_all += members.len() - 1;
        }
        for p in &s.people {
            let mates = s.people.iter().filter(|q| q.group == p.group).count() - 1;
            chance += mates as f64 / (n - 1) as f64;
        }
        people += n;
    }
    let chunk = chunk_same as f64 / chunk_all as f64;
    let nb = nb_same as f64 / nb_all as f64;
    eprintln!(
        "group purity over {people} people: chunks of 8 in box order {:.1} %, neighbourhoods \
         (k = 8) {:.1} %, a random other person {:.1} %",
        100.0 * chunk,
        100.0 * nb,
        100.0 * chance / people as f64
    );
    assert!(nb > chunk, "neighbourhoods {nb:.3} vs chunks {chunk:.3}");
}
