//! The loss-curve PNG written after every epoch: weighted loss terms per epoch (log scale) on
//! the left, validation MPJPE / PA-MPJPE on the right. Drawn with plotters into a buffer with
//! the bundled DejaVu Sans Mono (so no system font is needed) and encoded by `image`.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::TrainError;
use crate::checkpoint::EpochSummary;

/// DejaVu Sans Mono (Bitstream Vera licence, see `assets/DejaVuSansMono-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");
pub(crate) const FAMILY: &str = "grouprec-mono";

pub(crate) fn register_font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
            .map_err(|_| "the bundled font does not parse".to_owned())
    })
    .clone()
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 23, 23),
];

/// Renders the curves of `history` as an RGB8 buffer of `width × height`.
pub fn render(history: &[EpochSummary], width: u32, height: u32) -> Result<Vec<u8>, String> {
    register_font()?;
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    draw(&mut buf, history, width, height).map_err(|e| e.to_string())?;
    Ok(buf)
}

fn draw<'a>(
    buf: &'a mut [u8],
    history: &[EpochSummary],
    width: u32,
    height: u32,
) -> Result<(), Box<dyn std::error::Error + 'a>> {
    let root = BitMapBackend::with_buffer(buf, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(width * 3 / 5);
    let font = |size: u32| (FAMILY, size).into_font();
    let epochs = history.len().max(1) as f64;

    // Loss terms (weighted, as they enter the total), log scale.
    let names: Vec<String> = history
        .first()
        .map(|e| e.losses.iter().map(|(k, _)| k.clone()).collect())
        .unwrap_or_default();
    let positive =
        history.iter().flat_map(|e| e.losses.iter().map(|(_, v)| *v)).filter(|v| *v > 0.0);
    let (lo, hi) = positive.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (lo, hi) = if lo.is_finite() && hi > 0.0 { (lo / 2.0, hi * 2.0) } else { (1e-3, 1.0) };
    let mut chart = ChartBuilder::on(&left)
        .caption("training loss per epoch (weighted terms)", font(16))
        .margin(12)
        .x_label_area_size(32)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..epochs + 1.0, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .label_style(font(12))
        .axis_desc_style(font(13))
        .draw()?;
    for (i, name) in names.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = history
            .iter()
            .filter_map(|e| {
                let v = e.losses.iter().find(|(k, _)| k == name)?.1;
                (v > 0.0).then_some((e.epoch as f64 + 1.0, v))
            })
            .collect();
        let width = if name == "total" { 3 } else { 2 };
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(width)))?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .label_font(font(12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;

    // Validation metrics.
    let series = [
        (
            "val MPJPE",
            history
                .iter()
                .filter_map(|e| Some((e.epoch as f64 + 1.0, e.val?.mpjpe?)))
                .collect::<Vec<_>>(),
        ),
        (
            "val PA-MPJPE",
            history.iter().filter_map(|e| Some((e.epoch as f64 + 1.0, e.val?.pa_mpjpe?))).collect(),
        ),
    ];
    let top = series.iter().flat_map(|(_, s)| s.iter().map(|p| p.1)).fold(0.0f64, f64::max);
    let mut chart = ChartBuilder::on(&right)
        .caption("validation (mm)", font(16))
        .margin(12)
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..epochs + 1.0, 0.0..(top * 1.1).max(1.0))?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .label_style(font(12))
        .axis_desc_style(font(13))
        .draw()?;
    for (i, (name, pts)) in series.into_iter().enumerate() {
        let color = PALETTE[i];
        chart.draw_series(LineSeries::new(pts, color.stroke_width(2)))?.label(name).legend(
            move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)),
        );
    }
    chart
        .configure_series_labels()
        .label_font(font(12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// Renders and writes `path` as PNG, atomically.
pub fn write_png(path: &Path, history: &[EpochSummary]) -> Result<(), TrainError> {
    let (w, h) = (1280, 560);
    let bad = |message: String| TrainError::Checkpoint { path: path.to_owned(), message };
    let buf = render(history, w, h).map_err(bad)?;
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| bad("plot buffer of the wrong size".into()))?;
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png).map_err(|e| bad(e.to_string()))?;
    grouprec_io::write_atomic(path, png.get_ref()).map_err(|e| bad(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::step::EvalSummary;

    #[test]
    fn plot_has_curves_and_text() {
        let history: Vec<EpochSummary> = (0..5)
            .map(|e| EpochSummary {
                epoch: e,
                steps: 10,
                losses: vec![
                    ("pose".into(), 10.0 / (e + 1) as f64),
                    ("total".into(), 30.0 / (e + 1) as f64),
                ],
                lr: 1e-4,
                val: Some(EvalSummary {
                    mpjpe: Some(200.0 - 20.0 * e as f64),
                    pa_mpjpe: Some(100.0 - 10.0 * e as f64),
                    ..Default::default()
                }),
                seconds: 1.0,
                step_seconds: Default::default(),
            })
            .collect();
        let (w, h) = (640, 320);
        let buf = render(&history, w, h).expect("render");
        assert_eq!(buf.len(), (w * h * 3) as usize);
        let coloured = buf
            .chunks(3)
            .filter(|p| p[0] != p[1] || p[1] != p[2]) // palette lines (not grey text/mesh)
            .count();
        let dark = buf.chunks(3).filter(|p| p[0] < 80 && p[1] < 80 && p[2] < 80).count();
        assert!(coloured > 500, "no curves drawn ({coloured} coloured pixels)");
        assert!(dark > 200, "no text or axes drawn ({dark} dark pixels)");
        let path = std::env::temp_dir().join(format!("grouprec-plot-{}.png", std::process::id()));
        write_png(&path, &history).expect("png");
        let back = image::open(&path).expect("decode");
        assert_eq!((back.width(), back.height()), (1280, 560));
        let _ = std::fs::remove_file(&path);
    }
}
