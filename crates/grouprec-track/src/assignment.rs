//! Linear assignment with a cost limit, as ByteTrack's `matching.linear_assignment` calls
//! `lap.lapjv(cost, extend_cost=True, cost_limit=thresh)`: `lap` extends the `n × m` cost
//! matrix to a square `(n + m)` one — every row and every column may stay unassigned at
//! `limit / 2` — and solves it exactly. So a pair is assigned only when that lowers the total,
//! and the result is the matching of least `Σ (cost − limit)` over its pairs.
//!
//! Here the same optimum is found per connected component of the pairs that cost less than the
//! limit (the others can never lower the total), each component's extended square solved by
//! the shortest-augmenting-path Hungarian method with potentials: a crowd of a thousand tracks
//! splits into small neighbourhoods instead of one 2,000 × 2,000 problem. Where several
//! matchings reach the same total (a pair costing exactly the limit, equal costs), `lap` and
//! this may pick different ones; the tests check the optimum against every matching of small
//! random problems.

/// What [`linear_assignment`] found: pairs by ascending row, unassigned rows and columns
/// ascending (the order `lap`'s `x` / `y` arrays give).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Assignment {
    /// `(row, column)` pairs.
    pub matches: Vec<(usize, usize)>,
    /// Rows without a column.
    pub unmatched_rows: Vec<usize>,
    /// Columns without a row.
    pub unmatched_cols: Vec<usize>,
}

/// The least-cost assignment of the `rows × cols` matrix `cost` (row-major) in which every
/// assigned pair costs less than `limit` and the sum of `cost − limit` over pairs is least.
///
/// # Panics
/// When `cost.len() != rows · cols`.
pub fn linear_assignment(cost: &[f64], rows: usize, cols: usize, limit: f64) -> Assignment {
    assert_eq!(cost.len(), rows * cols, "cost matrix of {rows} × {cols}");
    let at = |r: usize, c: usize| cost[r * cols + c];
    // Components of the graph of useful pairs (union-find over rows 0..n, columns n..n+m).
    let mut parent: Vec<usize> = (0..rows + cols).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for r in 0..rows {
        for c in 0..cols {
            if at(r, c) < limit {
                let (a, b) = (find(&mut parent, r), find(&mut parent, rows + c));
                parent[a] = b;
            }
        }
    }
    let mut members: std::collections::BTreeMap<usize, (Vec<usize>, Vec<usize>)> =
        std::collections::BTreeMap::new();
    for r in 0..rows {
        members.entry(find(&mut parent, r)).or_default().0.push(r);
    }
    for c in 0..cols {
        members.entry(find(&mut parent, rows + c)).or_default().1.push(c);
    }
    let mut row_of_col = vec![None; cols];
    let mut col_of_row = vec![None; rows];
    for (rs, cs) in members.values() {
        if rs.is_empty() || cs.is_empty() {
            continue;
        }
        // The component's square as lap extends it: real block, limit/2 beside and below,
        // 0 in the corner.
        let (n, m) = (rs.len(), cs.len());
        let size = n + m;
        let half = limit / 2.0;
        let square: Vec<f64> = (0..size * size)
            .map(|k| {
                let (i, j) = (k / size, k % size);
                match (i < n, j < m) {
                    (true, true) => at(rs[i], cs[j]),
                    (false, false) => 0.0,
                    _ => half,
                }
            })
            .collect();
        for (i, j) in hungarian(&square, size).into_iter().enumerate() {
            if i < n && j < m {
                col_of_row[rs[i]] = Some(cs[j]);
                row_of_col[cs[j]] = Some(rs[i]);
            }
        }
    }
    Assignment {
        matches: (0..rows).filter_map(|r| col_of_row[r].map(|c| (r, c))).collect(),
        unmatched_rows: (0..rows).filter(|&r| col_of_row[r].is_none()).collect(),
        unmatched_cols: (0..cols).filter(|&c| row_of_col[c].is_none()).collect(),
    }
}

/// The minimum-cost perfect assignment of a square `size × size` matrix: the column of each
/// row. The shortest-augmenting-path Hungarian method with row and column potentials,
/// `O(size³)`.
fn hungarian(cost: &[f64], size: usize) -> Vec<usize> {
    // 1-based with a virtual column 0, as the classic formulation.
    let (mut u, mut v) = (vec![0.0; size + 1], vec![0.0; size + 1]);
    let mut row_of = vec![0usize; size + 1]; // row_of[col] (1-based rows, 0 = none)
    let mut way = vec![0usize; size + 1];
    for i in 1..=size {
        row_of[0] = i;
        let mut j0 = 0;
        let mut min_to = vec![f64::INFINITY; size + 1];
        let mut used = vec![false; size + 1];
        loop {
            used[j0] = true;
            let i0 = row_of[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=size {
                if !used[j] {
                    let reduced = cost[(i0 - 1) * size + (j - 1)] - u[i0] - v[j];
                    if reduced < min_to[j] {
                        min_to[j] = reduced;
                        way[j] = j0;
                    }
                    if min_to[j] < delta {
                        delta = min_to[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=size {
                if used[j] {
                    u[row_of[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            j0 = j1;
            if row_of[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            row_of[j0] = row_of[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut col_of = vec![0; size];
    for j in 1..=size {
        if row_of[j] > 0 {
            col_of[row_of[j] - 1] = j - 1;
        }
    }
    col_of
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The least `Σ (cost − limit)` over every partial matching, by enumeration.
    fn brute_force(cost: &[f64], rows: usize, cols: usize, limit: f64) -> f64 {
        fn go(r: usize, used: &mut Vec<bool>, c: &[f64], rows: usize, cols: usize, l: f64) -> f64 {
            if r == rows {
                return 0.0;
            }
            let mut best = go(r + 1, used, c, rows, cols, l); // row r unassigned
            for j in 0..cols {
                if !used[j] {
                    used[j] = true;
                    best = best.min(c[r * cols + j] - l + go(r + 1, used, c, rows, cols, l));
                    used[j] = false;
                }
            }
            best
        }
        go(0, &mut vec![false; cols], cost, rows, cols, limit)
    }

    fn total(a: &Assignment, cost: &[f64], cols: usize, limit: f64) -> f64 {
        a.matches.iter().map(|&(r, c)| cost[r * cols + c] - limit).sum()
    }

    #[test]
    fn the_assignment_is_the_optimum_of_every_small_problem() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..400 {
            let (rows, cols) = (1 + case % 6, 1 + (case / 6) % 6);
            // IoU-like costs: many at 1 (no overlap), the rest spread below
            let cost: Vec<f64> =
                (0..rows * cols).map(|_| if next() < 0.4 { 1.0 } else { next() }).collect();
            let limit = [0.5, 0.7, 0.8][case % 3];
            let a = linear_assignment(&cost, rows, cols, limit);
            let best = brute_force(&cost, rows, cols, limit);
            assert!(
                (total(&a, &cost, cols, limit) - best).abs() < 1e-12,
                "case {case}: {a:?} vs optimum {best}"
            );
            for &(r, c) in &a.matches {
                assert!(cost[r * cols + c] < limit, "case {case}: pair above the limit");
            }
            // every row and column is matched or listed, once
            let mut seen_r: Vec<usize> = a.matches.iter().map(|m| m.0).collect();
            seen_r.extend(&a.unmatched_rows);
            seen_r.sort_unstable();
            assert_eq!(seen_r, (0..rows).collect::<Vec<_>>());
            let mut seen_c: Vec<usize> = a.matches.iter().map(|m| m.1).collect();
            seen_c.extend(&a.unmatched_cols);
            seen_c.sort_unstable();
            assert_eq!(seen_c, (0..cols).collect::<Vec<_>>());
        }
    }

    #[test]
    fn the_cost_limit_and_the_global_optimum_decide() {
        // A greedy choice of the cheapest pair (0, 0) would leave row 1 unmatched; the
        // optimum takes (0, 1) and (1, 0).
        let cost = [0.1, 0.2, 0.15, 0.9];
        let a = linear_assignment(&cost, 2, 2, 0.8);
        assert_eq!(a.matches, [(0, 1), (1, 0)]);
        // Above the limit nothing is matched; empty shapes work.
        let a = linear_assignment(&[0.9, 0.95], 1, 2, 0.8);
        assert_eq!((a.matches.len(), a.unmatched_rows, a.unmatched_cols), (0, vec![0], vec![0, 1]));
        let a = linear_assignment(&[], 0, 3, 0.8);
        assert_eq!(a.unmatched_cols, [0, 1, 2]);
        let a = linear_assignment(&[], 2, 0, 0.8);
        assert_eq!(a.unmatched_rows, [0, 1]);
    }
}
