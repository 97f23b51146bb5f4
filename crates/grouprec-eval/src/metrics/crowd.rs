//! GigaCrowd's crowd-level scores — PPDS, PA-PPDS with its scale score SS, and the redundancy
//! penalty RP — as the public third-party reproduction defines them.
//! **GigaCrowd's official evaluator is not public**: these are a local reproduction, and any
//! number from them is unofficial.

use grouprec_geometry::similarity_transform;

/// Torso centres of the matched people, same order on both sides, metres.
#[derive(Debug, Clone, Copy)]
pub struct PpdsInput<'a> {
    /// Ground-truth torso centres of the `M` matched people.
    pub gt_torso: &'a [[f64; 3]],
    /// Predicted torso centres, matched to `gt_torso` by index.
    pub pred_torso: &'a [[f64; 3]],
    /// `G`, every ground-truth person of the frame (matched or not).
    pub num_gt: usize,
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
}

fn ppds_of(gt: &[[f64; 3]], pred: &[[f64; 3]], num_gt: usize) -> f64 {
    assert_eq!(gt.len(), pred.len(), "ppds: matched sides differ in length");
    let m = gt.len();
    if m < 2 {
        return 0.0;
    }
    let (mut sum, mut count) = (0.0, 0usize);
    for i in 0..m {
        for j in i + 1..m {
            let d_gt = dist(&gt[i], &gt[j]);
            if d_gt > f64::EPSILON {
                let d_pred = dist(&pred[i], &pred[j]);
                sum += (1.0 - (d_pred - d_gt).abs() / d_gt).max(0.0);
                count += 1;
            }
        }
    }
    if count == 0 {
        return 0.0;
    }
    let r = m as f64 / num_gt.max(1) as f64;
    r * sum / count as f64
}

/// PPDS (pairwise person-distance similarity) in [0, 1]: over matched pairs `i < j` whose
/// ground-truth torso distance `d_gt` exceeds ε, `max(0, 1 − |d_pred − d_gt| / d_gt)`, averaged
/// and multiplied by the match rate `M / max(G, 1)`. Fewer than two matches, or no valid pair,
/// gives 0. A non-finite prediction gives NaN — reject or report it first.
///
/// # Panics
/// If the matched sides differ in length.
pub fn ppds(input: &PpdsInput<'_>) -> f64 {
    ppds_of(input.gt_torso, input.pred_torso, input.num_gt)
}

/// PA-PPDS and the scale score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaPpds {
    /// PPDS after the similarity alignment, in [0, 1].
    pub pa_ppds: f64,
    /// The fitted scale `a`.
    pub scale: f64,
    /// SS = `a` if `a ≤ 1`, else `1 / (a + 1e-9)` (not multiplied by the match rate).
    pub scale_score: f64,
}

/// How PA-PPDS fits the similarity's scale (the rotation is the same proper rotation either
/// way, and PPDS only sees pairwise distances, so PA-PPDS depends on the scale alone).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PaFit {
    /// The public reproduction's fit (trimesh `procrustes(…, scale=True)`): both centred sets
    /// are normalised by their RMS spread, so `a = ‖Q − Q̄‖ / ‖P − P̄‖` (the ratio of the two
    /// spreads). GigaCrowd's own evaluator is not public; this is the only executable
    /// definition.
    #[default]
    RmsRatio,
    /// The least-squares similarity (Umeyama, as SPIN's PA-MPJPE):
    /// `a = tr(RK) / ‖P − P̄‖²`, never larger than the RMS ratio.
    LeastSquares,
}

impl PaFit {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::RmsRatio => "rms_ratio",
            Self::LeastSquares => "least_squares",
        }
    }
}

/// PA-PPDS with the reproduction's RMS-ratio scale ([`PaFit::RmsRatio`]); see [`pa_ppds_fit`].
///
/// # Panics
/// If the matched sides differ in length.
pub fn pa_ppds(input: &PpdsInput<'_>) -> Option<PaPpds> {
    pa_ppds_fit(input, PaFit::RmsRatio)
}

/// PA-PPDS: one similarity Procrustes (no reflection) fitted on all matched torso points,
/// prediction → ground truth, with the scale of `fit`, then [`ppds`] on the moved prediction;
/// with the scale score SS. `None` with fewer than two matches (no scale is defined). A
/// degenerate prediction (all torsos at one point) has scale 0 under both fits.
///
/// # Panics
/// If the matched sides differ in length.
pub fn pa_ppds_fit(input: &PpdsInput<'_>, fit: PaFit) -> Option<PaPpds> {
    let (gt, pred) = (input.gt_torso, input.pred_torso);
    assert_eq!(gt.len(), pred.len(), "pa_ppds: sides differ in length");
    if gt.len() < 2 {
        return None;
    }
    let t = similarity_transform(pred, gt);
    let mean = |pts: &[[f64; 3]]| -> [f64; 3] {
        let n = pts.len() as f64;
        std::array::from_fn(|c| pts.iter().map(|p| p[c]).sum::<f64>() / n)
    };
    let (mu_p, mu_g) = (mean(pred), mean(gt));
    let spread = |pts: &[[f64; 3]], mu: [f64; 3]| -> f64 {
        pts.iter().map(|p| (0..3).map(|c| (p[c] - mu[c]).powi(2)).sum::<f64>()).sum()
    };
    let a = match fit {
        PaFit::LeastSquares => t.scale,
        PaFit::RmsRatio => {
            let sp = spread(pred, mu_p);
            if sp > 0.0 { (spread(gt, mu_g) / sp).sqrt() } else { 0.0 }
        }
    };
    // x ↦ a·R(x − P̄) + Q̄: the least-squares translation for rotation R and scale a.
    let r = &t.rotation;
    let moved: Vec<[f64; 3]> = pred
        .iter()
        .map(|p| {
            let d = [p[0] - mu_p[0], p[1] - mu_p[1], p[2] - mu_p[2]];
            std::array::from_fn(|i| {
                a * (r[(i, 0)] * d[0] + r[(i, 1)] * d[1] + r[(i, 2)] * d[2]) + mu_g[i]
            })
        })
        .collect();
    Some(PaPpds {
        pa_ppds: ppds_of(gt, &moved, input.num_gt),
        scale: a,
        scale_score: if a <= 1.0 { a } else { 1.0 / (a + 1e-9) },
    })
}

/// RP (redundancy penalty) = `clip(P / G − 1.02, 0, 1)` for `P` predicted and `G` ground-truth
/// people. Without ground truth, any prediction is redundant: `G = 0` gives 1 when `P > 0` and
/// 0 when `P = 0`.
pub fn redundancy_penalty(num_pred: usize, num_gt: usize) -> f64 {
    if num_gt == 0 {
        return if num_pred > 0 { 1.0 } else { 0.0 };
    }
    (num_pred as f64 / num_gt as f64 - 1.02).clamp(0.0, 1.0)
}

/// The public GigaCrowd reproduction's combined Score, every input a fraction:
/// `0.3·PA-PPDS + 0.2·SS + 0.1·PCOD + 0.4·OKS − 0.5·RP`.
pub fn gigacrowd_score(pa_ppds: f64, ss: f64, pcod: f64, oks: f64, rp: f64) -> f64 {
    0.3 * pa_ppds + 0.2 * ss + 0.1 * pcod + 0.4 * oks - 0.5 * rp
}
