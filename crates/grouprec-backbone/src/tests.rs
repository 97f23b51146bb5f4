//! Fixture-free checks on tiny configurations (the official-size ones are in `tests/`).
#![allow(clippy::unwrap_used)]

use burn::prelude::*;
use burn::tensor::Distribution;

use grouprec_store::{WeightSource, export_safetensors, load_weights, state_dict_shapes};

use crate::{HrnetConfig, OFFICIAL_PREFIX, ResnetConfig};

fn tiny_hrnet() -> HrnetConfig {
    HrnetConfig::new([2, 4, 6, 8])
        .with_num_modules([1, 2, 1])
        .with_num_blocks(1)
        .with_layer1_blocks(1)
        .with_head_channels([2, 3, 4, 5])
        .with_out_channels(16)
}

fn values(t: Tensor<2>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

/// Export → import into a differently initialised model reproduces the outputs exactly.
#[test]
fn export_import_round_trip() {
    for (name, device) in grouprec_device::cpu_test_devices() {
        device.seed(3);
        let x = Tensor::<4>::random([2, 3, 64, 32], Distribution::Normal(0.0, 1.0), &device);
        let a = tiny_hrnet().init(&device);
        let bytes = export_safetensors(&a, OFFICIAL_PREFIX).unwrap();
        let mut b = tiny_hrnet().init(&device);
        assert_ne!(values(a.forward(x.clone())), values(b.forward(x.clone())), "{name}");
        let report =
            load_weights(&mut b, WeightSource::SafetensorsBytes(bytes), OFFICIAL_PREFIX).unwrap();
        assert_eq!(report.applied, state_dict_shapes(&a, "").len());
        let out = b.forward(x.clone());
        assert_eq!(out.dims(), [2, 16], "{name}");
        assert_eq!(values(a.forward(x)), values(out), "{name}");

        let r = ResnetConfig::resnet18().init(&device);
        let bytes = export_safetensors(&r, "").unwrap();
        let mut r2 = ResnetConfig::resnet18().init(&device);
        load_weights(&mut r2, WeightSource::SafetensorsBytes(bytes), "").unwrap();
        let x = Tensor::<4>::random([1, 3, 64, 64], Distribution::Normal(0.0, 1.0), &device);
        assert_eq!(values(r.forward(x.clone())), values(r2.forward(x)), "{name}");
    }
}

/// The `None` slots of the official `ModuleList`s keep their indices in the paths.
#[test]
fn none_slots_keep_their_indices() {
    let keys: Vec<String> = state_dict_shapes(&tiny_hrnet().init(&Device::flex()), "")
        .into_iter()
        .map(|(k, _)| k)
        .collect();
    let has = |k: &str| keys.iter().any(|key| key == k);
    assert!(has("transition1.0.0.weight") && has("transition1.1.0.0.weight"));
    assert!(
        has("transition2.2.0.0.weight") && !keys.iter().any(|k| k.starts_with("transition2.0"))
    );
    assert!(has("transition3.3.0.1.running_mean"));
    assert!(has("stage3.1.fuse_layers.2.0.1.0.weight") && has("stage3.1.fuse_layers.0.2.1.bias"));
    assert!(!keys.iter().any(|k| k.contains("fuse_layers.1.1.")));
    assert!(has("downsamp_modules.2.0.bias") && has("final_layer.0.bias"));
}

/// Nearest ×2 upsampling repeats each pixel, as `nn.Upsample(scale_factor=2)` does.
#[test]
fn fuse_upsampling_is_pixel_repetition() {
    let device = Device::flex();
    let x = Tensor::<1>::from_floats([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &device).reshape([1, 1, 2, 3]);
    let y = crate::hrnet::upsample_nearest(x, 2);
    assert_eq!(y.dims(), [1, 1, 4, 6]);
    let v: Vec<f32> = y.into_data().iter::<f32>().collect();
    assert_eq!(&v[..12], &[1., 1., 2., 2., 3., 3., 1., 1., 2., 2., 3., 3.]);
    assert_eq!(&v[12..18], &[4., 4., 5., 5., 6., 6.]);
}
