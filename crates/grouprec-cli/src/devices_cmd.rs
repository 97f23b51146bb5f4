//! `grouprec devices`: every device name, and whether it computes on this machine (in a given
//! float type) or why not — what a user checks before `--device wgpu`, and what the GPU check
//! (`scripts/gpu-check.sh`) reads to choose its backends.

use grouprec_device::{ALL_DEVICE_NAMES, DeviceName, FloatPrecision};

/// One line per name: `NAME available (…)` or `NAME unavailable: REASON`. `cpu` shares its
/// backend's probe (burn fixes a device's float type once per process).
pub fn run(float: FloatPrecision) -> anyhow::Result<()> {
    let mut probed: Vec<(DeviceName, Result<(), String>)> = Vec::new();
    for name in ALL_DEVICE_NAMES {
        let backend = name.resolved();
        let result = match probed.iter().find(|(n, _)| *n == backend) {
            Some((_, r)) => r.clone(),
            None => {
                let r = grouprec_device::probe(backend, float);
                probed.push((backend, r.clone()));
                r
            }
        };
        let detail = match name {
            DeviceName::Cpu => {
                format!(" (= {backend}; GEMM kernels {})", grouprec_device::cpu_gemm_kernels())
            }
            _ => String::new(),
        };
        match result {
            Ok(()) => println!("{:<8} available in {float}{detail}", name.as_str()),
            Err(why) => println!("{:<8} unavailable: {why}", name.as_str()),
        }
    }
    Ok(())
}
