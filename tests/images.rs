//! The one image reader against OpenCV: every file of `images/` decodes to exactly the pixels
//! `cv2.imread` gives (`image_decode_golden.safetensors`), the eight EXIF orientations are
//! applied as OpenCV's `ExifTransform` (files generated here), and broken files give a clear
//! error naming them.

use std::io::Cursor;
use std::path::Path;

use grouprec_image::Error as ImageError;
use grouprec_image::crops::{Rgb, RgbImage};
use grouprec_image::decode::{Orientation, ReadOptions, decode_rgb, read_rgb_with};
use grouprec_image::read_rgb;
use grouprec_parity::{Golden, IMAGE_TOLERANCE};
use grouprec_tests::{devices, fixture};
use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::PngEncoder;
use image::codecs::webp::WebPEncoder;
use image::{ExtendedColorType, ImageEncoder};

/// `(file name, height, width, RGB bytes)` of every golden key.
fn golden_images() -> Vec<(String, [usize; 3], Vec<u8>)> {
    let g = Golden::open(&fixture("images/image_decode_golden.safetensors")).unwrap();
    let out: Vec<_> = g
        .keys()
        .filter_map(|k| k.strip_prefix("decoded.").map(|f| (k, f)))
        .map(|(k, f)| {
            let t = g.get(k).unwrap();
            let shape: [usize; 3] = t.shape.clone().try_into().unwrap();
            (f.to_owned(), shape, t.data.iter().map(|&v| v as u8).collect())
        })
        .collect();
    assert_eq!(out.len(), 10, "the golden has ten files");
    out
}

#[test]
fn every_golden_file_decodes_to_opencvs_exact_pixels() {
    for (file, [h, w, c], want) in golden_images() {
        let img = read_rgb(&fixture(&format!("images/{file}"))).unwrap();
        assert_eq!([img.height() as usize, img.width() as usize, 3], [h, w, c], "{file}");
        let got = img.as_raw();
        let max = got.iter().zip(&want).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
        let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
        assert_eq!(max, 0, "{file}: {differ} values differ from OpenCV, max by {max}");
    }
}

#[test]
fn ignoring_the_tag_keeps_the_stored_pixels() {
    // exif_rot6.jpg is rgb.jpg with an APP1 orientation-6 segment: OpenCV turns it to 300×400.
    let golden = golden_images();
    let plain = golden.iter().find(|g| g.0 == "rgb.jpg").unwrap();
    let stored = read_rgb_with(
        &fixture("images/exif_rot6.jpg"),
        &ReadOptions { orientation: Orientation::Ignore, ..Default::default() },
    )
    .unwrap();
    assert_eq!((stored.height(), stored.width()), (300, 400));
    assert_eq!(stored.as_raw(), &plain.2);
    let turned = read_rgb(&fixture("images/exif_rot6.jpg")).unwrap();
    assert_eq!((turned.height(), turned.width()), (400, 300));
    assert_eq!(turned, opencv_exif_transform(&stored, 6));
}

#[test]
fn image_decode_golden_in_parity_one_row_per_file_from_any_folder_laid_out_so() {
    // The fixture folder itself, and a copy one level below a parity directory.
    let (_, device) = &devices()[0];
    let direct = grouprec_parity::run(&fixture("images"), device).unwrap();
    let dir = grouprec_tests::scratch("images", "parity");
    let sub = dir.join("pictures");
    std::fs::create_dir_all(&sub).unwrap();
    for entry in std::fs::read_dir(fixture("images")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, sub.join(path.file_name().unwrap())).unwrap();
    }
    let nested = grouprec_parity::run(&dir, device).unwrap();
    println!("{nested}");
    for report in [&direct, &nested] {
        assert_eq!(report.rows.len(), 10, "{report}");
        assert!(report.all_pass(), "{report}");
        for r in &report.rows {
            assert_eq!((r.golden.as_str(), r.tolerance), ("image_decode_golden", IMAGE_TOLERANCE));
            assert!(r.key.starts_with("decoded."), "{}", r.key);
        }
    }
    assert_eq!(IMAGE_TOLERANCE, 0.0);
    // A file that turns unreadable is a failing row, not the end of the run.
    std::fs::write(sub.join("plain.bmp"), b"BM broken").unwrap();
    let broken = grouprec_parity::run(&dir, device).unwrap();
    let failures = broken.failures();
    assert_eq!(failures.len(), 1, "{broken}");
    assert_eq!(failures[0].key, "decoded.plain.bmp");
    assert!(broken.to_string().contains("FAIL"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// OpenCV's `ExifTransform` (imgcodecs/loadsave.cpp), written with its own primitives.
fn opencv_exif_transform(img: &RgbImage, orientation: u16) -> RgbImage {
    let transpose =
        |m: &RgbImage| RgbImage::from_fn(m.height(), m.width(), |x, y| *m.get_pixel(y, x));
    // flip(img, img, code): 1 = around the y axis (left-right), 0 = top-bottom, -1 = both.
    let flip = |m: &RgbImage, code: i32| {
        let (w, h) = m.dimensions();
        RgbImage::from_fn(w, h, |x, y| {
            let sx = if code != 0 { w - 1 - x } else { x };
            let sy = if code <= 0 { h - 1 - y } else { y };
            *m.get_pixel(sx, sy)
        })
    };
    match orientation {
        2 => flip(img, 1),
        3 => flip(img, -1),
        4 => flip(img, 0),
        5 => transpose(img),
        6 => flip(&transpose(img), 1),
        7 => flip(&transpose(img), -1),
        8 => flip(&transpose(img), 0),
        _ => img.clone(),
    }
}

/// A minimal EXIF (TIFF) block: IFD0 with the orientation tag only, in either byte order.
fn exif_orientation(value: u16, little_endian: bool) -> Vec<u8> {
    let u16b = |v: u16| if little_endian { v.to_le_bytes() } else { v.to_be_bytes() };
    let u32b = |v: u32| if little_endian { v.to_le_bytes() } else { v.to_be_bytes() };
    let mut out = Vec::new();
    out.extend_from_slice(if little_endian { b"II" } else { b"MM" });
    out.extend_from_slice(&u16b(42));
    out.extend_from_slice(&u32b(8)); // IFD0 offset
    out.extend_from_slice(&u16b(1)); // one entry
    out.extend_from_slice(&u16b(0x0112)); // Orientation
    out.extend_from_slice(&u16b(3)); // SHORT
    out.extend_from_slice(&u32b(1)); // count
    out.extend_from_slice(&u16b(value));
    out.extend_from_slice(&[0, 0]); // value padding
    out.extend_from_slice(&u32b(0)); // no next IFD
    out
}

/// A non-square picture in which every pixel differs (any wrong transform shows).
fn pattern() -> RgbImage {
    RgbImage::from_fn(37, 23, |x, y| {
        Rgb([(x * 6) as u8, (y * 11) as u8, ((x * 7 + y * 3) % 256) as u8])
    })
}

fn encode(format: &str, img: &RgbImage, exif: Option<Vec<u8>>) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    let (w, h) = img.dimensions();
    let (raw, color) = (img.as_raw(), ExtendedColorType::Rgb8);
    match format {
        "jpeg" => {
            let mut e = JpegEncoder::new_with_quality(&mut out, 90);
            if let Some(x) = exif {
                e.set_exif_metadata(x).unwrap();
            }
            e.write_image(raw, w, h, color).unwrap();
        }
        "png" => {
            let mut e = PngEncoder::new(&mut out);
            if let Some(x) = exif {
                e.set_exif_metadata(x).unwrap();
            }
            e.write_image(raw, w, h, color).unwrap();
        }
        "webp" => {
            let mut e = WebPEncoder::new_lossless(&mut out);
            if let Some(x) = exif {
                e.set_exif_metadata(x).unwrap();
            }
            e.write_image(raw, w, h, color).unwrap();
        }
        other => panic!("{other}"),
    }
    out.into_inner()
}

#[test]
fn all_eight_exif_orientations_are_applied_as_opencv_does() {
    let src = pattern();
    let apply = ReadOptions::default();
    let ignore = ReadOptions { orientation: Orientation::Ignore, ..Default::default() };
    for format in ["jpeg", "png", "webp"] {
        // The stored pixels (lossless formats: the source itself).
        let stored = decode_rgb(&encode(format, &src, None), &apply).unwrap();
        if format != "jpeg" {
            assert_eq!(stored, src, "{format}");
        }
        for value in 1..=8u16 {
            for little_endian in [false, true] {
                let bytes = encode(format, &src, Some(exif_orientation(value, little_endian)));
                let turned = decode_rgb(&bytes, &apply).unwrap();
                let want = opencv_exif_transform(&stored, value);
                assert_eq!(turned.dimensions(), want.dimensions(), "{format} orientation {value}");
                assert!(turned == want, "{format} orientation {value} (LE {little_endian})");
                assert_eq!(
                    decode_rgb(&bytes, &ignore).unwrap(),
                    stored,
                    "{format} {value} ignored"
                );
            }
        }
        // Values outside 1..=8 are no transform, as in OpenCV.
        for value in [0u16, 9, 255] {
            let bytes = encode(format, &src, Some(exif_orientation(value, false)));
            assert_eq!(decode_rgb(&bytes, &apply).unwrap(), stored, "{format} orientation {value}");
        }
    }
}

fn decode_error(path: &Path) -> String {
    let e = read_rgb(path).unwrap_err();
    assert!(matches!(e, ImageError::Decode { .. }), "{}: {e}", path.display());
    let msg = e.to_string();
    let name = path.file_name().unwrap().to_string_lossy();
    assert!(msg.contains(name.as_ref()), "{msg}");
    msg
}

#[test]
fn truncated_and_non_image_files_give_a_decode_error_naming_them() {
    let dir = grouprec_tests::scratch("images", "broken");
    for file in [
        "rgb.jpg",
        "progressive.jpg",
        "cmyk.jpg",
        "lossless.webp",
        "plain.bmp",
        "plain.tiff",
        "gray16.png",
    ] {
        let bytes = std::fs::read(fixture(&format!("images/{file}"))).unwrap();
        for (what, cut) in [("half", bytes.len() / 2), ("header", 40)] {
            let path = dir.join(format!("{what}-{file}"));
            std::fs::write(&path, &bytes[..cut]).unwrap();
            decode_error(&path);
        }
    }
    // A JPEG whose scan data stops short: OpenCV would warn and return grey rows; refused here.
    let bytes = std::fs::read(fixture("images/rgb.jpg")).unwrap();
    let path = dir.join("no-eoi.jpg");
    std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
    let msg = decode_error(&path);
    assert!(msg.contains("truncated"), "{msg}");
    // The complete file still reads; trailing bytes after EOI are ignored as by libjpeg.
    let path = dir.join("trailing.jpg");
    std::fs::write(&path, [bytes.as_slice(), b"trailer data"].concat()).unwrap();
    assert_eq!(read_rgb(&path).unwrap(), read_rgb(&fixture("images/rgb.jpg")).unwrap());

    for (name, content) in [
        ("notes.jpg", b"plain text, not an image".as_slice()),
        ("empty.png", b"".as_slice()),
        ("fake.jpg", b"\xFF\xD8\xFF\xE0 not really a jpeg".as_slice()),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, content).unwrap();
        decode_error(&path);
    }
    let missing = dir.join("missing.webp");
    let e = read_rgb(&missing).unwrap_err();
    assert!(matches!(e, ImageError::Io { .. }) && e.to_string().contains("missing.webp"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
