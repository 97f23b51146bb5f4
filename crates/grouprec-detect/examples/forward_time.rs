//! Times one YOLOX forward pass on random weights:
//! `cargo run --release -p grouprec-detect --example forward_time -- [s|m|l|x] [H] [W] [device]`
//! (device: `flex` (default), `ndarray`, `wgpu`, `cpu`, as `grouprec-device` names them).

use std::time::Instant;

use burn::prelude::*;
use grouprec_detect::YoloxConfig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: &str| args.get(i).cloned().unwrap_or_else(|| default.to_owned());
    let config = match arg(0, "x").as_str() {
        "s" => YoloxConfig::yolox_s(),
        "m" => YoloxConfig::yolox_m(),
        "l" => YoloxConfig::yolox_l(),
        _ => YoloxConfig::yolox_x(),
    };
    let (h, w): (usize, usize) = (arg(1, "800").parse()?, arg(2, "1440").parse()?);
    let name: grouprec_device::DeviceName = arg(3, "flex").parse()?;
    let device = grouprec_device::device(name)?;
    let model = config.init(&device);
    let x = Tensor::<4>::zeros([1, 3, h, w], &device);
    for run in 0..3 {
        let start = Instant::now();
        let out = model.forward(x.clone());
        let dims = out.dims();
        let _ = out.into_data();
        println!("run {run}: {dims:?} in {:.3} s", start.elapsed().as_secs_f64());
    }
    Ok(())
}
