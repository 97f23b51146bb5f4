//! The wgpu path runs end to end: SMPL forward and a rotation conversion on wgpu agree with
//! flex. Skipped, with the reason printed, when wgpu is not compiled in or no Vulkan driver
//! (real or Mesa's software lavapipe, which `.ci/run` installs) is present — a failure instead
//! with `GROUPREC_REQUIRE=wgpu` (`grouprec_device::skip_or_fail`).

use burn::prelude::*;
use grouprec_device::DeviceName;
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};

#[test]
fn wgpu_smpl_forward_matches_flex() {
    if grouprec_device::skip_or_fail_wgpu("wgpu smoke test") {
        return;
    }
    let model = BodyModel::surrogate();
    let run = |device: &Device| -> Vec<f32> {
        let smpl = Smpl::new(&model, device);
        let betas =
            Tensor::<1>::from_floats([0.5, -1.0, 0.3, 0.0, 0.2, 0.0, 0.0, 0.1, 0.0, -0.4], device)
                .reshape([1, 10]);
        let pose: Vec<f32> = (0..72).map(|i| 0.2 * ((i as f32) * 0.37).sin()).collect();
        let pose = Tensor::<1>::from_floats(pose.as_slice(), device).reshape([1, 72]);
        let out = smpl.forward(SmplInput { betas, pose: Pose::AxisAngle(pose), translation: None });
        out.vertices.into_data().iter::<f32>().collect()
    };
    let wgpu = grouprec_device::device(DeviceName::Wgpu).unwrap();
    let on_wgpu = run(&wgpu);
    let on_flex = run(&grouprec_device::flex());
    let err = grouprec_parity::relative_l2(&on_wgpu, &on_flex);
    eprintln!("wgpu vs flex SMPL vertices: relative L2 {err:.3e}");
    assert!(err < 1e-5, "wgpu disagrees with flex: {err}");
}

/// YOLOX-S (the detector's smallest official size) at 64×96: the same weights, imported onto
/// wgpu, give flex's decoded predictions.
#[test]
fn wgpu_yolox_forward_matches_flex() {
    if grouprec_device::skip_or_fail_wgpu("wgpu YOLOX smoke test") {
        return;
    }
    let config = grouprec_detect::YoloxConfig::yolox_s();
    let flex = grouprec_device::flex();
    let reference = config.init(&flex);
    let weights = reference.export_safetensors().unwrap();
    let input: Vec<f32> = (0..3 * 64 * 96).map(|i| ((i as f32) * 0.013).sin()).collect();
    let run = |model: &grouprec_detect::Yolox, device: &Device| -> Vec<f32> {
        let x = Tensor::<1>::from_floats(input.as_slice(), device).reshape([1, 3, 64, 96]);
        model.forward(x).into_data().iter::<f32>().collect()
    };
    let wgpu = grouprec_device::device(DeviceName::Wgpu).unwrap();
    let mut on_wgpu = config.init(&wgpu);
    on_wgpu.import(grouprec_store::WeightSource::SafetensorsBytes(weights)).unwrap();
    let err = grouprec_parity::relative_l2(&run(&on_wgpu, &wgpu), &run(&reference, &flex));
    eprintln!("wgpu vs flex YOLOX-S outputs: relative L2 {err:.3e}");
    assert!(err < 1e-4, "wgpu disagrees with flex: {err}");
}
