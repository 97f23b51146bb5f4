//! Per-dataset counts: frames, people, samples (chunks of ≤ N people) and the
//! people-per-frame histogram (`grouprec data stats`).

use std::collections::BTreeMap;
use std::fmt;

use crate::DataError;
use crate::annotation::{Dataset, Split};
use crate::groups::num_chunks;

/// Counts of one dataset.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct DatasetStats {
    /// Dataset name.
    pub name: String,
    /// Split.
    pub split: Split,
    /// Frames (images), including those without people.
    pub frames: usize,
    /// Frames without people (they give no sample).
    pub empty_frames: usize,
    /// People over all frames.
    pub people: usize,
    /// People flagged occluded by the format.
    pub occluded: usize,
    /// Samples with `slots` people per sample.
    pub samples: usize,
    /// People per sample used for `samples`.
    pub slots: usize,
    /// People per frame → number of frames.
    pub histogram: BTreeMap<usize, usize>,
}

/// Reads every frame of `dataset` once and counts.
pub fn dataset_stats(dataset: &dyn Dataset, slots: usize) -> Result<DatasetStats, DataError> {
    let mut s = DatasetStats {
        name: dataset.name().to_owned(),
        split: dataset.split(),
        frames: dataset.len(),
        empty_frames: 0,
        people: 0,
        occluded: 0,
        samples: 0,
        slots,
        histogram: BTreeMap::new(),
    };
    for i in 0..dataset.len() {
        let f = dataset.frame(i)?;
        let n = f.people.len();
        s.people += n;
        s.occluded += f.people.iter().filter(|p| p.occluded).count();
        s.samples += num_chunks(n, slots);
        s.empty_frames += usize::from(n == 0);
        *s.histogram.entry(n).or_default() += 1;
    }
    Ok(s)
}

impl fmt::Display for DatasetStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} ({})", self.name, self.split)?;
        writeln!(f, "  frames   {} ({} without people)", self.frames, self.empty_frames)?;
        writeln!(f, "  people   {} ({} occluded)", self.people, self.occluded)?;
        let mean = if self.frames == 0 { 0.0 } else { self.people as f64 / self.frames as f64 };
        writeln!(
            f,
            "  samples  {} (≤ {} people each; {mean:.2} people per frame)",
            self.samples, self.slots
        )?;
        writeln!(f, "  people per frame:")?;
        let max = self.histogram.values().copied().max().unwrap_or(0).max(1);
        for (people, frames) in &self.histogram {
            let bar = "#".repeat((frames * 40).div_ceil(max));
            writeln!(f, "  {people:>5} | {frames:>8} {bar}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::annotation::{FrameAnnotation, PersonAnnotation};
    use crate::memory::InMemory;

    #[test]
    fn counts_and_histogram() {
        let frame = |n: usize| FrameAnnotation {
            people: (0..n)
                .map(|i| PersonAnnotation { occluded: i == 0, ..Default::default() })
                .collect(),
            ..Default::default()
        };
        let ds = InMemory::new("d", Split::Test, vec![frame(0), frame(3), frame(3), frame(9)]);
        let s = dataset_stats(&ds, 8).expect("stats");
        assert_eq!((s.frames, s.empty_frames, s.people, s.occluded, s.samples), (4, 1, 15, 3, 4));
        assert_eq!(s.histogram.into_iter().collect::<Vec<_>>(), [(0, 1), (3, 2), (9, 1)]);
        let text = dataset_stats(&ds, 8).expect("stats").to_string();
        assert!(text.contains("frames   4 (1 without people)"), "{text}");
        assert!(
            text.contains("    3 |        2 ########################################"),
            "{text}"
        );
    }
}
