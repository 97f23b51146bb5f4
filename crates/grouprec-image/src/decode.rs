//! The project's one image reader: what `cv2.imread(path)` (the official code's reader,
//! `IMREAD_COLOR`) returns, as RGB8.
//!
//! - **JPEG** is decoded by libjpeg-turbo's decoder (the `mozjpeg` crate builds it from C with
//!   the C compiler alone), the library OpenCV links, with OpenCV's settings: integer-slow IDCT,
//!   fancy upsampling, libjpeg's YCbCr → RGB and gray → RGB conversion. A CMYK / YCCK file is
//!   read as CMYK and converted with OpenCV's `icvCvt_CMYK2BGR_8u_C4C3R`
//!   (`c' = k − (255 − c)·k >> 8`, Adobe-inverted values). On the reference images every pixel
//!   equals OpenCV 5.1's. One deliberate difference: a file that ends before its EOI marker
//!   (truncated) is an error, where OpenCV warns "Premature end of JPEG file" and returns the
//!   missing rows grey.
//! - **PNG, WebP, BMP, TIFF, PNM** go through the `image` crate; their pixels are lossless, so
//!   they equal OpenCV's once converted as OpenCV does: alpha is dropped (not composited),
//!   grey is repeated into three channels, 16-bit samples are scaled by `v >> 8` (libpng's
//!   `png_set_strip_16`, which OpenCV uses), float samples are clamped to `[0, 1]` · 255.
//! - **Orientation.** As OpenCV's `ExifTransform`: the EXIF orientation tag of a JPEG (APP1), of
//!   a PNG (`eXIf`), of a WebP (`EXIF`) or a TIFF's orientation tag is applied after decoding —
//!   2 flips left-right, 3 rotates 180°, 4 flips top-bottom, 5 transposes, 6 turns 90°
//!   clockwise (transpose + flip left-right), 7 transposes across the other diagonal, 8 turns
//!   90° counter-clockwise (transpose + flip top-bottom); a missing or invalid value is 1
//!   (none). [`Orientation::Ignore`] keeps the stored pixels (`IMREAD_IGNORE_ORIENTATION`).
//! - **Limits.** The decoded buffer may not exceed [`ReadOptions::max_alloc`] (default
//!   [`DECODE_MAX_ALLOC`], 4 GiB: the gigapixel Panda images fit, a hostile header cannot
//!   allocate without bound; the `image_max_bytes` dataset key sets it).
//!
//! Errors name the file: [`Error::Io`] when it cannot be read, [`Error::Decode`] when
//! its bytes are not a readable image (unknown format, truncated or corrupt data, over the
//! limit).

use std::cell::Cell;
use std::io::{BufRead, Cursor, Read};
use std::path::Path;
use std::rc::Rc;

use image::error::{DecodingError, ImageFormatHint, LimitError, LimitErrorKind};
use image::metadata::Orientation as ExifOrientation;
use image::{DynamicImage, ImageDecoder, ImageError, ImageFormat, ImageReader, Limits, RgbImage};

use crate::Error;

/// Whether the reader applies the file's orientation tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Orientation {
    /// Rotate / flip as the tag says, as `cv2.imread` does (the default).
    #[default]
    Apply,
    /// Keep the pixels as stored (`cv2.IMREAD_IGNORE_ORIENTATION`): for annotations made on
    /// the stored pixels.
    Ignore,
}

impl Orientation {
    /// `Apply` for `true`, `Ignore` for `false` (the `exif_orientation` config key).
    pub fn from_flag(apply: bool) -> Self {
        if apply { Self::Apply } else { Self::Ignore }
    }
}

/// Options of [`read_rgb_with`]; the default is exactly `cv2.imread(path)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ReadOptions {
    /// Whether the EXIF / TIFF orientation tag is applied.
    pub orientation: Orientation,
    /// Most bytes the decoder may allocate for one image (the `image_max_bytes` config key);
    /// default [`DECODE_MAX_ALLOC`].
    pub max_alloc: u64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self { orientation: Orientation::default(), max_alloc: DECODE_MAX_ALLOC }
    }
}

/// Reads an image file into RGB8 as `cv2.imread(path)` does (module docs), with `options`.
///
/// [`read_rgb`] is this with the default options.
pub fn read_rgb_with(path: &Path, options: &ReadOptions) -> Result<RgbImage, Error> {
    let bytes =
        std::fs::read(path).map_err(|source| Error::Io { path: path.to_owned(), source })?;
    decode_rgb(&bytes, options).map_err(|source| Error::Decode { path: path.to_owned(), source })
}

/// Decodes an image file into RGB8 exactly as the official code's `cv2.imread(path)`: JPEG,
/// PNG, WebP, BMP, TIFF or PNM (format from the content), EXIF orientation applied, alpha
/// dropped, 16-bit scaled to 8 bits — the project's one image reader ([`read_rgb_with`] to
/// keep the stored orientation or set the memory limit).
///
/// Errors name the file: [`Error::Io`] when it cannot be opened, [`Error::Decode`] when its
/// data is not a readable image (including a truncated file).
pub fn read_rgb(path: &Path) -> Result<RgbImage, Error> {
    read_rgb_with(path, &ReadOptions::default())
}

/// The stored `(width, height)` of an image file, from its header alone (no pixels are
/// decoded): what a caller needs to plan memory before [`read_rgb_with`]. `None` when the
/// header cannot be read (the decoding then says why).
pub fn stored_dimensions(path: &Path) -> Option<(u32, u32)> {
    ImageReader::open(path).ok()?.with_guessed_format().ok()?.into_dimensions().ok()
}

/// Decoder memory limit of [`read_rgb`]: 4 GiB.
///
/// `image`'s default (512 MiB) refuses the gigapixel Panda images (about 26 000 × 15 000 RGB8 =
/// 1.2 GB for the output buffer alone, more while a decoder converts RGBA or 16-bit data), so it
/// is raised deliberately; a limit is still kept so that a corrupt or hostile header cannot make
/// the decoder allocate without bound.
pub const DECODE_MAX_ALLOC: u64 = 4 << 30;

/// Decodes an image held in memory (format from its content) as [`read_rgb_with`] does.
pub fn decode_rgb(bytes: &[u8], options: &ReadOptions) -> Result<RgbImage, ImageError> {
    let (img, orientation) = match image::guess_format(bytes) {
        Ok(ImageFormat::Jpeg) => decode_jpeg(bytes, options.max_alloc)?,
        _ => decode_other(bytes, options.max_alloc)?,
    };
    Ok(match options.orientation {
        Orientation::Apply => orient(img, orientation),
        Orientation::Ignore => img,
    })
}

/// Applies an orientation (a no-op for `NoTransforms`, no copy then).
fn orient(img: RgbImage, orientation: ExifOrientation) -> RgbImage {
    if orientation == ExifOrientation::NoTransforms {
        return img;
    }
    // `image`'s eight transforms are OpenCV's (checked in the tests against transpose / flip).
    let mut img = DynamicImage::ImageRgb8(img);
    img.apply_orientation(orientation);
    img.into_rgb8()
}

fn jpeg_error(message: impl Into<String>) -> ImageError {
    ImageError::Decoding(DecodingError::new(
        ImageFormatHint::Exact(ImageFormat::Jpeg),
        message.into(),
    ))
}

fn over_limit() -> ImageError {
    ImageError::Limits(LimitError::from_kind(LimitErrorKind::InsufficientMemory))
}

/// The refusal of an image whose decoded pixels would pass the decoder limit, with the numbers
/// and the knob (the default limit takes 1.43 gigapixels of RGB).
fn over_limit_of(format: ImageFormat, w: u64, h: u64, bytes: u64, limit: u64) -> ImageError {
    ImageError::Decoding(DecodingError::new(
        ImageFormatHint::Exact(format),
        format!(
            "{w} × {h} pixels need {bytes} bytes decoded, over the decoder limit of {limit} \
             bytes (raise it with --image-max-bytes or the dataset's image_max_bytes)"
        ),
    ))
}

/// The file's bytes for libjpeg, remembering whether it asked for more than there is (a
/// truncated file: libjpeg itself would only warn and fake an EOI marker).
struct JpegSource<'a> {
    data: &'a [u8],
    pos: usize,
    ran_out: Rc<Cell<bool>>,
}

impl Read for JpegSource<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.fill_buf()?.read(buf)?;
        self.consume(n);
        Ok(n)
    }
}

impl BufRead for JpegSource<'_> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        let rest = self.data.get(self.pos..).unwrap_or_default();
        if rest.is_empty() {
            self.ran_out.set(true);
        }
        Ok(rest)
    }

    fn consume(&mut self, amount: usize) {
        self.pos = (self.pos + amount).min(self.data.len());
    }
}

/// The orientation in an APP1 `Exif\0\0` segment (the first one that has the tag).
fn jpeg_orientation<R>(decoder: &mozjpeg::Decompress<R>) -> ExifOrientation {
    decoder
        .markers()
        .filter(|m| m.marker == mozjpeg::Marker::APP(1))
        .filter_map(|m| m.data.strip_prefix(b"Exif\0\0"))
        .find_map(ExifOrientation::from_exif_chunk)
        .unwrap_or(ExifOrientation::NoTransforms)
}

/// OpenCV's `icvCvt_CMYK2BGR_8u_C4C3R` (RGB order), in place: `4·n` CMYK bytes become the
/// first `3·n`.
fn cmyk_to_rgb(mut px: Vec<u8>) -> Vec<u8> {
    let n = px.len() / 4;
    for i in 0..n {
        let (c, m, y, k) = (px[4 * i], px[4 * i + 1], px[4 * i + 2], u32::from(px[4 * i + 3]));
        let f = |v: u8| (k - (((255 - u32::from(v)) * k) >> 8)) as u8;
        px[3 * i] = f(c);
        px[3 * i + 1] = f(m);
        px[3 * i + 2] = f(y);
    }
    px.truncate(3 * n);
    px
}

/// JPEG through libjpeg-turbo's decoder, with the EXIF orientation.
fn decode_jpeg(bytes: &[u8], max_alloc: u64) -> Result<(RgbImage, ExifOrientation), ImageError> {
    use mozjpeg::ColorSpace;
    let ran_out = Rc::new(Cell::new(false));
    let source = JpegSource { data: bytes, pos: 0, ran_out: Rc::clone(&ran_out) };
    // libjpeg reports fatal errors by unwinding out of the C code (the `mozjpeg` crate's error
    // manager, its C built with unwind tables); they are caught here and become errors.
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
        let decoder = mozjpeg::decompress::DecompressBuilder::new()
            .with_markers(&[mozjpeg::Marker::APP(1)])
            .from_reader(source)
            .map_err(|e| jpeg_error(e.to_string()))?;
        let orientation = jpeg_orientation(&decoder);
        let cmyk = matches!(decoder.color_space(), ColorSpace::JCS_CMYK | ColorSpace::JCS_YCCK);
        let (w, h) = decoder.size();
        let channels = if cmyk { 4u64 } else { 3 };
        let need = (w as u64) * (h as u64) * channels;
        if need > max_alloc {
            return Err(over_limit_of(ImageFormat::Jpeg, w as u64, h as u64, need, max_alloc));
        }
        let out = if cmyk { ColorSpace::JCS_CMYK } else { ColorSpace::JCS_RGB };
        let mut started = decoder.to_colorspace(out).map_err(|e| jpeg_error(e.to_string()))?;
        let px: Vec<u8> = started.read_scanlines().map_err(|e| jpeg_error(e.to_string()))?;
        started.finish().map_err(|e| jpeg_error(e.to_string()))?;
        Ok((w, h, if cmyk { cmyk_to_rgb(px) } else { px }, orientation))
    }));
    let (w, h, px, orientation) = match decoded {
        Ok(result) => result?,
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "libjpeg failed".to_owned());
            return Err(jpeg_error(message));
        }
    };
    if ran_out.get() {
        return Err(jpeg_error("the file ends before its EOI marker (truncated)"));
    }
    let (w, h) =
        (u32::try_from(w).map_err(|_| over_limit())?, u32::try_from(h).map_err(|_| over_limit())?);
    let img = RgbImage::from_raw(w, h, px)
        .ok_or_else(|| jpeg_error("libjpeg returned fewer pixels than the header declares"))?;
    Ok((img, orientation))
}

/// Most decoded bytes one byte of a PNG file can yield: deflate expands at most 1032:1, and
/// the widest sample conversion (1-bit palette to RGBA8) multiplies by 32. A header declaring
/// more than this times the file's size cannot be backed by its data, so it is refused before
/// the decoder allocates its output.
const PNG_MAX_EXPANSION: u64 = 1032 * 32;

/// Every other format through the `image` crate, with the orientation its decoder reports.
fn decode_other(bytes: &[u8], max_alloc: u64) -> Result<(RgbImage, ExifOrientation), ImageError> {
    let mut reader =
        ImageReader::new(Cursor::new(bytes)).with_guessed_format().map_err(ImageError::IoError)?;
    let mut limits = Limits::default();
    limits.max_alloc = Some(max_alloc);
    reader.limits(limits.clone());
    let reader_format = reader.format();
    let png = reader_format == Some(ImageFormat::Png);
    let mut decoder = reader.into_decoder()?;
    let orientation = decoder.orientation()?;
    if png && decoder.total_bytes() > (bytes.len() as u64).saturating_mul(PNG_MAX_EXPANSION) {
        return Err(ImageError::Decoding(DecodingError::new(
            ImageFormatHint::Exact(ImageFormat::Png),
            format!(
                "the header declares {} × {} pixels ({} bytes decoded), more than {} bytes of \
                 PNG data can hold (truncated or corrupt)",
                decoder.dimensions().0,
                decoder.dimensions().1,
                decoder.total_bytes(),
                bytes.len()
            ),
        )));
    }
    if decoder.total_bytes() > max_alloc {
        let (w, h) = decoder.dimensions();
        let format = reader_format.unwrap_or(ImageFormat::Png);
        return Err(over_limit_of(format, w.into(), h.into(), decoder.total_bytes(), max_alloc));
    }
    limits.reserve(decoder.total_bytes())?;
    decoder.set_limits(limits)?;
    Ok((to_rgb8(DynamicImage::from_decoder(decoder)?)?, orientation))
}

/// OpenCV's conversion to 3 channels × 8 bits: alpha dropped, grey repeated, 16-bit `>> 8`.
fn to_rgb8(img: DynamicImage) -> Result<RgbImage, ImageError> {
    fn build<P: image::Pixel>(
        img: &image::ImageBuffer<P, Vec<P::Subpixel>>,
        rgb: impl Fn(&[P::Subpixel]) -> [u8; 3],
    ) -> Result<RgbImage, ImageError> {
        let (w, h) = img.dimensions();
        let n = usize::from(P::CHANNEL_COUNT);
        let data = img.as_raw().chunks_exact(n).flat_map(rgb).collect();
        RgbImage::from_raw(w, h, data).ok_or_else(|| {
            ImageError::Decoding(DecodingError::new(
                ImageFormatHint::Unknown,
                "decoded buffer shorter than its dimensions",
            ))
        })
    }
    let hi = |v: u16| (v >> 8) as u8;
    match img {
        DynamicImage::ImageRgb8(img) => Ok(img),
        DynamicImage::ImageRgba8(img) => build(&img, |p| [p[0], p[1], p[2]]),
        DynamicImage::ImageLuma8(img) => build(&img, |p| [p[0]; 3]),
        DynamicImage::ImageLumaA8(img) => build(&img, |p| [p[0]; 3]),
        DynamicImage::ImageRgb16(img) => build(&img, |p| [hi(p[0]), hi(p[1]), hi(p[2])]),
        DynamicImage::ImageRgba16(img) => build(&img, |p| [hi(p[0]), hi(p[1]), hi(p[2])]),
        DynamicImage::ImageLuma16(img) => build(&img, |p| [hi(p[0]); 3]),
        DynamicImage::ImageLumaA16(img) => build(&img, |p| [hi(p[0]); 3]),
        other => Ok(other.to_rgb8()),
    }
}

#[cfg(test)]
mod tests;
