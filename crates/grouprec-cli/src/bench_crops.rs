//! `grouprec bench crops`: CLIFF crops per second from one 1920×1080 image with 32 boxes
//! (the input side of the `relation` model), on one thread and on several.

use std::time::Instant;

use clap::Args;
use grouprec_image::crops::{RgbImage, cliff_crop};

/// Arguments of `bench crops`.
#[derive(Debug, Args)]
pub struct CropsArgs {
    /// Boxes per image.
    #[arg(long, default_value_t = 32)]
    pub boxes: usize,
    /// Timed passes over all boxes (after one warm-up pass).
    #[arg(long, default_value_t = 10)]
    pub iters: usize,
    /// Threads of the second row (0 = available parallelism).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

/// A deterministic 1920×1080 test image (smooth gradients plus a checker, so that the
/// interpolation reads varied values).
pub(crate) fn image() -> RgbImage {
    RgbImage::from_fn(1920, 1080, |x, y| {
        let checker = if (x / 16 + y / 16) % 2 == 0 { 40 } else { 0 };
        grouprec_image::Rgb([
            ((x / 8) % 216 + checker) as u8,
            ((y / 5) % 216 + checker) as u8,
            ((x + y) % 256) as u8,
        ])
    })
}

/// `n` person boxes of crowd-like sizes (40–400 px tall) spread over the image, a few of
/// them leaving it.
pub(crate) fn boxes(n: usize) -> Vec<[f64; 4]> {
    (0..n)
        .map(|i| {
            let t = i as f64;
            let h = 40.0 + (t * 37.0) % 360.0;
            let w = h * (0.35 + 0.1 * ((t * 0.7).sin() + 1.0));
            let cx = (t * 263.0) % 2000.0 - 40.0;
            let cy = 200.0 + (t * 149.0) % 800.0;
            [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0]
        })
        .collect()
}

fn pass(img: &RgbImage, boxes: &[[f64; 4]]) -> anyhow::Result<f32> {
    let mut sum = 0.0;
    for b in boxes {
        sum += cliff_crop(img, *b)?.data[0];
    }
    Ok(sum)
}

pub fn run(args: &CropsArgs) -> anyhow::Result<()> {
    let img = image();
    let boxes = boxes(args.boxes);
    let threads = if args.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        args.threads
    };
    println!(
        "CLIFF crops (256×192, INTER_LINEAR) of {} boxes from a 1920×1080 image, {} passes after 1 warm-up",
        boxes.len(),
        args.iters
    );
    println!();
    println!("| threads | ms / image | crops / s |");
    println!("|--------:|-----------:|----------:|");
    for t in [1, threads] {
        pass(&img, &boxes)?;
        let start = Instant::now();
        let chunk = boxes.len().div_ceil(t).max(1);
        for _ in 0..args.iters {
            std::thread::scope(|s| -> anyhow::Result<()> {
                let handles: Vec<_> =
                    boxes.chunks(chunk).map(|c| s.spawn(|| pass(&img, c))).collect();
                for h in handles {
                    h.join().map_err(|_| anyhow::anyhow!("crop thread panicked"))??;
                }
                Ok(())
            })?;
        }
        let secs = start.elapsed().as_secs_f64() / args.iters.max(1) as f64;
        println!("| {t:7} | {:10.2} | {:9.0} |", secs * 1e3, boxes.len() as f64 / secs);
        if threads == 1 {
            break;
        }
    }
    Ok(())
}
