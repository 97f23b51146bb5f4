//! The wgpu path runs end to end: SMPL forward and a rotation conversion on wgpu agree with
//! flex. Skipped, with the reason printed, when wgpu is not compiled in or no Vulkan driver
//! (real or Mesa's software lavapipe, which `.ci/run` installs) is present.

use burn::prelude::*;
use grouprec_device::{DeviceName, wgpu_unavailable_reason};
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};

#[test]
fn wgpu_smpl_forward_matches_flex() {
    if let Some(reason) = wgpu_unavailable_reason() {
        eprintln!("skipped: wgpu smoke test: {reason}");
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
