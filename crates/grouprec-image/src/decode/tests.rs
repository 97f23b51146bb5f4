use image::{ImageBuffer, Luma, LumaA, Rgba};

use super::*;

#[test]
fn cmyk_is_converted_with_opencvs_integer_formula() {
    // c' = k − ((255 − c)·k >> 8) per channel, RGB order, in place.
    let px = vec![0, 128, 255, 200, 10, 20, 30, 0, 255, 255, 255, 255];
    let f = |v: u32, k: u32| (k - (((255 - v) * k) >> 8)) as u8;
    let want = vec![f(0, 200), f(128, 200), f(255, 200), 0, 0, 0, 255, 255, 255];
    assert_eq!(cmyk_to_rgb(px), want);
    assert_eq!(want[..3], [1, 101, 200]);
}

#[test]
fn sixteen_bit_is_truncated_alpha_dropped_grey_repeated() {
    // 0x01FF: OpenCV (libpng strip_16) gives 1; a rounding conversion would give 2.
    let grey16: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(2, 1, vec![0x01FF, 0xFFFF]).expect("buffer");
    let rgb = to_rgb8(DynamicImage::ImageLuma16(grey16)).expect("convert");
    assert_eq!(rgb.as_raw(), &[1, 1, 1, 255, 255, 255]);

    let rgba16: ImageBuffer<Rgba<u16>, Vec<u16>> =
        ImageBuffer::from_raw(1, 1, vec![0x80FF, 0x00FF, 0x1234, 0]).expect("buffer");
    let rgb = to_rgb8(DynamicImage::ImageRgba16(rgba16)).expect("convert");
    assert_eq!(rgb.as_raw(), &[0x80, 0x00, 0x12]);

    // Alpha is dropped, not composited: a fully transparent pixel keeps its colour.
    let rgba: ImageBuffer<Rgba<u8>, Vec<u8>> =
        ImageBuffer::from_raw(1, 1, vec![10, 20, 30, 0]).expect("buffer");
    let rgb = to_rgb8(DynamicImage::ImageRgba8(rgba)).expect("convert");
    assert_eq!(rgb.as_raw(), &[10, 20, 30]);
    let la: ImageBuffer<LumaA<u8>, Vec<u8>> =
        ImageBuffer::from_raw(1, 1, vec![77, 3]).expect("buffer");
    let rgb = to_rgb8(DynamicImage::ImageLumaA8(la)).expect("convert");
    assert_eq!(rgb.as_raw(), &[77, 77, 77]);
}

#[test]
fn a_jpeg_source_notices_when_libjpeg_reads_past_the_end() {
    let flag = Rc::new(Cell::new(false));
    let mut src = JpegSource { data: b"abc", pos: 0, ran_out: Rc::clone(&flag) };
    assert_eq!(src.fill_buf().expect("fill"), b"abc");
    src.consume(3);
    assert!(!flag.get());
    assert!(src.fill_buf().expect("fill").is_empty());
    assert!(flag.get());
}

#[test]
fn options_default_to_opencv() {
    assert_eq!(ReadOptions::default().orientation, Orientation::Apply);
    assert_eq!(Orientation::from_flag(false), Orientation::Ignore);
    assert_eq!(Orientation::from_flag(true), Orientation::Apply);
}

/// A PNG of `width × height` RGB8 holding only its header chunk and an empty IDAT.
fn png_header_only(width: u32, height: u32) -> Vec<u8> {
    fn crc(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    for (kind, data) in [
        (
            &b"IHDR"[..],
            [&width.to_be_bytes()[..], &height.to_be_bytes(), &[8, 2, 0, 0, 0]].concat(),
        ),
        (b"IDAT", vec![0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]),
        (b"IEND", vec![]),
    ] {
        out.extend((data.len() as u32).to_be_bytes());
        let body = [kind, &data].concat();
        out.extend(&body);
        out.extend(crc(&body).to_be_bytes());
    }
    out
}

/// A 70-byte PNG declaring 60 000 × 60 000 pixels (10.8 GB decoded) is refused from its size
/// before the decoder allocates, however high the limit; one within reach of its data is only
/// refused by the limit (`image_max_bytes`).
#[test]
fn declared_sizes_are_checked_against_the_file_and_the_limit() {
    let bomb = png_header_only(60_000, 60_000);
    let options = ReadOptions { max_alloc: u64::MAX, ..Default::default() };
    let e = decode_rgb(&bomb, &options).expect_err("bomb").to_string();
    assert!(e.contains("60000 × 60000") && e.contains("more than"), "{e}");
    let small = png_header_only(64, 48);
    let limited = ReadOptions { max_alloc: 1000, ..Default::default() };
    let e = decode_rgb(&small, &limited).expect_err("limit").to_string();
    assert!(
        e.contains("64 × 48 pixels need 9216 bytes decoded, over the decoder limit of 1000 bytes")
            && e.contains("--image-max-bytes"),
        "{e}"
    );
    assert_eq!(ReadOptions::default().max_alloc, DECODE_MAX_ALLOC);
}

/// A JPEG over the limit is refused from its header with the numbers and the knob.
#[test]
fn a_jpeg_over_the_limit_is_refused_with_its_size() {
    let img = RgbImage::from_fn(32, 16, |x, y| image::Rgb([x as u8 * 8, y as u8 * 16, 90]));
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut jpeg).encode_image(&img).expect("encode");
    let limited = ReadOptions { max_alloc: 1000, ..Default::default() };
    let e = decode_rgb(&jpeg, &limited).expect_err("limit").to_string();
    assert!(
        e.contains("32 × 16 pixels need 1536 bytes decoded, over the decoder limit of 1000 bytes"),
        "{e}"
    );
    let fits = ReadOptions { max_alloc: 1536, ..Default::default() };
    assert_eq!(decode_rgb(&jpeg, &fits).expect("fits").dimensions(), (32, 16));
}
