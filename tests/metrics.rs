//! The evaluation metrics: every `metric.*` golden of the official implementation on each CPU
//! backend, and the device-side joint regression against its host twin. Hand-worked examples of
//! each metric are unit tests in `grouprec-eval` (`metrics::tests`).

use burn::prelude::*;
use grouprec_eval::metrics::{
    LspInput, PanopticInput, hybrid_h36m_joints, hybrid_h36m_joints_host, mpjpe_h36m, mpjpe_lsp,
    pa_mpjpe_lsp,
};
use grouprec_eval::{AnnotatedPoses, Poses};
use grouprec_parity::Golden;
use grouprec_smpl::JointRegressor;
use grouprec_smpl::load::load_regressor_npy;
use grouprec_tests::{devices, fixture};

const KEYS: [&str; 7] = [
    "metric.mpjpe_h36m_instance",
    "metric.mpjpe_h36m",
    "metric.mpjpe_lsp_instance",
    "metric.mpjpe_lsp",
    "metric.pa_mpjpe_lsp",
    "metric.pck_instance",
    "metric.pck",
];

/// A directory holding only `metrics_golden.safetensors`, so the parity run checks just it (the
/// regressors are found through the reference directory).
fn metrics_only_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-metrics-golden-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(fixture("metrics_golden.safetensors"), dir.join("metrics_golden.safetensors"))
        .unwrap();
    dir
}

#[test]
fn every_metric_golden_passes_on_each_cpu_backend() {
    let dir = metrics_only_dir();
    for (name, device) in devices() {
        let report = grouprec_parity::run(&dir, &device).unwrap();
        println!("{name}:\n{report}");
        for key in KEYS {
            let row = report.rows.iter().find(|r| r.key == key);
            assert!(row.is_some_and(|r| r.pass()), "{name}: {key}: {row:?}");
        }
        assert!(report.all_pass(), "{name}: failures {:?}", report.failures());
        assert_eq!(report.rows.len(), KEYS.len(), "{name}: unexpected rows");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn regressor_tensor(r: &JointRegressor, device: &Device) -> Tensor<2> {
    let v: Vec<f32> = r.weights.iter().map(|&x| x as f32).collect();
    Tensor::<1>::from_floats(v.as_slice(), device).reshape([r.num_joints, r.num_vertices])
}

#[test]
fn hybrid_h36m_joints_device_matches_host_and_golden() {
    let g = Golden::open(&fixture("metrics_golden.safetensors")).unwrap();
    let nv = g.get("pred_verts").unwrap().shape[1];
    let halpe = load_regressor_npy(&fixture("J_regressor_halpe.npy"), nv).unwrap();
    let h36m = load_regressor_npy(&fixture("J_regressor_h36m.npy"), nv).unwrap();
    let (_, first) = devices().into_iter().next().unwrap();
    let host_verts = Poses::from_tensor(g.tensor::<3>("pred_verts", &first).unwrap());
    let host = hybrid_h36m_joints_host(&host_verts, &halpe, &h36m);
    let gt = AnnotatedPoses::from_tensor(g.tensor::<3>("gt_h36m17", &first).unwrap());
    let host_err = mpjpe_h36m(&PanopticInput { pred_h36m: &host, gt_h36m: &gt });
    let reference = &g.get("metric.mpjpe_h36m_instance").unwrap().data;
    for (ours, r) in host_err.values.iter().zip(reference) {
        assert!((ours - f64::from(*r)).abs() / f64::from(*r) < 1e-4, "host {ours} vs {r}");
    }
    for (name, device) in devices() {
        let verts = g.tensor::<3>("pred_verts", &device).unwrap();
        let (hr, jr) = (regressor_tensor(&halpe, &device), regressor_tensor(&h36m, &device));
        let joints = Poses::from_tensor(hybrid_h36m_joints(verts, &hr, &jr));
        assert_eq!((joints.len(), joints.num_points()), (host.len(), 17));
        let worst = joints
            .people()
            .flatten()
            .zip(host.people().flatten())
            .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs()))
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "{name}: device vs host joints differ by {worst} m");
        // No people: an empty batch, not a panic.
        let empty = hybrid_h36m_joints(Tensor::zeros([0, nv, 3], &device), &hr, &jr);
        assert_eq!(empty.dims(), [0, 17, 3], "{name}");
    }
}

#[test]
fn golden_inputs_give_finite_per_person_values_and_pa_is_below_mpjpe() {
    let g = Golden::open(&fixture("metrics_golden.safetensors")).unwrap();
    let (_, device) = devices().into_iter().next().unwrap();
    let pred = Poses::from_tensor(g.tensor::<3>("pred_joints", &device).unwrap());
    let gt = AnnotatedPoses::from_tensor(g.tensor::<3>("gt_joints", &device).unwrap());
    let input = LspInput { pred_halpe: &pred, gt_halpe: &gt };
    let (mpjpe, pa) = (mpjpe_lsp(&input), pa_mpjpe_lsp(&input));
    assert!(mpjpe.non_finite.is_empty() && pa.non_finite.is_empty());
    assert_eq!(pa.values.len(), pred.len());
    // Procrustes minimises the unmasked error, so the masked mean is not strictly bounded per
    // person, but on the batch the aligned error is well below the root-aligned one.
    assert!(pa.mean().unwrap() < mpjpe.mean().unwrap());
}
