//! Half precision, in its own test process: burn fixes a device's float type once per process
//! (the flex device is one global), so this cannot share a binary with the f32 tests.

use grouprec_device::{DeviceName, FloatPrecision, device_in};

/// The CPU backend in f16: it makes f16 tensors, computes, and reads back as f32; a second,
/// conflicting setting is refused with the reason.
#[test]
fn half_precision_device_computes_in_f16() {
    assert_eq!("F16".parse::<FloatPrecision>(), Ok(FloatPrecision::F16));
    assert_eq!(
        "f8".parse::<FloatPrecision>(),
        Err("unknown precision `f8` (expected f32, f16 or bf16)".to_owned())
    );
    let device = device_in(DeviceName::Flex, FloatPrecision::F16).expect("flex f16");
    let t = burn::prelude::Tensor::<1>::from_floats([1.0, 2.0, 1.0e-4], &device);
    assert_eq!(t.dtype(), burn::tensor::DType::F16);
    let v: Vec<f32> = (t * 3.0).into_data().iter::<f32>().collect();
    assert_eq!(v[..2], [3.0, 6.0]);
    // 1e-4 · 3 in f16 (10-bit mantissa) is not 3e-4 exactly, but within half an ulp (1.5e-7).
    assert!((v[2] - 3.0e-4).abs() < 2e-7 && v[2] != 3.0e-4, "{}", v[2]);
    let again = device_in(DeviceName::Flex, FloatPrecision::Bf16).err().map(|e| e.to_string());
    assert!(
        again.as_deref().is_some_and(|e| e.starts_with("device `flex` cannot compute in bf16: ")),
        "{again:?}"
    );
}
