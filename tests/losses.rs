//! The loss terms: golden values of the official classes, the weighted totals, finite-difference
//! gradients, empty masks, and analytic cases for the terms without a golden.

use burn::prelude::*;
use grouprec_losses::{
    LossInput, LossWeights, compute, crowd_loss_code, crowd_loss_paper, image_membership,
    joint_3d_loss, keypoint_2d_loss, official, shape_reg_loss, skeleton_loss,
};
use grouprec_parity::Golden;
use grouprec_smpl::joints::HALPE_TO_LSP;
use grouprec_tests::{devices, fixture};

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

fn scalar(t: &Tensor<1>) -> f64 {
    f64::from(t.clone().into_scalar::<f32>())
}

fn tensor<const D: usize>(data: &[f32], shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::<1>::from_floats(data, device).reshape(shape)
}

fn rel(ours: f64, reference: f64) -> f64 {
    (ours - reference).abs() / reference.abs()
}

/// A deterministic pseudo-random stream in [−1, 1).
fn stream(seed: u64) -> impl FnMut() -> f32 {
    let mut s = seed;
    move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0) as f32
    }
}

fn golden() -> Golden {
    Golden::open(&fixture("losses_golden.safetensors")).unwrap()
}

fn golden_input(g: &Golden, device: &Device) -> LossInput {
    LossInput {
        pred_rotmat: g.tensor::<4>("pred_rotmat", device).unwrap(),
        pred_betas: g.tensor::<2>("pred_shape", device).unwrap(),
        pred_keypoints_2d: g.tensor::<3>("pred_keypoints_2d", device).unwrap(),
        pred_vertices: g.tensor::<3>("pred_verts", device).unwrap(),
        pred_joints: g.tensor::<3>("pred_joints", device).unwrap(),
        pred_cam_t: g.tensor::<2>("pred_cam_t", device).unwrap(),
        gt_pose: g.tensor::<2>("gt_pose", device).unwrap(),
        gt_betas: g.tensor::<2>("gt_betas", device).unwrap(),
        gt_keypoints_2d: g.tensor::<3>("gt_keypoints_2d", device).unwrap(),
        gt_vertices: g.tensor::<3>("gt_verts", device).unwrap(),
        gt_joints: g.tensor::<3>("gt_joints", device).unwrap(),
        gt_cam_t: None,
        has_smpl: g.tensor::<1>("has_smpl", device).unwrap(),
        has_3d: g.tensor::<1>("has_3d", device).unwrap(),
        valid: g.tensor::<2>("valid", device).unwrap(),
    }
}

fn every_term() -> LossWeights {
    LossWeights {
        joints_abs: 1.0,
        skeleton: 1.0,
        shape_reg: 1.0,
        crowd_paper: 1.0,
        ..LossWeights::official()
    }
}

#[test]
fn every_golden_term_and_the_official_total_match() {
    let g = golden();
    let expected = |key: &str| f64::from(g.get(key).unwrap().data[0]);
    for (name, device) in devices() {
        let terms = compute(&golden_input(&g, &device), &every_term());
        let cases = [
            ("loss.pose_Loss", &terms.pose, official::POSE_WEIGHT),
            ("loss.shape_Loss", &terms.betas, official::BETAS_WEIGHT),
            ("loss.keyp_Loss", &terms.keypoints_2d, official::KEYPOINTS_2D_WEIGHT),
            ("loss.vert_loss", &terms.vertices, official::VERTICES_WEIGHT),
            ("loss.joint_loss", &terms.joints_3d, official::JOINTS_3D_WEIGHT),
            ("loss.plane_loss", &terms.crowd_code, official::CROWD_WEIGHT),
            ("loss.joint_abs_loss", &terms.joints_abs, official::JOINTS_ABS_WEIGHT),
        ];
        for (key, term, internal) in cases {
            let ours = scalar(term.as_ref().unwrap()) * internal;
            let err = rel(ours, expected(key));
            assert!(err <= 1e-5, "{name} {key}: {ours} vs {} ({err:e})", expected(key));
        }
        for term in [&terms.skeleton, &terms.shape_reg, &terms.crowd_paper] {
            let v = scalar(term.as_ref().unwrap());
            assert!(v.is_finite() && v > 0.0, "{name}: {v}");
        }

        // The released trainer: 60 × the sum of its five classes' golden outputs.
        let official_terms = compute(&golden_input(&g, &device), &LossWeights::official());
        let sum: f64 = [
            "loss.pose_Loss",
            "loss.shape_Loss",
            "loss.keyp_Loss",
            "loss.vert_loss",
            "loss.joint_loss",
            "loss.plane_loss",
        ]
        .iter()
        .map(|k| expected(k))
        .sum();
        let total = scalar(&official_terms.total);
        assert!(rel(total, 60.0 * sum) <= 1e-5, "{name}: total {total} vs {}", 60.0 * sum);
        assert!(official_terms.joints_abs.is_none() && official_terms.crowd_paper.is_none());
        let logged = official_terms.scalars();
        let names: Vec<&str> = logged.iter().map(|(n, _)| *n).collect();
        assert_eq!(
            names,
            ["pose", "betas", "keypoints_2d", "vertices", "joints_3d", "crowd_code", "total"]
        );
        let keyp = logged[2].1;
        assert!(rel(keyp, 60.0 * expected("loss.keyp_Loss")) <= 1e-5, "{name}: {keyp}");
        assert!(rel(logged[6].1, total) <= 1e-6);
        let logged_sum: f64 = logged[..6].iter().map(|(_, v)| v).sum();
        assert!(rel(logged_sum, total) <= 1e-5);
    }
}

#[test]
fn paper_preset_weights_the_paper_terms() {
    let g = golden();
    for (name, device) in devices() {
        let p = compute(&golden_input(&g, &device), &LossWeights::paper());
        assert!(p.vertices.is_none() && p.crowd_code.is_none() && p.joints_abs.is_none());
        let expected = 5.0 * scalar(p.keypoints_2d.as_ref().unwrap())
            + 5.0 * (scalar(p.pose.as_ref().unwrap()) + 0.001 * scalar(p.betas.as_ref().unwrap()))
            + 5.0 * scalar(p.joints_3d.as_ref().unwrap())
            + 0.1 * scalar(p.crowd_paper.as_ref().unwrap());
        let total = scalar(&p.total);
        assert!(rel(total, expected) <= 1e-6, "{name}: {total} vs {expected}");

        let none = compute(&golden_input(&g, &device), &LossWeights::none());
        assert!(none.entries().is_empty());
        assert_eq!(values(none.total), [0.0]);
    }
}

/// An upright person: hip midpoint at `hip`, unit `up`; ankles 0.9 below and the head 0.8 above
/// the hips (lateral offsets cancel in the midpoints); the other joints at the hips.
fn person(hip: [f32; 3], up: [f32; 3]) -> Vec<f32> {
    let mut j = vec![hip; 26];
    let at = |s: f32, dx: f32| [hip[0] + s * up[0] + dx, hip[1] + s * up[1], hip[2] + s * up[2]];
    j[11] = at(0.0, 0.1);
    j[12] = at(0.0, -0.1);
    j[15] = at(-0.9, 0.12);
    j[16] = at(-0.9, -0.12);
    j[17] = at(0.8, 0.0);
    j.into_iter().flatten().collect()
}

fn people(list: &[Vec<f32>], device: &Device) -> Tensor<3> {
    let flat: Vec<f32> = list.iter().flatten().copied().collect();
    tensor(&flat, [list.len(), 26, 3], device)
}

#[test]
fn membership_follows_valid_counts_in_row_major_order() {
    for (name, device) in devices() {
        // The middle image's one valid entry is not a prefix but is still one person: row 2.
        let valid = tensor(&[1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0], [3, 3], &device);
        let m = values(image_membership(valid, 5));
        #[rustfmt::skip]
        let expected = [1.0, 1.0, 0.0, 0.0, 0.0,
                        0.0, 0.0, 1.0, 0.0, 0.0,
                        0.0, 0.0, 0.0, 1.0, 1.0];
        assert_eq!(m, expected, "{name}");
    }
}

#[test]
fn crowd_terms_on_analytic_cases() {
    let up = [0.0, -1.0, 0.0];
    let delta = 0.3f32;
    for (name, device) in devices() {
        let one_image = |m: usize| tensor(&vec![1.0; m], [1, m], &device);
        // Same height, different x/z: on one plane perpendicular to l ⇒ 0, both forms.
        let flat = people(
            &[
                person([0.0, 0.2, 3.0], up),
                person([1.5, 0.2, 5.0], up),
                person([-2.0, 0.2, 4.0], up),
            ],
            &device,
        );
        let zero_t = Tensor::<2>::zeros([3, 3], &device);
        assert!(scalar(&crowd_loss_code(flat.clone(), one_image(3))).abs() < 1e-6, "{name}");
        assert!(scalar(&crowd_loss_paper(flat, zero_t, one_image(3))).abs() < 1e-6, "{name}");

        // One of two raised by δ (in the body-frame joints) ⇒ std = δ/√2, both forms.
        let raised =
            people(&[person([0.0, 0.2, 3.0], up), person([1.0, 0.2 - delta, 3.0], up)], &device);
        let want = f64::from(delta) / 2f64.sqrt();
        let code = scalar(&crowd_loss_code(raised.clone(), one_image(2)));
        assert!((code - want).abs() < 1e-6, "{name}: {code} vs {want}");
        let paper = scalar(&crowd_loss_paper(raised, Tensor::zeros([2, 3], &device), one_image(2)));
        assert!((paper - want).abs() < 1e-6, "{name}: {paper}");

        // The same offset in the translation: only the paper form sees it.
        let level = people(&[person([0.0, 0.2, 0.0], up), person([0.0, 0.2, 0.0], up)], &device);
        let cam_t = tensor(&[0.0, 0.0, 4.0, 1.0, -delta, 4.0], [2, 3], &device);
        assert!(scalar(&crowd_loss_code(level.clone(), one_image(2))).abs() < 1e-6, "{name}");
        let paper = scalar(&crowd_loss_paper(level, cam_t, one_image(2)));
        assert!((paper - want).abs() < 1e-6, "{name}: {paper}");

        // Tilted people (±θ from vertical): the code's l̄ = (0, −cos θ, 0) is not renormalised
        // (std δ·cos θ/√2), the paper's is (δ/√2).
        let theta = 0.5f32;
        let (s, c) = theta.sin_cos();
        let tilted = people(
            &[person([0.0, 0.0, 3.0], [s, -c, 0.0]), person([1.0, -delta, 3.0], [-s, -c, 0.0])],
            &device,
        );
        let code = scalar(&crowd_loss_code(tilted.clone(), one_image(2)));
        let want_code = want * f64::from(c);
        assert!((code - want_code).abs() < 1e-6, "{name}: {code} vs {want_code}");
        let paper = scalar(&crowd_loss_paper(tilted, Tensor::zeros([2, 3], &device), one_image(2)));
        assert!((paper - want).abs() < 1e-6, "{name}: {paper} vs {want}");

        // Mean over all B images: the raised pair next to an image with one person ⇒ half.
        let three = people(
            &[
                person([0.0, 0.2, 3.0], up),
                person([1.0, 0.2 - delta, 3.0], up),
                person([5.0, 9.0, 1.0], up),
            ],
            &device,
        );
        let valid = tensor(&[1.0, 1.0, 0.0, 1.0, 0.0, 0.0], [2, 3], &device);
        let code = scalar(&crowd_loss_code(three.clone(), valid.clone()));
        assert!((code - want / 2.0).abs() < 1e-6, "{name}: {code}");
        let paper = scalar(&crowd_loss_paper(three, Tensor::zeros([3, 3], &device), valid));
        assert!((paper - want / 2.0).abs() < 1e-6, "{name}: {paper}");
    }
}

/// A left/right-symmetric skeleton (mirror x → −x) as Halpe joints, with the left wrist moved
/// by `wrist_shift` along the (vertical) left forearm.
fn symmetric_skeleton(wrist_shift: f32) -> Vec<f32> {
    // LSP order: r_ankle, r_knee, r_hip, l_hip, l_knee, l_ankle, r_wrist, r_elbow, r_shoulder,
    // l_shoulder, l_elbow, l_wrist, neck, head_top; left joints at x > 0.
    let left = |p: [f32; 3]| p;
    let right = |p: [f32; 3]| [-p[0], p[1], p[2]];
    let (ankle, knee, hip) = ([0.12, 0.9, 0.05], [0.11, 0.45, 0.02], [0.1, 0.0, 0.0]);
    let (wrist, elbow, shoulder) =
        ([0.3, -0.8 + wrist_shift, 0.1], [0.3, -1.1, 0.1], [0.2, -1.4, 0.0]);
    let lsp = [
        right(ankle),
        right(knee),
        right(hip),
        left(hip),
        left(knee),
        left(ankle),
        right([0.3, -0.8, 0.1]),
        right(elbow),
        right(shoulder),
        left(shoulder),
        left(elbow),
        left(wrist),
        [0.0, -1.5, 0.0],
        [0.0, -1.8, 0.0],
    ];
    let mut halpe = vec![[0.0f32, -0.7, 0.3]; 26]; // joints outside LSP: arbitrary
    for (l, &h) in HALPE_TO_LSP.iter().enumerate() {
        halpe[h] = lsp[l];
    }
    halpe.into_iter().flatten().collect()
}

#[test]
fn skeleton_and_shape_regulariser_analytic_values() {
    for (name, device) in devices() {
        let sym = tensor(&symmetric_skeleton(0.0), [1, 26, 3], &device);
        assert!(scalar(&skeleton_loss(sym)).abs() < 1e-10, "{name}");
        // One bone (the left forearm) longer by δ: (δ²) / 6 bone pairs, averaged over 2 persons.
        let delta = 0.05f32;
        let mut two = symmetric_skeleton(delta);
        two.extend(symmetric_skeleton(0.0));
        let v = scalar(&skeleton_loss(tensor(&two, [2, 26, 3], &device)));
        let want = f64::from(delta).powi(2) / 12.0;
        assert!(rel(v, want) < 1e-4, "{name}: {v} vs {want}");

        let mut betas = vec![0.0f32; 20];
        betas[0] = 3.0;
        betas[9] = -4.0;
        let v = scalar(&shape_reg_loss(tensor(&betas, [2, 10], &device)));
        assert!((v - 2.5).abs() < 1e-6, "{name}: {v}");
    }
}

/// Keypoints whose 14 LSP joints are all off by `dx` in x, confidence 1 on every joint.
fn keypoints_off_by(dx: f32, device: &Device) -> (Tensor<3>, Tensor<3>) {
    let pred = Tensor::<3>::zeros([1, 26, 2], device);
    let mut gt = Vec::with_capacity(26 * 3);
    for _ in 0..26 {
        gt.extend([dx, 0.0, 1.0]);
    }
    (pred, tensor(&gt, [1, 26, 3], device))
}

#[test]
fn keypoint_loss_is_dropped_above_300() {
    for (name, device) in devices() {
        // mean over (14, 2) of dx² (x only) = dx²/2.
        let (pred, gt) = keypoints_off_by((2.0f32 * 299.0).sqrt(), &device);
        let v = scalar(&keypoint_2d_loss(pred, gt));
        assert!((v - 299.0).abs() < 1e-3, "{name}: {v}");
        let (pred, gt) = keypoints_off_by((2.0f32 * 301.0).sqrt(), &device);
        assert_eq!(values(keypoint_2d_loss(pred, gt)), [0.0], "{name}");

        // Dropped ⇒ no gradient either.
        let ad = device.clone().autodiff();
        let (pred, gt) = keypoints_off_by((2.0f32 * 301.0).sqrt(), &ad);
        let pred = pred.require_grad();
        let grads = keypoint_2d_loss(pred.clone(), gt).backward();
        assert!(values(pred.grad(&grads).unwrap()).iter().all(|&g| g == 0.0), "{name}");
    }
}

#[test]
fn empty_masks_give_exactly_zero_and_finite_gradients() {
    let g = golden();
    for (name, device) in devices() {
        let ad = device.clone().autodiff();
        // No SMPL and no 3D ground truth at all; one person per image.
        let mut input = golden_input(&g, &ad);
        let n = input.pred_joints.dims()[0];
        input.pred_rotmat = input.pred_rotmat.require_grad();
        input.pred_joints = input.pred_joints.require_grad();
        input.pred_cam_t = input.pred_cam_t.require_grad();
        input.has_smpl = Tensor::zeros([n], &ad);
        input.has_3d = Tensor::zeros([n], &ad);
        let mut one_each = vec![0.0f32; n * n];
        for b in 0..n {
            one_each[b * n] = 1.0;
        }
        input.valid = tensor(&one_each, [n, n], &ad);
        let terms = compute(&input, &every_term());
        for term in [
            &terms.pose,
            &terms.betas,
            &terms.vertices,
            &terms.joints_3d,
            &terms.joints_abs,
            &terms.crowd_code,
            &terms.crowd_paper,
        ] {
            assert_eq!(values(term.clone().unwrap()), [0.0], "{name}");
        }
        let grads = terms.total.backward();
        for grad in [
            values(input.pred_rotmat.grad(&grads).unwrap()),
            values(input.pred_joints.grad(&grads).unwrap()),
        ] {
            assert!(grad.iter().all(|x| x.is_finite()), "{name}: non-finite gradient");
        }
        assert!(values(input.pred_rotmat.grad(&grads).unwrap()).iter().all(|&x| x == 0.0));

        // Zero valid people: every term over zero rows is 0.
        let z = |shape: [usize; 3]| Tensor::<3>::zeros(shape, &device);
        let z2 = |c: usize| Tensor::<2>::zeros([0, c], &device);
        let empty = LossInput {
            pred_rotmat: Tensor::zeros([0, 24, 3, 3], &device),
            pred_betas: z2(10),
            pred_keypoints_2d: z([0, 26, 2]),
            pred_vertices: z([0, 6890, 3]),
            pred_joints: z([0, 26, 3]),
            pred_cam_t: z2(3),
            gt_pose: z2(72),
            gt_betas: z2(10),
            gt_keypoints_2d: z([0, 26, 3]),
            gt_vertices: z([0, 6890, 3]),
            gt_joints: z([0, 26, 4]),
            gt_cam_t: Some(z2(3)),
            has_smpl: Tensor::zeros([0], &device),
            has_3d: Tensor::zeros([0], &device),
            valid: Tensor::zeros([2, 8], &device),
        };
        let terms = compute(&empty, &every_term());
        assert_eq!(terms.entries().len(), 10, "{name}");
        for (term, _, t) in terms.entries() {
            assert_eq!(values(t.clone()), [0.0], "{name}: {term}");
        }
        assert_eq!(values(terms.total), [0.0], "{name}");

        // People exactly on one plane: the crowd term is 0 with a zero (not NaN) gradient.
        let up = [0.0, -1.0, 0.0];
        let flat =
            people(&[person([0.0, 0.2, 3.0], up), person([1.5, 0.2, 5.0], up)], &ad).require_grad();
        let valid = tensor(&[1.0, 1.0], [1, 2], &ad);
        let loss = crowd_loss_code(flat.clone(), valid.clone())
            + crowd_loss_paper(flat.clone(), Tensor::zeros([2, 3], &ad), valid);
        let grads = loss.backward();
        let grad = values(flat.grad(&grads).unwrap());
        assert!(grad.iter().all(|x| x.is_finite()), "{name}: {grad:?}");
    }
}

/// Central finite differences of `f` along `dirs` against the autodiff gradient `grad`.
fn check_directional(label: &str, x0: &[f32], grad: &[f32], f: &dyn Fn(&[f32]) -> f64, seed: u64) {
    let mut r = stream(seed);
    let eps = 1e-3f32;
    for d in 0..4 {
        let dir: Vec<f32> = x0.iter().map(|_| r()).collect();
        let shift = |s: f32| -> Vec<f32> { x0.iter().zip(&dir).map(|(x, v)| x + s * v).collect() };
        let fd = (f(&shift(eps)) - f(&shift(-eps))) / (2.0 * f64::from(eps));
        let ad: f64 = grad.iter().zip(&dir).map(|(g, v)| f64::from(*g) * f64::from(*v)).sum();
        assert!(
            (fd - ad).abs() <= 1e-2 * (fd.abs().max(ad.abs())) + 1e-4,
            "{label} direction {d}: fd {fd} vs autodiff {ad}"
        );
    }
}

#[test]
fn gradients_match_finite_differences() {
    let up = [0.0, -1.0, 0.0];
    // Two images: three people (different heights and tilts), and one person alone.
    let mut r = stream(5);
    let mut base: Vec<f32> = [
        person([0.0, 0.2, 3.0], up),
        person([1.0, 0.35, 4.0], [0.2, -0.98, 0.0]),
        person([-1.0, 0.1, 5.0], [0.0, -0.95, 0.31]),
        person([0.5, 0.0, 2.0], up),
    ]
    .concat();
    for x in &mut base {
        *x += 0.05 * r();
    }
    let cam: Vec<f32> = (0..12).map(|_| r()).collect();
    let valid = [1.0f32, 1.0, 1.0, 1.0, 0.0, 0.0];
    let gt_joints: Vec<f32> =
        (0..4 * 26 * 4)
            .map(|i| {
                if i % 4 == 3 { 0.5 + 0.5 * r().abs() } else { base[i / 4 * 3 + i % 4] + 0.1 * r() }
            })
            .collect();
    let kp: Vec<f32> = (0..4 * 26 * 2).map(|_| 0.3 * r()).collect();
    let gt_kp: Vec<f32> =
        (0..4 * 26 * 3).map(|i| if i % 3 == 2 { r().abs() } else { 0.3 * r() }).collect();
    let has_3d = [1.0f32, 0.0, 1.0, 1.0];

    for (name, device) in devices() {
        let ad = device.clone().autodiff();
        let j = |d: &Device, x: &[f32]| tensor(x, [4, 26, 3], d);
        let crowd = |d: &Device, x: &[f32], t: &[f32]| {
            let v = tensor(&valid, [2, 3], d);
            crowd_loss_code(j(d, x), v.clone()) + crowd_loss_paper(j(d, x), tensor(t, [4, 3], d), v)
        };
        // Crowd terms w.r.t. the joints and the translations.
        let x = j(&ad, &base).require_grad();
        let t = tensor(&cam, [4, 3], &ad).require_grad();
        let v = tensor(&valid, [2, 3], &ad);
        let loss =
            crowd_loss_code(x.clone(), v.clone()) + crowd_loss_paper(x.clone(), t.clone(), v);
        let grads = loss.backward();
        let gx = values(x.grad(&grads).unwrap());
        let gt = values(t.grad(&grads).unwrap());
        assert!(gx.iter().any(|g| g.abs() > 1e-3), "{name}: crowd gradient vanishes");
        // The lone person of image 1 (row 3) gets no gradient.
        assert!(gx[3 * 78..].iter().all(|&g| g == 0.0), "{name}");
        let f = |x: &[f32]| scalar(&crowd(&device, x, &cam));
        check_directional(&format!("{name} crowd/joints"), &base, &gx, &f, 1);
        let f = |t: &[f32]| scalar(&crowd(&device, &base, t));
        check_directional(&format!("{name} crowd/cam_t"), &cam, &gt, &f, 2);

        // Centred 3D joints w.r.t. the joints.
        let x = j(&ad, &base).require_grad();
        let loss = joint_3d_loss(
            x.clone(),
            tensor(&gt_joints, [4, 26, 4], &ad),
            tensor(&has_3d, [4], &ad),
        );
        let gx = values(x.grad(&loss.backward()).unwrap());
        assert!(gx[78..156].iter().all(|&g| g == 0.0), "{name}: has_3d = 0 row has gradient");
        let f = |x: &[f32]| {
            scalar(&joint_3d_loss(
                j(&device, x),
                tensor(&gt_joints, [4, 26, 4], &device),
                tensor(&has_3d, [4], &device),
            ))
        };
        check_directional(&format!("{name} joints"), &base, &gx, &f, 3);

        // 2D keypoints w.r.t. the prediction.
        let p = tensor(&kp, [4, 26, 2], &ad).require_grad();
        let loss = keypoint_2d_loss(p.clone(), tensor(&gt_kp, [4, 26, 3], &ad));
        let gp = values(p.grad(&loss.backward()).unwrap());
        let f = |x: &[f32]| {
            scalar(&keypoint_2d_loss(
                tensor(x, [4, 26, 2], &device),
                tensor(&gt_kp, [4, 26, 3], &device),
            ))
        };
        check_directional(&format!("{name} keypoints"), &kp, &gp, &f, 4);

        // Skeleton symmetry w.r.t. the joints.
        let x = j(&ad, &base).require_grad();
        let gx = values(x.grad(&skeleton_loss(x.clone()).backward()).unwrap());
        let f = |x: &[f32]| scalar(&skeleton_loss(j(&device, x)));
        check_directional(&format!("{name} skeleton"), &base, &gx, &f, 5);
    }
}
