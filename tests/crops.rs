//! The CLIFF and SPIN person crops (`grouprec-data`): the `crops_golden` rows, zero padding,
//! boxes matching the image, the round-half-to-even window corners, and the error cases.

use grouprec_image::Error as ImageError;
use grouprec_image::crops::{
    CliffCrop, CropWindow, IMAGENET_MEAN, IMAGENET_STD, Rgb, RgbImage, SpinCrop, cliff_crop,
    crops_to_tensor, spin_crop,
};
use grouprec_image::read_rgb;
use grouprec_parity::Golden;
use grouprec_tests::{devices, fixture};

/// A directory holding only `crops_golden.safetensors` (the PNG is found through the reference
/// directory), so the parity run checks just it.
fn crops_only_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-crops-golden-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(fixture("crops_golden.safetensors"), dir.join("crops_golden.safetensors"))
        .unwrap();
    dir
}

#[test]
fn crops_golden_rows_pass() {
    let dir = crops_only_dir();
    let (name, device) = &devices()[0];
    let report = grouprec_parity::run(&dir, device).unwrap();
    println!("{name}:\n{report}");
    let keys = ["cliff_crops", "cliff_center", "cliff_scale", "spin_crops"];
    for key in keys {
        let row = report.rows.iter().find(|r| r.key == key);
        assert!(row.is_some_and(|r| r.pass() && r.tolerance == 1e-3), "{key}: {row:?}");
    }
    assert_eq!(report.rows.len(), keys.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Host-side comparison too: the crops match the golden far inside the tolerance.
#[test]
fn host_crops_match_golden_closely() {
    let g = Golden::open(&fixture("crops_golden.safetensors")).unwrap();
    let img = read_rgb(&fixture("crop_source.png")).unwrap();
    assert_eq!(img.dimensions(), (480, 360));
    let boxes = g.get("boxes").unwrap();
    let (cliff_ref, spin_ref) = (g.get("cliff_crops").unwrap(), g.get("spin_crops").unwrap());
    let (cn, sn) = (3 * 256 * 192, 3 * 224 * 224);
    for (i, b) in boxes.data.chunks_exact(4).enumerate() {
        let bbox = [b[0], b[1], b[2], b[3]].map(f64::from);
        let c = cliff_crop(&img, bbox).unwrap();
        let s = spin_crop(&img, bbox).unwrap();
        let ec = grouprec_parity::relative_l2(&c.data, &cliff_ref.data[i * cn..(i + 1) * cn]);
        let es = grouprec_parity::relative_l2(&s.data, &spin_ref.data[i * sn..(i + 1) * sn]);
        assert!(ec < 1e-5 && es < 1e-5, "box {i}: cliff {ec:e}, spin {es:e}");
    }
}

fn padded_value(c: usize) -> f32 {
    -IMAGENET_MEAN[c] / IMAGENET_STD[c]
}

fn normalized(v: u8, c: usize) -> f32 {
    (f32::from(v) / 255.0 - IMAGENET_MEAN[c]) / IMAGENET_STD[c]
}

#[test]
fn boxes_outside_the_image_give_the_padded_value() {
    let img = RgbImage::from_pixel(64, 48, Rgb([200, 100, 50]));
    for bbox in [[100.0, 10.0, 140.0, 60.0], [-90.0, -80.0, -10.0, -5.0], [10.0, 60.0, 30.0, 90.0]]
    {
        for crop in [cliff_crop(&img, bbox).unwrap(), spin_crop(&img, bbox).unwrap()] {
            let plane = crop.rows * crop.cols;
            for c in 0..3 {
                let v = padded_value(c);
                assert!(
                    crop.data[c * plane..(c + 1) * plane].iter().all(|&x| (x - v).abs() < 1e-6),
                    "{bbox:?} channel {c}"
                );
            }
        }
    }
}

#[test]
fn box_matching_the_image() {
    // 480×360 image, box = the whole image.
    let img = RgbImage::from_pixel(480, 360, Rgb([10, 20, 30]));
    let bbox = [0.0, 0.0, 480.0, 360.0];

    // CLIFF: scale = 1.1·max(640, 360)/200 = 3.52, h = 704, w = 528.
    let g = CliffCrop::from_box(bbox).unwrap();
    assert_eq!(g.center, [240.0, 180.0]);
    assert!((g.scale - 3.52).abs() < 1e-12);
    assert_eq!(g.window().unwrap(), CropWindow { ul: [-24, -172], br: [504, 532] });
    let c = cliff_crop(&img, bbox).unwrap();
    let plane = 256 * 192;
    // Row 128, column 96: inside the image. Row 0 / column 0: padding.
    for ch in 0..3 {
        let at = |r: usize, col: usize| c.data[ch * plane + r * 192 + col];
        assert!((at(128, 96) - normalized([10, 20, 30][ch], ch)).abs() < 1e-5);
        assert!((at(0, 96) - padded_value(ch)).abs() < 1e-6);
        assert!((at(128, 0) - padded_value(ch)).abs() < 1e-6);
    }

    // SPIN: square side 480, ul = (0, −60), br = (480, 420): rows above 60 and below 420 pad.
    let s = SpinCrop::from_box(bbox).unwrap();
    assert_eq!(s.window().unwrap(), CropWindow { ul: [0, -60], br: [480, 420] });
    let c = spin_crop(&img, bbox).unwrap();
    let plane = 224 * 224;
    for ch in 0..3 {
        let at = |r: usize, col: usize| c.data[ch * plane + r * 224 + col];
        // Columns span the image exactly, so the first and last columns are image pixels.
        assert!((at(112, 0) - normalized([10, 20, 30][ch], ch)).abs() < 1e-5);
        assert!((at(112, 223) - normalized([10, 20, 30][ch], ch)).abs() < 1e-5);
        assert!((at(0, 112) - padded_value(ch)).abs() < 1e-6);
        assert!((at(223, 112) - padded_value(ch)).abs() < 1e-6);
    }
}

#[test]
fn cliff_window_rounds_half_to_even() {
    // scale 1 → h = 200, w = 150.
    let at = |cx: f64, cy: f64| CliffCrop { center: [cx, cy], scale: 1.0 }.window().unwrap();
    // cx − 75 = −74.5 → −74, cx + 75 = 75.5 → 76; cy − 100 = −99.5 → −100, 100.5 → 100.
    assert_eq!(at(0.5, 0.5), CropWindow { ul: [-74, -100], br: [76, 100] });
    // −73.5 → −74, 76.5 → 76; 1.5 − 100 = −98.5 → −98, 101.5 → 102.
    assert_eq!(at(1.5, 1.5), CropWindow { ul: [-74, -98], br: [76, 102] });
    // 2.5 → 2 at the origin side: cx = 77.5 → ul 2.5 → 2, br 152.5 → 152.
    assert_eq!(at(77.5, 100.0), CropWindow { ul: [2, 0], br: [152, 200] });
    // Not a tie: ordinary rounding.
    assert_eq!(at(77.6, 100.4), CropWindow { ul: [3, 0], br: [153, 200] });
}

#[test]
fn spin_window_truncates_toward_zero() {
    let at = |cx: f64, cy: f64| SpinCrop { center: [cx, cy], scale: 0.5 }.window().unwrap();
    // Side 100: 0.7 − 50 = −49.3 → −49 (toward zero), 50.7 → 50.
    assert_eq!(at(0.7, 60.9), CropWindow { ul: [-49, 10], br: [50, 110] });
}

#[test]
fn degenerate_boxes_are_errors() {
    let img = RgbImage::new(32, 32);
    for bbox in [
        [10.0, 10.0, 10.0, 20.0],
        [10.0, 10.0, 20.0, 10.0],
        [10.0, 10.0, 5.0, 20.0],
        [f64::NAN, 10.0, 20.0, 20.0],
        [0.0, 0.0, f64::INFINITY, 20.0],
        [0.0, 0.0, 1e12, 20.0],
    ] {
        for r in [cliff_crop(&img, bbox), spin_crop(&img, bbox)] {
            let e = r.unwrap_err();
            assert!(matches!(e, ImageError::DegenerateBox { .. }), "{bbox:?}: {e}");
            assert!(e.to_string().starts_with("degenerate box"), "{e}");
        }
    }
    // A positive but tiny box whose SPIN window truncates to zero pixels.
    let e = spin_crop(&img, [10.1, 10.1, 10.2, 10.2]).unwrap_err();
    assert!(matches!(e, ImageError::DegenerateBox { .. }), "{e}");
    let e = SpinCrop { center: [1.0, 1.0], scale: f64::NAN }.window().unwrap_err();
    assert!(matches!(e, ImageError::DegenerateCrop { .. }), "{e}");
}

#[test]
fn unreadable_images_name_the_file() {
    let dir = std::env::temp_dir().join(format!("grouprec-crops-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    let missing = dir.join("missing.png");
    let e = read_rgb(&missing).unwrap_err();
    assert!(matches!(e, ImageError::Io { .. }), "{e}");
    assert!(e.to_string().contains("missing.png"), "{e}");

    let bytes = std::fs::read(fixture("crop_source.png")).unwrap();
    let truncated = dir.join("truncated.png");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_rgb(&truncated).unwrap_err();
    assert!(matches!(e, ImageError::Decode { .. }), "{e}");
    assert!(e.to_string().contains("truncated.png"), "{e}");

    let garbage = dir.join("garbage.png");
    std::fs::write(&garbage, b"not an image at all").unwrap();
    let e = read_rgb(&garbage).unwrap_err();
    assert!(e.to_string().contains("garbage.png"), "{e}");

    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn batch_tensor_has_the_crop_layout_on_each_cpu_backend() {
    let img = RgbImage::from_fn(40, 30, |x, y| Rgb([x as u8, y as u8, 7]));
    let crops = [
        cliff_crop(&img, [2.0, 3.0, 20.0, 25.0]).unwrap(),
        cliff_crop(&img, [-5.0, 0.0, 30.0, 40.0]).unwrap(),
    ];
    for (name, device) in devices() {
        let t = crops_to_tensor(&crops, &device).unwrap();
        assert_eq!(t.dims(), [2, 3, 256, 192], "{name}");
        let v: Vec<f32> = t.into_data().iter::<f32>().collect();
        let expected: Vec<f32> = crops.iter().flat_map(|c| c.data.iter().copied()).collect();
        assert_eq!(v, expected, "{name}");
        assert!(crops_to_tensor(&[], &device).is_err());
        let mixed = [crops[0].clone(), spin_crop(&img, [2.0, 3.0, 20.0, 25.0]).unwrap()];
        assert!(matches!(crops_to_tensor(&mixed, &device), Err(ImageError::Batch(_))));
    }
}
