//! Per-person results and the two ways of averaging them over a test set.

/// One value per person (millimetres or percent, as the producing metric documents), with the
/// people whose inputs were not finite.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PerPerson {
    /// One value per person, in input order; NaN for the people in [`Self::non_finite`].
    pub values: Vec<f64>,
    /// Indices of people whose prediction or ground truth held a NaN or an infinity (or whose
    /// value is otherwise undefined, e.g. zero joints). They are left out of [`Self::mean`] and
    /// of the aggregates, and must be reported.
    pub non_finite: Vec<usize>,
}

impl PerPerson {
    /// Evaluates `f` for every person `0..n`, marking the people for whom `finite(i)` is false.
    pub(crate) fn collect(
        n: usize,
        finite: impl Fn(usize) -> bool,
        f: impl Fn(usize) -> f64,
    ) -> Self {
        let mut out = Self { values: Vec::with_capacity(n), non_finite: Vec::new() };
        for i in 0..n {
            let v = if finite(i) { f(i) } else { f64::NAN };
            if !v.is_finite() {
                out.non_finite.push(i);
            }
            out.values.push(if v.is_finite() { v } else { f64::NAN });
        }
        out
    }

    /// The finite values.
    pub fn finite(&self) -> impl Iterator<Item = f64> + '_ {
        self.values.iter().copied().filter(|v| v.is_finite())
    }

    /// Mean over the finite people (the official per-batch mean when every person is finite);
    /// `None` when there is none.
    pub fn mean(&self) -> Option<f64> {
        let (sum, count) = self.finite().fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
        (count > 0).then(|| sum / count as f64)
    }
}

/// A test-set value with what went into it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Aggregate {
    /// The mean; `None` when no finite value went in.
    pub value: Option<f64>,
    /// Batches that contributed (those with at least one finite person).
    pub batches: usize,
    /// Finite people that contributed.
    pub persons: usize,
    /// People left out because their inputs were not finite.
    pub non_finite: usize,
}

/// The official test value (`calcul_testloss`, the official `loss_func.py`): the mean over batches of
/// each batch's mean, so a short last batch weighs as much as a full one. Batches without a
/// finite person are skipped (the official code would produce NaN).
pub fn mean_of_batch_means(batches: &[PerPerson]) -> Aggregate {
    let mut out = Aggregate::default();
    let mut sum = 0.0;
    for b in batches {
        out.non_finite += b.non_finite.len();
        if let Some(m) = b.mean() {
            sum += m;
            out.batches += 1;
            out.persons += b.finite().count();
        }
    }
    out.value = (out.batches > 0).then(|| sum / out.batches as f64);
    out
}

/// The plain per-person mean over every finite person of every batch (what CRMH and BEV
/// report), independent of batching.
pub fn per_person_mean(batches: &[PerPerson]) -> Aggregate {
    let mut out = Aggregate::default();
    let mut sum = 0.0;
    for b in batches {
        out.non_finite += b.non_finite.len();
        let n = b.finite().count();
        if n > 0 {
            out.batches += 1;
            out.persons += n;
            sum += b.finite().sum::<f64>();
        }
    }
    out.value = (out.persons > 0).then(|| sum / out.persons as f64);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(values: &[f64]) -> PerPerson {
        PerPerson::collect(values.len(), |_| true, |i| values[i])
    }

    #[test]
    fn batch_means_weigh_batches_equally() {
        let b = [batch(&[10.0, 20.0, 30.0]), batch(&[40.0])];
        let official = mean_of_batch_means(&b);
        assert_eq!(official.value, Some((20.0 + 40.0) / 2.0));
        assert_eq!((official.batches, official.persons), (2, 4));
        assert_eq!(per_person_mean(&b).value, Some(25.0));
    }

    #[test]
    fn non_finite_people_are_reported_not_averaged() {
        let b = PerPerson::collect(3, |i| i != 1, |i| [1.0, 2.0, 3.0][i]);
        assert_eq!(b.non_finite, vec![1]);
        assert!(b.values[1].is_nan());
        assert_eq!(b.mean(), Some(2.0));
        let agg = mean_of_batch_means(&[b, PerPerson::default()]);
        assert_eq!((agg.value, agg.batches, agg.persons, agg.non_finite), (Some(2.0), 1, 2, 1));
        assert_eq!(mean_of_batch_means(&[]).value, None);
        assert_eq!(per_person_mean(&[PerPerson::default()]).value, None);
    }
}
