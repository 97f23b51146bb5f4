//! Host-side point sets: `n` people × `j` points, in metres, with optional per-point confidence.

use burn::prelude::*;

/// The 3D points of several people (joints or mesh vertices), `[n, j, 3]` row-major, in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Poses {
    num_points: usize,
    xyz: Vec<[f64; 3]>,
}

impl Poses {
    /// Wraps `xyz.len() / num_points` people of `num_points` points each.
    ///
    /// # Panics
    /// If `xyz.len()` is not a multiple of `num_points` (or `num_points` is 0 with points).
    pub fn new(num_points: usize, xyz: Vec<[f64; 3]>) -> Self {
        assert!(
            (num_points == 0 && xyz.is_empty())
                || (num_points > 0 && xyz.len().is_multiple_of(num_points)),
            "poses: {} points are not whole people of {num_points}",
            xyz.len()
        );
        Self { num_points, xyz }
    }

    /// One person per row, every row the same length.
    ///
    /// # Panics
    /// If the rows differ in length.
    pub fn from_people(people: &[Vec<[f64; 3]>]) -> Self {
        let j = people.first().map_or(0, Vec::len);
        assert!(people.iter().all(|p| p.len() == j), "poses: people differ in point count");
        Self { num_points: j, xyz: people.concat() }
    }

    /// Reads a `[n, j, 3]` tensor to the host.
    ///
    /// # Panics
    /// If the last dimension is not 3.
    pub fn from_tensor(t: Tensor<3>) -> Self {
        let [_, j, c] = t.dims();
        assert_eq!(c, 3, "poses: last dimension must be 3, got {c}");
        let flat: Vec<f64> = t.into_data().iter::<f64>().collect();
        Self::new(j, flat.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
    }

    /// Number of people.
    pub fn len(&self) -> usize {
        self.xyz.len().checked_div(self.num_points).unwrap_or(0)
    }

    /// Whether there is no person.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Points per person.
    pub fn num_points(&self) -> usize {
        self.num_points
    }

    /// The points of person `i`.
    pub fn person(&self, i: usize) -> &[[f64; 3]] {
        &self.xyz[i * self.num_points..(i + 1) * self.num_points]
    }

    /// Iterates over people.
    pub fn people(&self) -> impl Iterator<Item = &[[f64; 3]]> {
        (0..self.len()).map(|i| self.person(i))
    }

    /// Every person's points `map[k]`, in that order (e.g. Halpe-26 → LSP-14 with
    /// `grouprec_smpl::joints::HALPE_TO_LSP`).
    ///
    /// # Panics
    /// If an index is out of range.
    pub fn select(&self, map: &[usize]) -> Self {
        let xyz = self.people().flat_map(|p| map.iter().map(|&k| p[k])).collect();
        Self { num_points: map.len(), xyz }
    }

    /// Whether every coordinate of person `i` is finite.
    pub fn is_finite(&self, i: usize) -> bool {
        self.person(i).iter().flatten().all(|x| x.is_finite())
    }
}

/// Ground-truth points with a confidence per point: `[n, j, 4]` arrays, confidence last.
///
/// The official metrics treat confidence as a 0/1 mask (`conf == 1` for the pooled PCK, a
/// multiplicative weight everywhere else); any value is kept as given.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotatedPoses {
    /// Positions.
    pub poses: Poses,
    /// `[n · j]` confidences, person-major.
    pub conf: Vec<f64>,
}

impl AnnotatedPoses {
    /// Wraps positions with one confidence per point.
    ///
    /// # Panics
    /// If the confidence count differs from the point count.
    pub fn new(poses: Poses, conf: Vec<f64>) -> Self {
        assert_eq!(poses.len() * poses.num_points(), conf.len(), "annotated poses: conf length");
        Self { poses, conf }
    }

    /// Every point with confidence 1.
    pub fn all_visible(poses: Poses) -> Self {
        let conf = vec![1.0; poses.len() * poses.num_points()];
        Self { poses, conf }
    }

    /// Reads a `[n, j, 4]` tensor (x, y, z, confidence) to the host.
    ///
    /// # Panics
    /// If the last dimension is not 4.
    pub fn from_tensor(t: Tensor<3>) -> Self {
        let [_, j, c] = t.dims();
        assert_eq!(c, 4, "annotated poses: last dimension must be 4, got {c}");
        let flat: Vec<f64> = t.into_data().iter::<f64>().collect();
        let xyz = flat.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
        let conf = flat.chunks_exact(4).map(|p| p[3]).collect();
        Self { poses: Poses::new(j, xyz), conf }
    }

    /// Number of people.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there is no person.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The confidences of person `i`.
    pub fn person_conf(&self, i: usize) -> &[f64] {
        let j = self.poses.num_points();
        &self.conf[i * j..(i + 1) * j]
    }

    /// Every person's points `map[k]` with their confidences.
    pub fn select(&self, map: &[usize]) -> Self {
        let conf = (0..self.len())
            .flat_map(|i| map.iter().map(move |&k| self.person_conf(i)[k]))
            .collect();
        Self { poses: self.poses.select(map), conf }
    }

    /// Whether every coordinate and confidence of person `i` is finite.
    pub fn is_finite(&self, i: usize) -> bool {
        self.poses.is_finite(i) && self.person_conf(i).iter().all(|c| c.is_finite())
    }
}
