//! Analytic properties of the geometry functions (the golden values are in `parity`).

use burn::prelude::*;
use grouprec_geometry::{
    BboxInfoMode, CameraBatch, Rot6dConvention, TranslationFit, axis_angle_to_matrix_smpl,
    axis_angle_to_matrix_spin, bbox_info, cam_crop_to_full, estimate_translation,
    matrix_to_axis_angle, perspective_projection, procrustes_align, procrustes_align_host,
    rot6d_to_matrix, similarity_transform,
};
use grouprec_tests::devices;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn spin_6d_is_the_transpose_of_pytorch3d_6d_on_interleaved_input() {
    let p = [0.3f32, -1.2, 0.5, 0.9, 0.1, -0.4, 2.0, 0.0, 0.0, 0.1, 1.0, 0.2];
    // SPIN reads columns (d0, d2, d4) and (d1, d3, d5).
    let mut s = [0.0f32; 12];
    for r in 0..2 {
        for k in 0..3 {
            s[r * 6 + 2 * k] = p[r * 6 + k];
            s[r * 6 + 2 * k + 1] = p[r * 6 + 3 + k];
        }
    }
    for (name, device) in devices() {
        let rows = rot6d_to_matrix(
            Tensor::<1>::from_floats(p, &device).reshape([2, 6]),
            Rot6dConvention::RowsPytorch3d,
        );
        let cols = rot6d_to_matrix(
            Tensor::<1>::from_floats(s, &device).reshape([2, 6]),
            Rot6dConvention::ColumnsSpin,
        );
        let d = max_abs_diff(&values(rows.clone().swap_dims(1, 2)), &values(cols));
        assert!(d < 1e-6, "{name}: {d}");
        // Orthonormal with det +1: R Rᵀ = I.
        let eye = values(rows.clone().matmul(rows.swap_dims(1, 2)));
        let id = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0].repeat(2);
        assert!(max_abs_diff(&eye, &id) < 1e-5, "{name}");
    }
}

#[test]
fn axis_angle_round_trips_and_both_rodrigues_agree() {
    let aa = [0.0f32, 0.0, 0.0, 0.3, -0.2, 0.1, 1.5, 0.2, -0.7, 0.0, 2.5, 0.0, 1e-7, 0.0, 0.0];
    for (name, device) in devices() {
        let t = Tensor::<1>::from_floats(aa, &device).reshape([5, 3]);
        let spin = axis_angle_to_matrix_spin(t.clone());
        let smpl = axis_angle_to_matrix_smpl(t.clone());
        assert!(max_abs_diff(&values(spin.clone()), &values(smpl)) < 1e-6, "{name}");
        let back = values(matrix_to_axis_angle(spin));
        assert!(max_abs_diff(&back, &aa) < 2e-6, "{name}: {back:?}");
        assert!(back.iter().all(|x| x.is_finite()), "{name}: identity must not give NaN");
    }
}

#[test]
fn bbox_info_cliff_and_plain_and_padding_rows() {
    for (name, device) in devices() {
        let camera = CameraBatch {
            center: Tensor::<1>::from_floats([1060.0, 440.0, 0.0, 0.0], &device).reshape([2, 2]),
            scale: Tensor::<1>::from_floats([1.5, 0.0], &device),
            img_hw: Tensor::<1>::from_floats([1080.0, 1920.0, 0.0, 0.0], &device).reshape([2, 2]),
            focal: Tensor::<1>::from_floats([1000.0, 1.0], &device),
        };
        let cliff = values(bbox_info(&camera, BboxInfoMode::Cliff));
        // (2.8·100/1000, 2.8·(−100)/1000, (300 − 240)/60); padding row (0, 0, −4).
        let expected = [0.28, -0.28, 1.0, 0.0, 0.0, -4.0];
        assert!(max_abs_diff(&cliff, &expected) < 1e-6, "{name}: {cliff:?}");
        let plain = values(bbox_info(&camera, BboxInfoMode::Plain));
        assert!(max_abs_diff(&plain[..3], &[0.1, -0.1, 0.3]) < 1e-6, "{name}: {plain:?}");
    }
}

#[test]
fn crop_camera_projects_the_crop_centre_to_the_box_centre() {
    for (name, device) in devices() {
        // A person at the crop centre projects onto the box centre whatever the crop camera.
        let camera = CameraBatch {
            center: Tensor::<1>::from_floats([700.0, 300.0], &device).reshape([1, 2]),
            scale: Tensor::<1>::from_floats([1.2], &device),
            img_hw: Tensor::<1>::from_floats([720.0, 1280.0], &device).reshape([1, 2]),
            focal: Tensor::<1>::from_floats([1500.0], &device),
        };
        let cam = Tensor::<1>::from_floats([0.8, 0.0, 0.0], &device).reshape([1, 3]);
        let t = cam_crop_to_full(cam, &camera);
        let tv = values(t.clone());
        assert!((tv[2] - 2.0 * 1500.0 / (240.0 * 0.8)).abs() < 1e-3, "{name}: {tv:?}");
        let origin = Tensor::<3>::zeros([1, 1, 3], &device);
        let principal = Tensor::<1>::from_floats([640.0, 360.0], &device).reshape([1, 2]);
        let px = values(perspective_projection(origin, t, camera.focal.clone(), principal));
        assert!(max_abs_diff(&px, &[700.0, 300.0]) < 1e-2, "{name}: {px:?}");
    }
}

#[test]
fn procrustes_recovers_a_known_similarity() {
    let src: Vec<[f64; 3]> = (0..14)
        .map(|i| {
            let f = f64::from(i);
            [f.sin(), (1.7 * f).cos(), 0.1 * f - 0.5]
        })
        .collect();
    let (c, s) = (0.6f64.cos(), 0.6f64.sin());
    let target: Vec<[f64; 3]> = src
        .iter()
        .map(|p| {
            [1.3 * (c * p[0] - s * p[1]) + 0.2, 1.3 * (s * p[0] + c * p[1]) - 1.0, 1.3 * p[2] + 3.0]
        })
        .collect();
    let sim = similarity_transform(&src, &target);
    assert!((sim.scale - 1.3).abs() < 1e-10, "{}", sim.scale);
    assert!((sim.rotation.determinant() - 1.0).abs() < 1e-10);
    let aligned = procrustes_align_host(&src, &target);
    let err = aligned
        .iter()
        .zip(&target)
        .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(err < 1e-10, "{err}");
    // A mirrored target cannot be reached by a proper rotation: the reflection fix keeps det +1.
    let mirrored: Vec<[f64; 3]> = src.iter().map(|p| [-p[0], p[1], p[2]]).collect();
    assert!((similarity_transform(&src, &mirrored).rotation.determinant() - 1.0).abs() < 1e-10);
    // The batched tensor version agrees.
    for (name, device) in devices() {
        let flat = |pts: &[[f64; 3]]| pts.iter().flatten().map(|&x| x as f32).collect::<Vec<f32>>();
        let p = Tensor::<1>::from_floats(flat(&src).as_slice(), &device).reshape([1, 14, 3]);
        let q = Tensor::<1>::from_floats(flat(&target).as_slice(), &device).reshape([1, 14, 3]);
        let out = values(procrustes_align(p, q));
        assert!(max_abs_diff(&out, &flat(&target)) < 1e-5, "{name}");
    }
}

#[test]
fn translation_fit_recovers_a_known_translation() {
    let joints: Vec<[f64; 3]> = (0..26)
        .map(|i| {
            let f = f64::from(i);
            [0.3 * (0.7 * f).sin(), 0.9 * (f / 26.0) - 0.5, 0.15 * (1.3 * f).cos()]
        })
        .collect();
    let t = [0.4, -0.2, 7.5];
    let (focal, principal) = (1400.0, [960.0, 540.0]);
    let joints_2d: Vec<[f64; 2]> = joints
        .iter()
        .map(|p| {
            let z = p[2] + t[2];
            [focal * (p[0] + t[0]) / z + principal[0], focal * (p[1] + t[1]) / z + principal[1]]
        })
        .collect();
    let mut conf = vec![1.0; 26];
    conf[3] = 0.0; // an unseen joint
    let fit = TranslationFit {
        joints_3d: &joints,
        joints_2d: &joints_2d,
        confidence: &conf,
        focal,
        principal,
    };
    let est = estimate_translation(&fit);
    for k in 0..3 {
        assert!((est[k] - t[k]).abs() < 1e-9, "{est:?}");
    }
    // No confident joint: singular system, zeros as the official fallback.
    let zeros = vec![0.0; 26];
    let fit = TranslationFit { confidence: &zeros, ..fit };
    assert_eq!(estimate_translation(&fit), [0.0; 3]);
}
