//! A 10,000 × 8,000 photo through `grouprec infer`, small enough for CI: tiled detection with
//! an untrained YOLOX-S at 256 px slices (1,911 slices plus the full-image pass), then 60
//! given people cut from the full-resolution photo and reasoned over as one crowd; the
//! pictures come out downscaled to the default 4096 px, the JSON at full resolution.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use grouprec_detect::YoloxSize;
use grouprec_image::{Rgb, RgbImage};

const BIN: &str = env!("CARGO_BIN_EXE_grouprec");
const WIDTH: u32 = 10_000;
const HEIGHT: u32 = 8_000;

fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-large-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(BIN).args(args).current_dir(dir).output().expect("run grouprec");
    assert!(
        out.status.success(),
        "{args:?}: {:?}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A large photo with texture everywhere (so that no slice is blank), as a JPEG.
fn write_photo(path: &Path) {
    let img = RgbImage::from_fn(WIDTH, HEIGHT, |x, y| {
        Rgb([(x / 7 % 256) as u8, (y / 5 % 256) as u8, ((x / 40 + y / 60) % 2 * 180) as u8])
    });
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    image::codecs::jpeg::JpegEncoder::new_with_quality(file, 80).encode_image(&img).unwrap();
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn a_ten_by_eight_thousand_photo_through_tiled_inference() {
    let dir = scratch("tiles");
    write_photo(&dir.join("big.jpg"));
    // An untrained YOLOX-S as the official code builds one (prior-probability biases: it finds
    // no one, so the run's cost is the slicing, not a random crowd).
    let mut detector = YoloxSize::S.config(1).init(&grouprec_device::flex());
    detector.head.initialize_biases(0.01);
    std::fs::write(dir.join("yolox_s.safetensors"), detector.export_safetensors().unwrap())
        .unwrap();
    let tiled = run_in(
        &dir,
        &[
            "infer",
            "big.jpg",
            "--random-weights",
            "--arch",
            "relation_joint",
            "--detector-weights",
            "yolox_s.safetensors",
            "--detector-size",
            "256x256",
            "--tiles",
            "auto",
            "--output",
            "tiled",
        ],
    );
    let stdout = String::from_utf8_lossy(&tiled.stdout);
    assert!(stdout.contains("1 image(s) written to tiled (0 people), 0 failed"), "{stdout}");
    let r = json(&dir.join("tiled/big.json"));
    assert_eq!(
        (r["image"]["width"].as_u64(), r["image"]["height"].as_u64()),
        (Some(10_000), Some(8_000))
    );
    let source = r["detector"]["source"].as_str().unwrap();
    assert!(source.contains("SAHI tiles auto = 256x256, overlap 0.2"), "{source}");
    let tiles = &r["detector"]["tiles"];
    assert_eq!(tiles["slices"].as_u64(), Some(1911), "{tiles}");
    assert_eq!(tiles["full_image_pass"].as_bool(), Some(true));
    assert_eq!(tiles["boxes_before_merge"].as_u64(), Some(0));
    assert_eq!(r["people"].as_array().map(Vec::len), Some(0));
    let skeleton = image::open(dir.join("tiled/big_skeleton.png")).unwrap();
    assert_eq!((skeleton.width(), skeleton.height()), (4096, 3277));

    // 60 given people over the whole photo, one crowd: crops of the full-resolution photo
    let boxes: Vec<String> = (0..60)
        .map(|i| {
            let (x, y) = (150 + (i % 10) * 980, 300 + (i / 10) * 1250);
            format!(r#"{{"image_id": "big.jpg", "bbox": [{x}, {y}, 120, 330], "score": 0.9}}"#)
        })
        .collect();
    std::fs::write(dir.join("boxes.json"), format!("[{}]", boxes.join(","))).unwrap();
    run_in(
        &dir,
        &[
            "infer",
            "big.jpg",
            "--random-weights",
            "--arch",
            "relation_joint",
            "--relation",
            "neighbourhoods",
            "--boxes",
            "boxes.json",
            "--output",
            "given",
        ],
    );
    let r = json(&dir.join("given/big.json"));
    let people = r["people"].as_array().unwrap();
    assert_eq!(people.len(), 60);
    for p in people {
        assert_eq!(p["group"]["sample"].as_u64(), Some(0), "one crowd: {p}");
        let b: Vec<f64> =
            p["bbox"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!(b[2] - b[0] == 120.0 && b[3] - b[1] == 330.0 && b[2] <= 10_000.0, "{b:?}");
    }
    let skeleton = image::open(dir.join("given/big_skeleton.png")).unwrap();
    assert_eq!((skeleton.width(), skeleton.height()), (4096, 3277));
    std::fs::remove_dir_all(&dir).unwrap();
}
