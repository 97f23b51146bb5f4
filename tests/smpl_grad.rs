//! Gradients of the LBS output w.r.t. betas and rotations against central finite differences,
//! on a tiny random body model (24 joints, SMPL's tree, 40 vertices, pose correctives on).

use burn::prelude::*;
use grouprec_smpl::data::{NUM_POSE_BASIS, SMPL_PARENTS};
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplData, SmplInput};
use grouprec_tests::devices;

/// A deterministic pseudo-random stream in [−1, 1).
fn stream(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn tiny_model() -> BodyModel {
    let (nv, ns) = (40, 4);
    let mut r = stream(7);
    let v_template: Vec<f64> = (0..nv * 3).map(|_| r()).collect();
    let shapedirs: Vec<f64> = (0..nv * 3 * ns).map(|_| 0.1 * r()).collect();
    let posedirs: Vec<f64> = (0..nv * 3 * NUM_POSE_BASIS).map(|_| 0.01 * r()).collect();
    let mut weights = vec![0.0; nv * 24];
    for v in 0..nv {
        let row: Vec<f64> = (0..24).map(|_| r().abs() + 0.01).collect();
        let s: f64 = row.iter().sum();
        for j in 0..24 {
            weights[v * 24 + j] = row[j] / s;
        }
    }
    let mut j_regressor = vec![0.0; 24 * nv];
    for j in 0..24 {
        for k in 0..3 {
            j_regressor[j * nv + (j + 7 * k) % nv] = 1.0 / 3.0;
        }
    }
    let data = SmplData {
        v_template,
        shapedirs,
        posedirs,
        j_regressor,
        weights,
        parents: SMPL_PARENTS.to_vec(),
        faces: vec![[0, 1, 2]],
        num_vertices: nv,
        num_betas: ns,
    };
    data.validate("tiny").unwrap();
    BodyModel { data, halpe: None, h36m: None }
}

fn objective(smpl: &Smpl, betas: Tensor<2>, pose: Tensor<2>, w: Tensor<3>) -> Tensor<1> {
    let out = smpl.forward(SmplInput { betas, pose: Pose::AxisAngle(pose), translation: None });
    (out.vertices * w).sum() + out.joints.sum()
}

#[test]
fn lbs_gradients_match_finite_differences() {
    let model = tiny_model();
    let mut r = stream(11);
    let betas0: Vec<f32> = (0..4).map(|_| r() as f32).collect();
    let pose0: Vec<f32> = (0..72).map(|_| 0.4 * r() as f32).collect();
    let w0: Vec<f32> = (0..120).map(|_| r() as f32).collect();
    for (name, base) in devices() {
        let device = base.clone().autodiff();
        let smpl = Smpl::new(&model, &device);
        let betas =
            Tensor::<1>::from_floats(betas0.as_slice(), &device).reshape([1, 4]).require_grad();
        let pose =
            Tensor::<1>::from_floats(pose0.as_slice(), &device).reshape([1, 72]).require_grad();
        let w = Tensor::<1>::from_floats(w0.as_slice(), &device).reshape([1, 40, 3]);
        let grads = objective(&smpl, betas.clone(), pose.clone(), w.clone()).backward();
        let g_betas: Vec<f32> = betas.grad(&grads).unwrap().into_data().iter::<f32>().collect();
        let g_pose: Vec<f32> = pose.grad(&grads).unwrap().into_data().iter::<f32>().collect();

        // Finite differences on the plain (non-autodiff) device.
        let plain = Smpl::new(&model, &base);
        let f = |b: &[f32], p: &[f32]| -> f64 {
            let bt = Tensor::<1>::from_floats(b, &base).reshape([1, 4]);
            let pt = Tensor::<1>::from_floats(p, &base).reshape([1, 72]);
            let wt = Tensor::<1>::from_floats(w0.as_slice(), &base).reshape([1, 40, 3]);
            f64::from(objective(&plain, bt, pt, wt).into_scalar::<f32>())
        };
        let eps = 1e-2f32;
        for k in 0..4 {
            let (mut up, mut dn) = (betas0.clone(), betas0.clone());
            up[k] += eps;
            dn[k] -= eps;
            let fd = (f(&up, &pose0) - f(&dn, &pose0)) / (2.0 * f64::from(eps));
            let g = f64::from(g_betas[k]);
            assert!((fd - g).abs() <= 2e-2 * (1.0 + g.abs()), "{name} beta {k}: fd {fd} vs {g}");
        }
        // Root, a knee, the neck and a wrist, every axis.
        for k in [0, 1, 2, 12, 13, 14, 36, 37, 38, 60, 61, 62] {
            let (mut up, mut dn) = (pose0.clone(), pose0.clone());
            up[k] += eps;
            dn[k] -= eps;
            let fd = (f(&betas0, &up) - f(&betas0, &dn)) / (2.0 * f64::from(eps));
            let g = f64::from(g_pose[k]);
            assert!((fd - g).abs() <= 2e-2 * (1.0 + g.abs()), "{name} pose {k}: fd {fd} vs {g}");
        }
        assert!(g_pose.iter().any(|&x| x.abs() > 1e-3), "{name}: gradients vanish");
    }
}
