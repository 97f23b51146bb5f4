//! PCOD, the percentage of correct ordinal depth relations between people, in the two forms the
//! references give: GroupRec's `utils/eval_utils.py::PCOD` and the public GigaCrowd
//! reproduction's.

/// GroupRec's "both equal" band: two depths closer than this are an equal relation, metres.
pub const PCOD_EQUAL_BAND_M: f64 = 0.3;

/// Root (or torso) depths of already matched people, same order on both sides, metres.
#[derive(Debug, Clone, Copy)]
pub struct PcodInput<'a> {
    /// Ground-truth depths.
    pub gt_depths: &'a [f64],
    /// Predicted depths.
    pub pred_depths: &'a [f64],
}

/// The pair counts of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pcod {
    /// Pairs judged correct.
    pub correct: usize,
    /// Pairs `i < j` judged (non-finite ones are left out, see [`Self::non_finite`]).
    pub pairs: usize,
    /// Pairs left out because a depth was not finite.
    pub non_finite: usize,
}

impl Pcod {
    /// `correct / pairs` in [0, 1]; `None` without a judged pair.
    pub fn fraction(&self) -> Option<f64> {
        (self.pairs > 0).then(|| self.correct as f64 / self.pairs as f64)
    }

    /// [`Self::fraction`] in percent.
    pub fn percent(&self) -> Option<f64> {
        self.fraction().map(|f| f * 100.0)
    }
}

fn count_pairs(input: &PcodInput<'_>, correct: impl Fn(f64, f64) -> bool) -> Option<Pcod> {
    let PcodInput { gt_depths: gt, pred_depths: pred } = *input;
    assert_eq!(gt.len(), pred.len(), "pcod: depths differ in people");
    if gt.len() < 2 {
        return None;
    }
    let mut out = Pcod { correct: 0, pairs: 0, non_finite: 0 };
    for i in 0..gt.len() {
        for j in i + 1..gt.len() {
            let (dg, dp) = (gt[j] - gt[i], pred[j] - pred[i]);
            if !(dg.is_finite() && dp.is_finite()) {
                out.non_finite += 1;
                continue;
            }
            out.pairs += 1;
            out.correct += usize::from(correct(dg, dp));
        }
    }
    Some(out)
}

/// The PCOD of GroupRec's `utils/eval_utils.py::PCOD` (SMAP's definition): for every pair
/// `i < j`, correct when `Δz_gt · Δz_pred > 0`, or else when both `|Δz| < 0.3 m`.
///
/// Fewer than two people is `None` (the official code divides by zero): such a frame has no
/// relation. What the frame then scores is the runner's choice ([`crate::FewMatches`]: 0 by
/// default, not counted under `exclude`).
///
/// # Panics
/// If the two sides differ in length.
pub fn pcod_official(input: &PcodInput<'_>) -> Option<Pcod> {
    count_pairs(input, |dg, dp| {
        dg * dp > 0.0 || (dg.abs() < PCOD_EQUAL_BAND_M && dp.abs() < PCOD_EQUAL_BAND_M)
    })
}

/// The GigaCrowd-style PCOD (the public GigaCrowd reproduction; unofficial): over the matched
/// pairs, correct when `sign(Δz_pred) = sign(Δz_gt)` with both non-zero (ties count
/// wrong), and the frame value is `fraction × M / max(G, 1)` with `M` matched people and `G`
/// ground-truth people — returned as that product in [0, 1].
///
/// Fewer than two matched people is `None` (no relation); the runner scores such a frame as
/// [`crate::FewMatches`] says (0 by default).
///
/// # Panics
/// If the two sides differ in length.
pub fn pcod_gigacrowd(input: &PcodInput<'_>, num_gt: usize) -> Option<f64> {
    let pcod = count_pairs(input, |dg, dp| dg != 0.0 && dp != 0.0 && (dg > 0.0) == (dp > 0.0))?;
    let r = input.gt_depths.len() as f64 / num_gt.max(1) as f64;
    pcod.fraction().map(|f| f * r)
}
