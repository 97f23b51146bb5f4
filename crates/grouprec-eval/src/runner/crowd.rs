//! The GigaCrowd per-frame metrics: which people they score, the torso and depth they compare.

use super::*;

/// Whether the protocol asks for any GigaCrowd metric (their G is the people with keypoints,
/// [`scored_by_crowd_metrics`]).
pub(super) fn wants_crowd(protocol: &ProtocolConfig) -> bool {
    protocol.metrics.iter().any(|m| m.is_gigacrowd())
}

/// Whether a GT person is part of the GigaCrowd metrics: a person without keypoints can
/// never be OKS-associated, so keeping it in G would cap every metric at `(G − G₀)/G` for a
/// perfect prediction; it is left out of G of all of them (OKS, PPDS, PA-PPDS, SS, PCOD, RP)
/// alike, and a prediction made from its box leaves P with it.
pub(super) fn scored_by_crowd_metrics(p: &GtPerson) -> bool {
    p.has_keypoints()
}

/// The GT torso centre: `torso_center`, else the mean of the layout's shoulders and hips when
/// all four are annotated. A 2D-only person's joints are zeros with conf 0: averaging them
/// would put its torso at the camera centre, so it has none.
pub(super) fn gt_torso(p: &GtPerson, protocol: &ProtocolConfig) -> Option<[f64; 3]> {
    if p.torso.is_some() {
        return p.torso;
    }
    let idx = torso_map(protocol.gt_joints)?;
    idx.iter()
        .all(|&k| p.joints.get(k).is_some_and(|j| j[3] > 0.0))
        .then(|| mean_of(&gt_absolute(p, protocol.gt_frame), &idx))
}

/// `point` moved orthogonally onto the plane `n·X + d = 0` (`None` for a zero normal).
pub(super) fn onto_plane(point: [f64; 3], plane: [f64; 4]) -> Option<[f64; 3]> {
    let n = [plane[0], plane[1], plane[2]];
    let nn: f64 = n.iter().map(|v| v * v).sum();
    (nn > 0.0).then(|| {
        let k = (n[0] * point[0] + n[1] * point[1] + n[2] * point[2] + plane[3]) / nn;
        std::array::from_fn(|c| point[c] - k * n[c])
    })
}

/// Where a GT person's GigaCrowd PCOD depth comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Depth {
    /// `hvip3d` z, or the torso z under [`PcodDepth::Torso`].
    Given(f64),
    /// The torso centre projected onto the ground plane (no `hvip3d`).
    Projected(f64),
    /// Nothing to take it from.
    Missing,
}

pub(super) fn pcod_depth(
    p: &GtPerson,
    torso: Option<[f64; 3]>,
    protocol: &ProtocolConfig,
) -> Depth {
    match protocol.pcod_depth {
        PcodDepth::Torso => torso.map_or(Depth::Missing, |t| Depth::Given(t[2])),
        PcodDepth::Hvip => match (p.hvip_3d, torso, p.ground_plane) {
            (Some(h), _, _) => Depth::Given(h[2]),
            (None, Some(t), Some(plane)) => {
                onto_plane(t, plane).map_or(Depth::Missing, |q| Depth::Projected(q[2]))
            }
            _ => Depth::Missing,
        },
    }
}

/// The GigaCrowd per-frame metrics of one frame. One rule for all of them: a GT person lacking
/// the ground truth a metric reads is left out of that metric's G and M (keypoints: every
/// metric; torso: PPDS, PA-PPDS, SS; depth: PCOD), so a perfect prediction scores 100 % on the
/// people that can be scored; each exclusion is counted.
pub(super) fn crowd_values(
    frame: &EvalFrame,
    protocol: &ProtocolConfig,
    pairing: &Pairing,
    counts: &mut Counts,
    out: &mut FrameValues,
) {
    let wants = |m: MetricKind| protocol.metrics.contains(&m);
    let zero = protocol.few_matches == FewMatches::Zero;
    // A frame with fewer than two matches: 0, or undefined (`None`).
    let degenerate = || if zero { Some(0.0) } else { None };
    let scored: Vec<bool> = frame.gt.iter().map(scored_by_crowd_metrics).collect();
    let g_kp = scored.iter().filter(|s| **s).count();
    let pairs: Vec<(usize, usize)> =
        pairing.pairs.iter().copied().filter(|&(_, g)| scored[g]).collect();
    let torso: Vec<Option<[f64; 3]>> = frame.gt.iter().map(|p| gt_torso(p, protocol)).collect();
    let pred_torso = |p: usize| mean_of(&pred_absolute(&frame.pred[p]), &PRED_TORSO);
    let torso_metrics = [MetricKind::PaPpds, MetricKind::Ppds, MetricKind::Ss];
    if torso_metrics.iter().any(|&m| wants(m)) {
        counts.gt_without_torso +=
            (0..frame.gt.len()).filter(|&g| scored[g] && torso[g].is_none()).count();
        let g_torso = (0..frame.gt.len()).filter(|&g| scored[g] && torso[g].is_some()).count();
        let (gt_t, pred_t): (Vec<[f64; 3]>, Vec<[f64; 3]>) =
            pairs.iter().filter_map(|&(p, g)| torso[g].map(|t| (t, pred_torso(p)))).unzip();
        let few = gt_t.len() < 2;
        let input = PpdsInput { gt_torso: &gt_t, pred_torso: &pred_t, num_gt: g_torso };
        if g_torso > 0 && wants(MetricKind::Ppds) {
            out.ppds = if few { degenerate() } else { Some(100.0 * metrics::ppds(&input)) };
        }
        if g_torso > 0 && (wants(MetricKind::PaPpds) || wants(MetricKind::Ss)) {
            let pa = if few { None } else { metrics::pa_ppds_fit(&input, protocol.pa_fit) };
            out.pa_ppds = pa.map(|p| 100.0 * p.pa_ppds).or_else(degenerate);
            out.ss = pa.map(|p| 100.0 * p.scale_score).or_else(degenerate);
        }
    }
    if wants(MetricKind::Oks) && g_kp > 0 {
        // The mean over the matched pairs × M/G: a single match scores, only M = 0 is 0.
        let values: Vec<f64> = pairs
            .iter()
            .filter_map(|&(p, g)| oks_of(&frame.pred[p], &frame.gt[g], OksVariant::AllJoints))
            .collect();
        let mean =
            if values.is_empty() { 0.0 } else { values.iter().sum::<f64>() / values.len() as f64 };
        out.oks = Some(100.0 * mean * values.len() as f64 / g_kp as f64);
    }
    if wants(MetricKind::PcodGigacrowd) {
        let depth: Vec<Depth> =
            (0..frame.gt.len()).map(|g| pcod_depth(&frame.gt[g], torso[g], protocol)).collect();
        for g in (0..frame.gt.len()).filter(|&g| scored[g]) {
            match depth[g] {
                Depth::Given(_) => {}
                Depth::Projected(_) => counts.gt_depth_from_ground_plane += 1,
                Depth::Missing => counts.gt_without_depth += 1,
            }
        }
        let g_depth =
            (0..frame.gt.len()).filter(|&g| scored[g] && depth[g] != Depth::Missing).count();
        let (gz, pz): (Vec<f64>, Vec<f64>) = pairs
            .iter()
            .filter_map(|&(p, g)| match depth[g] {
                Depth::Given(z) | Depth::Projected(z) => Some((z, pred_torso(p)[2])),
                Depth::Missing => None,
            })
            .unzip();
        if g_depth > 0 {
            out.pcod_gigacrowd = if gz.len() < 2 {
                degenerate()
            } else {
                metrics::pcod_gigacrowd(&PcodInput { gt_depths: &gz, pred_depths: &pz }, g_depth)
                    .map(|f| 100.0 * f)
            };
        }
    }
    if wants(MetricKind::Rp) || wants(MetricKind::Score) {
        // Every prediction, finite or not, is in P, but those made from the box of a person
        // left out of G.
        out.rp = Some(metrics::redundancy_penalty(frame.pred.len() - pairing.unscored, g_kp));
    }
}
