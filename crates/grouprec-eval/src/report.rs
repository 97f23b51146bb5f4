//! The evaluation report: serde JSON (`report.json`) and a Markdown rendering (`report.md`)
//! in the layouts of the paper's tables.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::protocol::{
    Aggregation, F1GroundTruth, FewMatches, MetricKind, PaFit, PcodDepth, ProtocolConfig,
    TableLayout,
};
use crate::{EvalError, FrameKey};

/// The Gumbel noise of the relation head during evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum NoiseSetting {
    /// `g = 0`: deterministic (the default here).
    #[default]
    Off,
    /// The official stochastic test-time noise, from a seeded generator.
    Sampled {
        /// Seed of the generator.
        seed: u64,
    },
}

impl std::fmt::Display for NoiseSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Off => f.write_str("off (deterministic)"),
            Self::Sampled { seed } => write!(f, "sampled (official test-time noise, seed {seed})"),
        }
    }
}

/// What was evaluated.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Model description (kind, scales).
    pub model: String,
    /// Weight file; `None` = random initialisation (the report says so).
    pub weights: Option<String>,
    /// Body model (`surrogate` or a file).
    pub body_model: String,
    /// Gumbel noise.
    pub noise: NoiseSetting,
    /// Dataset and split.
    pub dataset: String,
    /// Device name.
    pub device: String,
    /// Where the predictions' boxes came from (`[detector]`); `None` = the annotation's
    /// ground-truth boxes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boxes: Option<String>,
}

/// How many of everything went in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Frames (images).
    pub frames: usize,
    /// Frames without a ground-truth person.
    pub frames_without_people: usize,
    /// Group samples (≤ N-person chunks).
    pub samples: usize,
    /// Ground-truth people.
    pub gt_people: usize,
    /// Predictions.
    pub predictions: usize,
    /// Ground-truth people with a (finite) prediction.
    pub matched: usize,
    /// Ground-truth people without a prediction (each costs the miss penalty).
    pub unmatched_gt: usize,
    /// Predictions without a ground-truth person.
    pub false_positives: usize,
    /// Ground-truth people evaluated against a prediction another person also uses
    /// (`argmin_3d`).
    pub shared_predictions: usize,
    /// Predictions holding a NaN or an infinity (listed in [`Report::non_finite`], left out of
    /// every value).
    pub non_finite_predictions: usize,
    /// Matched people without SMPL ground truth, left out of PVE.
    pub without_gt_mesh: usize,
    /// Frames with people but fewer than two matched ones (their pairwise crowd metrics follow
    /// [`crate::FewMatches`]).
    #[serde(default)]
    pub frames_few_matches: usize,
    /// Ground-truth people without 2D keypoints (GigaCrowd `keypoints: null`), left out of
    /// every GigaCrowd metric: OKS-greedy can never associate them.
    #[serde(default)]
    pub gt_without_keypoints: usize,
    /// Predictions made from the box of a person without keypoints, left out of the OKS
    /// association and of RP's P as that person is left out of G.
    #[serde(default)]
    pub unscored_predictions: usize,
    /// People with keypoints but no ground-truth torso (no `torso_center`, torso joints not
    /// all annotated), left out of PPDS, PA-PPDS and SS (and of PCOD on torso depth).
    #[serde(default)]
    pub gt_without_torso: usize,
    /// People with keypoints whose PCOD depth is their torso centre projected onto the ground
    /// plane (no `hvip3d`).
    #[serde(default)]
    pub gt_depth_from_ground_plane: usize,
    /// People with keypoints without a PCOD depth (no `hvip3d`, and no torso centre or ground
    /// plane to project it from), left out of PCOD.
    #[serde(default)]
    pub gt_without_depth: usize,
    /// Ground-truth people no sample was built for (nothing of their box in the image): no
    /// prediction of their own, so a miss under GT boxes.
    #[serde(default)]
    pub ground_truth_only: usize,
}

/// One metric value of one column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricValue {
    /// Stable key (`mpjpe_h36m`, `f1@0.4`, …).
    pub key: String,
    /// Table header (`MPJPE (mm)`, `F1@0.4`, …).
    pub label: String,
    /// `mm`, `%` or `` (fraction).
    pub unit: String,
    /// The value; `None` = not defined (e.g. PCOD with fewer than two people): "n/a".
    pub value: Option<f64>,
    /// People (per-person metrics) or frames (per-frame metrics) that went into it.
    pub count: usize,
    /// Whether lower is better.
    pub lower_is_better: bool,
}

/// One column of the report: a sequence group, or every frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Column {
    /// Label (`Haggling`, …, `Mean`).
    pub label: String,
    /// Frames in it.
    pub frames: usize,
    /// Ground-truth people in it.
    pub people: usize,
    /// The metrics, in protocol order.
    pub values: Vec<MetricValue>,
}

/// A prediction with a NaN or an infinity.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NonFiniteEntry {
    /// The frame.
    pub frame: FrameKey,
    /// Index of the prediction in the frame.
    pub prediction: usize,
    /// The ground-truth person it was predicted for, if known.
    pub gt_index: Option<usize>,
    /// The group sample of that person, if known.
    pub sample: Option<usize>,
}

/// The evaluation report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The protocol, fully resolved.
    pub protocol: ProtocolConfig,
    /// What was evaluated.
    pub run: RunInfo,
    /// Counts.
    pub counts: Counts,
    /// Per-sequence columns, then the overall one (last).
    pub columns: Vec<Column>,
    /// Every non-finite prediction.
    pub non_finite: Vec<NonFiniteEntry>,
    /// The protocol choices behind the numbers (aggregation, ground truth, fits, depth
    /// source, degenerate frames), one sentence each, as `report.md` prints them.
    #[serde(default)]
    pub choices: Vec<String>,
    /// Remarks (protocol notes and what the runner had to leave out).
    pub notes: Vec<String>,
}

fn fmt_value(v: &MetricValue) -> String {
    match v.value {
        None => "n/a".to_owned(),
        Some(x) if v.unit.is_empty() => format!("{x:.3}"),
        Some(x) => format!("{x:.2}"),
    }
}

fn header_label(v: &MetricValue) -> String {
    let arrow = if v.lower_is_better { "↓" } else { "↑" };
    if v.unit.is_empty() {
        format!("{}{arrow}", v.label)
    } else {
        format!("{} ({}){arrow}", v.label, v.unit)
    }
}

impl Report {
    /// The overall column (all frames).
    pub fn overall(&self) -> Option<&Column> {
        self.columns.last()
    }

    /// The overall value of metric `key`.
    pub fn value(&self, key: &str) -> Option<f64> {
        self.overall()?.values.iter().find(|v| v.key == key)?.value
    }

    /// The metric table alone, in the protocol's layout.
    pub fn table_markdown(&self) -> String {
        let mut out = String::new();
        let Some(overall) = self.overall() else { return out };
        match self.protocol.table {
            TableLayout::Panoptic => {
                // Paper Table 3: metrics as rows, sequences + Mean as columns.
                let labels: Vec<&str> = self.columns.iter().map(|c| c.label.as_str()).collect();
                let _ = writeln!(out, "| metric | {} |", labels.join(" | "));
                let _ = writeln!(out, "|---|{}", "---:|".repeat(labels.len()));
                for (k, v) in overall.values.iter().enumerate() {
                    let cells: Vec<String> = self
                        .columns
                        .iter()
                        .map(|c| c.values.get(k).map_or("n/a".to_owned(), fmt_value))
                        .collect();
                    let _ = writeln!(out, "| {} | {} |", header_label(v), cells.join(" | "));
                }
            }
            TableLayout::Jta | TableLayout::Gigacrowd | TableLayout::Synthetic => {
                // Paper Tables 1 and 2: one row per set, metrics as columns.
                let heads: Vec<String> = overall.values.iter().map(header_label).collect();
                let _ = writeln!(out, "| set | {} |", heads.join(" | "));
                let _ = writeln!(out, "|---|{}", "---:|".repeat(heads.len()));
                for c in &self.columns {
                    let cells: Vec<String> = c.values.iter().map(fmt_value).collect();
                    let _ = writeln!(out, "| {} | {} |", c.label, cells.join(" | "));
                }
            }
        }
        out
    }

    /// The whole report as Markdown: what was run, the table, the counts, the non-finite
    /// predictions and the notes.
    pub fn to_markdown(&self) -> String {
        let p = &self.protocol;
        let r = &self.run;
        let c = &self.counts;
        let mut out = String::new();
        let _ = writeln!(out, "# Evaluation: {} — protocol `{}`\n", r.dataset, p.name);
        let status = if p.official {
            "official definition"
        } else {
            "not the benchmark's official protocol"
        };
        let _ = writeln!(out, "- protocol: `{}` — {} ({status})", p.name, p.description);
        let _ = writeln!(
            out,
            "- association: {:?}, aggregation: {:?} (batch {}), GT joints: {} ({:?} frame)",
            p.association, p.aggregation, p.batch_size, p.gt_joints, p.gt_frame
        );
        let _ = writeln!(out, "- model: {}", r.model);
        let _ = writeln!(
            out,
            "- boxes: {}",
            r.boxes.as_deref().unwrap_or(crate::detected::GROUND_TRUTH_BOXES)
        );
        let _ = writeln!(
            out,
            "- weights: {}",
            r.weights.as_deref().unwrap_or("none — RANDOM INITIALISATION, numbers meaningless")
        );
        let _ = writeln!(
            out,
            "- body model: {}; device: {}; noise: {}\n",
            r.body_model, r.device, r.noise
        );
        if !self.choices.is_empty() {
            let _ = writeln!(out, "Choices:\n");
            for c in &self.choices {
                let _ = writeln!(out, "- {c}");
            }
            out.push('\n');
        }
        out.push_str(&self.table_markdown());
        let _ = writeln!(
            out,
            "\nframes {} ({} without people, {} with fewer than two matches), samples {}, GT \
             people {} ({} without keypoints), predictions {}, matched {}, unmatched GT {} (miss \
             penalty {} mm), false positives {}, shared {}, non-finite predictions {}, without GT \
             mesh {}",
            c.frames,
            c.frames_without_people,
            c.frames_few_matches,
            c.samples,
            c.gt_people,
            c.gt_without_keypoints,
            c.predictions,
            c.matched,
            c.unmatched_gt,
            p.miss_penalty_mm,
            c.false_positives,
            c.shared_predictions,
            c.non_finite_predictions,
            c.without_gt_mesh
        );
        if !self.non_finite.is_empty() {
            let _ = writeln!(
                out,
                "\nNon-finite predictions (left out of the association and the per-person values; \
                 false positives in F1, counted in RP):\n"
            );
            for e in self.non_finite.iter().take(50) {
                let _ = writeln!(
                    out,
                    "- {} prediction {}{}{}",
                    e.frame,
                    e.prediction,
                    e.gt_index.map_or(String::new(), |g| format!(" (GT person {g})")),
                    e.sample.map_or(String::new(), |s| format!(", sample {s}"))
                );
            }
            if self.non_finite.len() > 50 {
                let _ = writeln!(out, "- … {} more in report.json", self.non_finite.len() - 50);
            }
        }
        if !self.notes.is_empty() {
            out.push('\n');
            for n in &self.notes {
                let _ = writeln!(out, "Note: {n}");
            }
        }
        out
    }

    /// Writes `report.json` and `report.md` into `dir` (created if missing), each atomically
    /// (temporary file + rename), so a crash never leaves a half-written report.
    pub fn write(&self, dir: &Path) -> Result<(), EvalError> {
        std::fs::create_dir_all(dir)
            .map_err(|source| EvalError::Io { path: dir.into(), source })?;
        let json = serde_json::to_string_pretty(self)?;
        write_atomic(&dir.join("report.json"), json.as_bytes())?;
        write_atomic(&dir.join("report.md"), self.to_markdown().as_bytes())
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    grouprec_io::write_atomic(path, bytes)
        .map_err(|e| EvalError::Io { path: e.path, source: e.source })
}

/// The sentences naming every choice `protocol` makes for its metrics (printed as the report's
/// "Choices", stored in `report.json`).
pub fn choices(protocol: &ProtocolConfig, counts: &Counts) -> Vec<String> {
    let p = protocol;
    let has = |m: MetricKind| p.metrics.contains(&m);
    let mut out = Vec::new();
    if p.metrics.iter().any(|m| m.is_per_person()) {
        out.push(match p.aggregation {
            Aggregation::MeanOfBatchMeans => format!(
                "per-person metrics: mean of per-batch means (aggregation = \
                 mean_of_batch_means, {} samples a batch, test order)",
                p.batch_size
            ),
            Aggregation::PerPersonMean => {
                "per-person metrics: mean over people (aggregation = per_person_mean)".to_owned()
            }
        });
    }
    if p.metrics.iter().any(|m| !m.is_per_person()) {
        out.push(
            "per-frame metrics: mean of the per-frame values over the frames that define them"
                .to_owned(),
        );
    }
    if has(MetricKind::F1) {
        out.push(match p.f1_ground_truth {
            F1GroundTruth::JtaEval => format!(
                "F1 ground truth: the 14 JTA_useful joints of the JTA-22 evaluation skeleton \
                 (f1_ground_truth = jta_eval), kept when on screen in 2D — {}",
                if p.compat_grouprec_bounds {
                    "GroupRec jta()'s test as it runs (compat_grouprec_bounds = true: dropped \
                     only when x < 0 or x > 1920, 1921 with y off screen); as jta() iterates \
                     over its predictions, frames without a prediction are not scored"
                } else {
                    "LoCO's 0 ≤ int(x) ≤ 1920 and 0 ≤ int(y) ≤ 1080 \
                     (compat_grouprec_bounds = false); every test frame is scored, with or \
                     without predictions"
                }
            ),
            F1GroundTruth::GtJoints => format!(
                "F1 ground truth: the 14 JTA joints of the {} gt_joints with conf > 0 \
                 (f1_ground_truth = gt_joints; not the benchmark's definition)",
                p.gt_joints
            ),
        });
        out.push(
            "F1 predictions: every predicted person's 14 joints; non-finite joints are false \
             positives"
                .to_owned(),
        );
    }
    if p.metrics.iter().any(|m| m.is_pairwise()) || has(MetricKind::Oks) {
        out.push(match p.few_matches {
            FewMatches::Zero => format!(
                "frames with fewer than two matched people ({}): 0 in the pairwise metrics \
                 PCOD, PPDS, PA-PPDS and SS (few_matches = zero, the public reproduction); OKS \
                 is the mean over the matches there are × M/G, 0 only without a match",
                counts.frames_few_matches
            ),
            FewMatches::Exclude => format!(
                "frames with fewer than two matched people ({}): left out of PCOD, PPDS, \
                 PA-PPDS, SS and Score (few_matches = exclude); OKS is the mean over the \
                 matches there are × M/G, 0 only without a match",
                counts.frames_few_matches
            ),
        });
    }
    if p.metrics.iter().any(|m| m.is_gigacrowd()) {
        out.push(format!(
            "GigaCrowd G and M: a person lacking the ground truth a metric reads is left out of \
             that metric's G and M, so a perfect prediction scores 100 % — without keypoints \
             ({}; OKS-greedy can never pair them) out of every metric and of RP's G, with the \
             predictions made from their boxes ({}) out of the association and RP's P; \
             without a torso centre ({}; no torso_center, torso joints not all annotated — \
             no fallback to zero joints) out of PPDS, PA-PPDS and SS; without a depth ({}) \
             out of PCOD",
            counts.gt_without_keypoints,
            counts.unscored_predictions,
            counts.gt_without_torso,
            counts.gt_without_depth
        ));
    }
    if has(MetricKind::PaPpds) || has(MetricKind::Ss) {
        out.push(match p.pa_fit {
            PaFit::RmsRatio => "PA-PPDS / SS similarity: proper rotation, scale = ratio of the \
                                RMS spreads of the two torso sets (pa_fit = rms_ratio, trimesh \
                                procrustes as the public reproduction)"
                .to_owned(),
            PaFit::LeastSquares => "PA-PPDS / SS similarity: least squares (Umeyama; pa_fit = \
                                    least_squares)"
                .to_owned(),
        });
    }
    if has(MetricKind::PcodGigacrowd) {
        out.push(match p.pcod_depth {
            PcodDepth::Hvip => format!(
                "PCOD depth: GT hvip3d z against the predicted torso z (pcod_depth = hvip, as \
                 the public reproduction compares); without hvip3d, the z of the GT torso \
                 centre projected orthogonally onto the ground plane, the reproduction's ground \
                 point ({} people)",
                counts.gt_depth_from_ground_plane
            ),
            PcodDepth::Torso => {
                "PCOD depth: GT torso z against the predicted torso z (pcod_depth = torso)"
                    .to_owned()
            }
        });
    }
    if has(MetricKind::Oks) {
        out.push(
            "OKS: all 17 COCO joints, COCO sigmas, GT box area floored at ε for the \
             association, + ε in the reported value"
                .to_owned(),
        );
    }
    if p.metrics.iter().any(|m| m.is_per_person()) || has(MetricKind::F1) {
        out.push(format!(
            "people no sample is built for ({}; nothing of their box in the image: a confident \
             Panoptic body projecting outside it, a JTA person of LoCO's split with no \
             evaluation joint on screen) stay ground truth without a prediction: a miss under \
             GT boxes, their on-screen joints F1 false negatives, none predicted",
            counts.ground_truth_only
        ));
    }
    if has(MetricKind::Score) {
        out.push(
            "Score = 0.3·PA-PPDS + 0.2·SS + 0.1·PCOD + 0.4·OKS − 0.5·RP per frame (fractions, \
             shown ×100)"
                .to_owned(),
        );
    }
    out
}
