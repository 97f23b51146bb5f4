//! Distinct colours for any number of people.

/// Hue step between consecutive people: the golden ratio's fractional part, which keeps every
/// prefix of the sequence spread round the colour wheel.
const GOLDEN: f64 = 0.618_033_988_749_894_9;
/// Hue of person 0 (a light blue, like the demo's default mesh colour).
const FIRST_HUE: f64 = 0.58;
const SATURATION: f64 = 0.6;
const VALUE: f64 = 0.95;

/// The sRGB colour of person `i`: hue advancing by the golden ratio from a light blue, fixed
/// saturation and value, so any number of people get distinct, equally bright colours.
pub fn palette(i: usize) -> [u8; 3] {
    let hue = (FIRST_HUE + i as f64 * GOLDEN).fract();
    hsv_to_rgb(hue, SATURATION, VALUE)
}

/// `h`, `s`, `v` in `0..=1`.
fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [u8; 3] {
    let sector = (h * 6.0).rem_euclid(6.0);
    let f = sector.fract();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match sector as u32 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b].map(|c| (c * 255.0).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsv_primaries() {
        assert_eq!(hsv_to_rgb(0.0, 1.0, 1.0), [255, 0, 0]);
        assert_eq!(hsv_to_rgb(1.0 / 3.0, 1.0, 1.0), [0, 255, 0]);
        assert_eq!(hsv_to_rgb(2.0 / 3.0, 1.0, 1.0), [0, 0, 255]);
        assert_eq!(hsv_to_rgb(0.5, 0.0, 0.5), [128, 128, 128]);
    }

    #[test]
    fn first_people_get_clearly_different_colours() {
        let colours: Vec<[u8; 3]> = (0..12).map(palette).collect();
        for (i, a) in colours.iter().enumerate() {
            for b in &colours[i + 1..] {
                let diff = (0..3).map(|k| a[k].abs_diff(b[k])).max().unwrap_or(0);
                assert!(diff >= 24, "{a:?} and {b:?} are too close");
            }
        }
    }

    #[test]
    fn palette_is_deterministic_and_starts_light_blue() {
        assert_eq!(palette(3), palette(3));
        let [r, g, b] = palette(0);
        assert!(b > g && g > r, "{:?}", palette(0));
    }
}
