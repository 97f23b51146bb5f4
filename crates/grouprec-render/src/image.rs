//! A plain RGBA8 pixel buffer, so the crate needs no image library.

use crate::Error;

/// RGBA8 pixels, row-major, 4 bytes per pixel, straight (not premultiplied) alpha.
///
/// The length of the buffer is always `width * height * 4`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    width: u32,
    height: u32,
    rgba: Vec<u8>,
}

impl Image {
    /// A `width × height` image with every pixel set to `colour`.
    pub fn filled(width: u32, height: u32, colour: [u8; 4]) -> Self {
        let n = width as usize * height as usize;
        Self { width, height, rgba: colour.repeat(n) }
    }

    /// Wraps an RGBA8 buffer (e.g. `image::RgbaImage::into_raw`); errors when its length is not
    /// `width * height * 4`.
    pub fn from_rgba8(width: u32, height: u32, rgba: Vec<u8>) -> Result<Self, Error> {
        if rgba.len() != width as usize * height as usize * 4 {
            return Err(Error::BufferSize { width, height, len: rgba.len() });
        }
        Ok(Self { width, height, rgba })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The RGBA8 bytes, row-major.
    pub fn as_rgba8(&self) -> &[u8] {
        &self.rgba
    }

    /// The RGBA8 bytes, row-major (hand to `image::RgbaImage::from_raw`).
    pub fn into_rgba8(self) -> Vec<u8> {
        self.rgba
    }

    /// The pixel at column `x`, row `y`; `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        let i = self.offset(x, y)?;
        Some([self.rgba[i], self.rgba[i + 1], self.rgba[i + 2], self.rgba[i + 3]])
    }

    /// Sets the pixel at column `x`, row `y`; does nothing outside the image.
    pub fn set_pixel(&mut self, x: u32, y: u32, colour: [u8; 4]) {
        if let Some(i) = self.offset(x, y) {
            self.rgba[i..i + 4].copy_from_slice(&colour);
        }
    }

    fn offset(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height)
            .then(|| (y as usize * self.width as usize + x as usize) * 4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_rgba8_checks_the_length() {
        assert!(Image::from_rgba8(2, 3, vec![0; 24]).is_ok());
        assert_eq!(
            Image::from_rgba8(2, 3, vec![0; 23]),
            Err(Error::BufferSize { width: 2, height: 3, len: 23 })
        );
    }

    #[test]
    fn pixels_are_row_major_and_out_of_range_is_none() {
        let mut img = Image::filled(3, 2, [1, 2, 3, 4]);
        img.set_pixel(2, 1, [9, 8, 7, 6]);
        img.set_pixel(3, 0, [0; 4]); // outside: ignored
        assert_eq!(img.pixel(2, 1), Some([9, 8, 7, 6]));
        assert_eq!(img.pixel(0, 0), Some([1, 2, 3, 4]));
        assert_eq!(img.pixel(0, 2), None);
        assert_eq!(&img.as_rgba8()[20..24], &[9, 8, 7, 6]);
    }
}
