use super::*;
use crate::mesh;

/// Left joints and their right mirrors.
const LEFT_RIGHT: [(usize, usize); 9] =
    [(1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21), (22, 23)];

fn model() -> SurrogateModel {
    surrogate()
}

/// `v_template + Σ β_k shapedirs[:, :, k]`, `[V, 3]` flat.
fn shaped(d: &SmplData, betas: &[f64]) -> Vec<f64> {
    let s = d.num_betas;
    (0..d.num_vertices * 3)
        .map(|i| {
            let dirs = &d.shapedirs[i * s..(i + 1) * s];
            d.v_template[i] + betas.iter().zip(dirs).map(|(b, x)| b * x).sum::<f64>()
        })
        .collect()
}

fn beta(k: usize, value: f64) -> [f64; SURROGATE_NUM_BETAS] {
    let mut b = [0.0; SURROGATE_NUM_BETAS];
    b[k] = value;
    b
}

/// Joints of a `[J, V]` regressor applied to `[V, 3]` flat vertices.
fn regress(weights: &[f64], num_vertices: usize, vertices: &[f64]) -> Vec<V3> {
    weights
        .chunks_exact(num_vertices)
        .map(|row| {
            let mut j = [0.0; 3];
            for (w, v) in row.iter().zip(vertices.chunks_exact(3)) {
                for c in 0..3 {
                    j[c] += w * v[c];
                }
            }
            j
        })
        .collect()
}

fn assert_rows_normalised(name: &str, weights: &[f64], row_len: usize) {
    assert_eq!(weights.len() % row_len, 0, "{name}");
    for (r, row) in weights.chunks_exact(row_len).enumerate() {
        let sum: f64 = row.iter().sum();
        assert!((sum - 1.0).abs() < 1e-9, "{name} row {r} sums to {sum}");
        assert!(row.iter().all(|&w| w >= 0.0), "{name} row {r} has a negative weight");
    }
}

fn height(vertices: &[f64]) -> f64 {
    let (lo, hi) = mesh::bounding_box(vertices);
    hi[1] - lo[1]
}

#[test]
fn validates_with_expected_sizes() {
    let m = model();
    let d = &m.data;
    d.validate(SURROGATE_NAME).expect("surrogate arrays are consistent");
    assert!((3000..=7000).contains(&d.num_vertices), "{} vertices", d.num_vertices);
    assert_eq!(d.num_vertices, SURROGATE_NUM_VERTICES);
    assert_eq!(d.num_betas, SURROGATE_NUM_BETAS);
    assert_eq!(d.faces.len(), 2 * d.num_vertices - 4, "closed genus-0 triangle mesh");
    assert_eq!(d.parents, SMPL_PARENTS.to_vec());
    assert!(d.posedirs.iter().all(|&x| x == 0.0), "no pose correctives");
    for (r, n) in [(&m.halpe, HALPE_NUM_JOINTS), (&m.h36m, H36M_NUM_JOINTS)] {
        let checked = JointRegressor::new(n, d.num_vertices, r.weights.clone(), "surrogate")
            .expect("regressor shape");
        assert_eq!(&checked, r);
    }
}

#[test]
fn skinning_weights_are_normalised() {
    let d = model().data;
    assert_rows_normalised("weights", &d.weights, NUM_SMPL_JOINTS);
    // Every joint moves some part of the body.
    for j in 0..NUM_SMPL_JOINTS {
        let used = d.weights.chunks_exact(NUM_SMPL_JOINTS).filter(|row| row[j] > 0.5).count();
        assert!(used > 0, "joint {j} dominates no vertex");
    }
}

#[test]
fn regressor_rows_are_normalised() {
    let m = model();
    let v = m.data.num_vertices;
    assert_rows_normalised("J_regressor", &m.data.j_regressor, v);
    assert_rows_normalised("halpe", &m.halpe.weights, v);
    assert_rows_normalised("h36m", &m.h36m.weights, v);
}

#[test]
fn mesh_is_one_closed_outward_surface_of_human_volume() {
    let d = model().data;
    assert!(mesh::is_closed_manifold(&d.faces));
    assert_eq!(mesh::connected_components(d.num_vertices, &d.faces), 1);
    assert_eq!(mesh::euler_characteristic(d.num_vertices, &d.faces), 2, "sphere-like");
    let volume = mesh::signed_volume(&d.v_template, &d.faces);
    assert!((0.04..0.12).contains(&volume), "volume {volume} m³");
}

#[test]
fn t_pose_proportions() {
    let d = model().data;
    let h = height(&d.v_template);
    assert!((1.55..1.90).contains(&h), "height {h} m");
    let (lo, hi) = mesh::bounding_box(&d.v_template);
    assert!(hi[0] - lo[0] > 1.5, "arms stretched along x: span {}", hi[0] - lo[0]);
    assert!(hi[2] - lo[2] < 0.45, "thin along z: depth {}", hi[2] - lo[2]);
    let pelvis = SURROGATE_REST_JOINTS[0];
    assert!(norm(pelvis) < 0.3, "pelvis near the origin: {pelvis:?}");
    // The head is at the top, the feet at the bottom.
    assert!(hi[1] > SURROGATE_REST_JOINTS[15][1] && lo[1] < SURROGATE_REST_JOINTS[7][1]);
}

#[test]
fn vertices_are_distinct_and_faces_well_shaped() {
    let d = model().data;
    let v: Vec<V3> = d.v_template.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a][0].total_cmp(&v[b][0]));
    for (k, &i) in order.iter().enumerate() {
        for &j in order[k + 1..].iter().take_while(|&&j| v[j][0] - v[i][0] < 1e-6) {
            assert!(dist(v[i], v[j]) >= 1e-6, "vertices {i} and {j} coincide");
        }
    }
    for f in &d.faces {
        assert!(mesh::face_area(&d.v_template, *f) > 1e-6, "degenerate face {f:?}");
        let p = f.map(|i| v[i as usize]);
        for k in 0..3 {
            let (a, b) = (sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k]));
            let cos = dot(a, b) / (norm(a) * norm(b));
            assert!(cos < 0.985, "face {f:?} has an angle under 10°");
        }
    }
}

#[test]
fn regressed_joints_match_the_design() {
    let d = model().data;
    let joints = regress(&d.j_regressor, d.num_vertices, &d.v_template);
    for (j, (got, want)) in joints.iter().zip(&SURROGATE_REST_JOINTS).enumerate() {
        assert!(dist(*got, *want) < 1e-6, "joint {j}: {got:?} vs {want:?}");
    }
}

#[test]
fn left_is_positive_x() {
    let m = model();
    let d = &m.data;
    let joints = regress(&d.j_regressor, d.num_vertices, &d.v_template);
    for (l, r) in LEFT_RIGHT {
        assert!(joints[l][0] > 0.05 && joints[r][0] < -0.05, "joints {l}/{r}");
        assert!(SURROGATE_REST_JOINTS[l][0] == -SURROGATE_REST_JOINTS[r][0]);
    }
    let halpe = regress(&m.halpe.weights, d.num_vertices, &d.v_template);
    for l in [1, 3, 5, 7, 9, 11, 13, 15, 20, 22, 24] {
        assert!(halpe[l][0] > 0.02 && halpe[l + 1][0] < -0.02, "halpe {l}/{}", l + 1);
    }
    let h36m = regress(&m.h36m.weights, d.num_vertices, &d.v_template);
    for (l, r) in [(4, 1), (5, 2), (6, 3), (11, 14), (12, 15), (13, 16)] {
        assert!(h36m[l][0] > 0.05 && h36m[r][0] < -0.05, "h36m {l}/{r}");
    }
}

#[test]
fn halpe_landmarks_sit_where_they_belong() {
    let m = model();
    let d = &m.data;
    let v = d.num_vertices;
    let k = regress(&m.halpe.weights, v, &d.v_template);
    let head = SURROGATE_REST_JOINTS[15];
    let (nose, l_eye, r_eye, l_ear, r_ear) = (k[0], k[1], k[2], k[3], k[4]);
    assert!(nose[0].abs() < 0.01 && nose[2] > head[2] + 0.07, "nose at the front: {nose:?}");
    for eye in [l_eye, r_eye] {
        assert!(eye[1] > nose[1] && eye[2] > head[2] + 0.05, "eye {eye:?}");
        assert!((eye[0].abs() - 0.032).abs() < 0.005);
    }
    for ear in [l_ear, r_ear] {
        assert!(ear[0].abs() > 0.06 && ear[2].abs() < 0.05, "ear at the side {ear:?}");
    }
    // Face points lie on the surface: the implicit body's field vanishes there.
    let body = Body::new();
    for p in [nose, l_eye, r_eye, l_ear, r_ear] {
        assert!(body.field(p).abs() < 5e-3, "{p:?} is off the skin");
    }
    // Head top: exactly the topmost vertex.
    let top_row = &m.halpe.weights[17 * v..18 * v];
    let top = (0..v).max_by(|&a, &b| d.v_template[3 * a + 1].total_cmp(&d.v_template[3 * b + 1]));
    assert_eq!(top_row.iter().filter(|&&w| w > 0.0).count(), 1);
    assert_eq!(top.map(|t| top_row[t]), Some(1.0));
    // Feet: toes ahead of the ankle, heels behind it, both below it.
    for (toe, heel, ankle) in [(k[20], k[24], k[15]), (k[21], k[25], k[16]), (k[22], k[24], k[15])]
    {
        assert!(toe[2] > ankle[2] + 0.1 && toe[1] < ankle[1], "toe {toe:?}");
        assert!(heel[2] < ankle[2] - 0.03 && heel[1] < ankle[1], "heel {heel:?}");
    }
    assert!(k[20][0] < k[22][0], "the big toe is on the inner side");
    // Hip centre between the hips, neck between the shoulders.
    assert!(dist(k[19], lerp(k[11], k[12], 0.5)) < 0.01);
    assert!(k[18][1] > k[19][1] && k[18][1] < k[0][1]);
}

#[test]
fn h36m_joints_are_ordered_along_the_body() {
    let m = model();
    let d = &m.data;
    let j = regress(&m.h36m.weights, d.num_vertices, &d.v_template);
    assert!(dist(j[0], lerp(j[1], j[4], 0.5)) < 0.01, "pelvis between the hips");
    // Pelvis < spine < thorax < neck/nose < head, going up.
    for (lower, upper) in [(0, 7), (7, 8), (8, 9), (9, 10)] {
        assert!(j[upper][1] > j[lower][1] + 0.05, "h36m {lower} below {upper}");
    }
    for (hip, knee, ankle) in [(1, 2, 3), (4, 5, 6)] {
        assert!(j[hip][1] > j[knee][1] && j[knee][1] > j[ankle][1]);
    }
}

#[test]
fn height_beta_scales_body_and_joints_proportionally() {
    let d = model().data;
    let rest = regress(&d.j_regressor, d.num_vertices, &d.v_template);
    let sole = mesh::bounding_box(&d.v_template).0[1];
    let mut last = 0.0;
    for b in [-2.0, 0.0, 2.0] {
        let v = shaped(&d, &beta(0, b));
        let h = height(&v);
        assert!(h > last, "height {h} at β0 = {b}");
        last = h;
        // A uniform scaling about the sole: joints (regressed from the shaped mesh, as
        // SMPL does) scale with it exactly.
        let s = 1.0 + 0.04 * b;
        for (j, (got, r)) in
            regress(&d.j_regressor, d.num_vertices, &v).iter().zip(&rest).enumerate()
        {
            let want = [s * r[0], sole + s * (r[1] - sole), s * r[2]];
            assert!(dist(*got, want) < 1e-9, "joint {j} at β0 = {b}");
        }
    }
    let ratio = height(&shaped(&d, &beta(0, 2.0))) / height(&d.v_template);
    assert!((ratio - 1.08).abs() < 1e-9, "height ratio {ratio}");
}

#[test]
fn girth_beta_increases_volume() {
    let d = model().data;
    let volumes: Vec<f64> = [-2.0, 0.0, 2.0]
        .iter()
        .map(|&b| mesh::signed_volume(&shaped(&d, &beta(1, b)), &d.faces))
        .collect();
    assert!(volumes[0] < volumes[1] && volumes[1] < volumes[2], "{volumes:?}");
    assert!(volumes[0] > 0.03 && volumes[2] < 0.15, "plausible extremes {volumes:?}");
}

#[test]
fn every_direction_keeps_faces_valid_at_two_sigma() {
    let d = model().data;
    let normal = |v: &[f64], f: [u32; 3]| {
        let [a, b, c] = f.map(|i| [0, 1, 2].map(|k| v[3 * i as usize + k]));
        cross(sub(b, a), sub(c, a))
    };
    for k in 0..SURROGATE_NUM_BETAS {
        for b in [-2.0, 2.0] {
            let v = shaped(&d, &beta(k, b));
            for &f in &d.faces {
                assert!(mesh::face_area(&v, f) > 1e-6, "β{k} = {b}: face {f:?} degenerates");
                assert!(
                    dot(normal(&v, f), normal(&d.v_template, f)) > 0.0,
                    "β{k} = {b}: face {f:?} folds over"
                );
            }
            let volume = mesh::signed_volume(&v, &d.faces);
            assert!((0.03..0.15).contains(&volume), "β{k} = {b}: volume {volume}");
        }
    }
}

#[test]
fn each_direction_does_what_its_name_says() {
    let d = model().data;
    let v = d.num_vertices;
    let joints = |k: usize, b: f64| regress(&d.j_regressor, v, &shaped(&d, &beta(k, b)));
    let (j0, j1) = (joints(2, 0.0), joints(2, 1.0));
    // Extreme coordinate `axis` (max) of the vertices inside a box, at β_k = b.
    let extreme = |k: usize, b: f64, axis: usize, lo: V3, hi: V3| {
        let shaped_v = shaped(&d, &beta(k, b));
        (0..v)
            .filter(|&i| (0..3).all(|c| (lo[c]..hi[c]).contains(&d.v_template[3 * i + c])))
            .map(|i| shaped_v[3 * i + axis])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let grows = |name: &str, before: f64, after: f64, at_least: f64| {
        assert!(after - before > at_least, "{name}: {before} → {after}");
    };
    grows("leg length", dist(j0[1], j0[7]), dist(j1[1], j1[7]), 0.03);
    let j1 = joints(3, 1.0);
    grows("arm length", dist(j0[16], j0[20]), dist(j1[16], j1[20]), 0.02);
    let j1 = joints(4, 1.0);
    grows("shoulder width", j0[16][0], j1[16][0], 0.015);
    let hips = ([0.0, -0.33, -0.2], [0.4, -0.2, 0.2]);
    grows(
        "hip width",
        extreme(5, 0.0, 0, hips.0, hips.1),
        extreme(5, 1.0, 0, hips.0, hips.1),
        0.007,
    );
    let j1 = joints(6, 1.0);
    grows("torso length", j0[12][1] - j0[3][1], j1[12][1] - j1[3][1], 0.02);
    let head = ([-0.2, 0.3, -0.2], [0.2, 0.7, 0.2]);
    grows(
        "head size",
        extreme(7, 0.0, 1, head.0, head.1),
        extreme(7, 1.0, 1, head.0, head.1),
        0.005,
    );
    let belly = ([-0.1, -0.15, 0.0], [0.1, -0.03, 0.3]);
    grows(
        "belly",
        extreme(8, 0.0, 2, belly.0, belly.1),
        extreme(8, 1.0, 2, belly.0, belly.1),
        0.02,
    );
    let chest = ([-0.1, 0.1, 0.0], [0.1, 0.2, 0.3]);
    grows(
        "chest depth",
        extreme(9, 0.0, 2, chest.0, chest.1),
        extreme(9, 1.0, 2, chest.0, chest.1),
        0.008,
    );
    // Directions that are not about height leave the head top where it is (within 1 cm).
    for k in [1, 3, 4, 5, 8, 9] {
        let h = height(&shaped(&d, &beta(k, 1.0)));
        assert!((h - height(&d.v_template)).abs() < 0.01, "β{k} changes height to {h}");
    }
}

#[test]
fn generation_is_deterministic() {
    let (a, b) = (build(), build());
    assert_eq!(a.data, b.data);
    assert_eq!(a.halpe, b.halpe);
    assert_eq!(a.h36m, b.h36m);
    assert_eq!(surrogate().data, a.data, "the cached model is the generated one");
}

/// FNV-1a over the bits of every generated array.
fn fingerprint(m: &SurrogateModel) -> u64 {
    let d = &m.data;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for byte in x.to_le_bytes() {
            h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for a in [&d.v_template, &d.shapedirs, &d.j_regressor, &d.weights, &m.halpe.weights] {
        a.iter().for_each(|x| eat(x.to_bits()));
    }
    m.h36m.weights.iter().for_each(|x| eat(x.to_bits()));
    d.faces.iter().flatten().for_each(|&i| eat(u64::from(i)));
    h
}

#[test]
fn output_is_pinned() {
    // The generator uses only correctly rounded arithmetic, so every machine and build
    // profile must produce exactly these bits. If the generator is changed on purpose,
    // bump the version in SURROGATE_NAME (saved models depend on the topology) and update
    // the fingerprint.
    let got = fingerprint(&model());
    assert_eq!(got, PINNED, "surrogate output changed: fingerprint {got:#018x}");
}

/// Fingerprint of the output of `grouprec-surrogate-v1`.
const PINNED: u64 = 0x7fb5_d2bf_c147_26d2;

#[test]
fn obj_export_round_trips() {
    let d = model().data;
    let mut out = Vec::new();
    grouprec_render::write_obj(&mut out, &d.v_template, &d.faces).expect("write to memory");
    let text = String::from_utf8(out).expect("ASCII");
    let vs = text.lines().filter(|l| l.starts_with("v ")).count();
    let indices: Vec<usize> = text
        .lines()
        .filter_map(|l| l.strip_prefix("f "))
        .flat_map(|l| l.split(' ').map(|x| x.parse::<usize>().expect("index")))
        .collect();
    assert_eq!(vs, d.num_vertices);
    assert_eq!(indices.len(), 3 * d.faces.len());
    assert_eq!(indices.iter().min(), Some(&1));
    assert_eq!(indices.iter().max(), Some(&d.num_vertices));
}
