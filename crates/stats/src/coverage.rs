//! How many envelopes cover each location of a regular grid: in 3-D (each
//! corpus's share of the pooled workspace) and in the 2-D front, side and
//! top views (the heatmaps of Fig. 2). Counting uses a difference array —
//! each box adds ±1 at its corners and prefix sums along every axis turn
//! that into counts — so it costs O(boxes + cells), not O(boxes × cells).

/// One grid axis: `cells` cells of `cell_m` from `origin_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    pub origin_m: f64,
    pub cell_m: f64,
    pub cells: usize,
}

impl Axis {
    /// The cells covering [low_m, high_m] with a margin of one cell.
    pub fn spanning(low_m: f64, high_m: f64, cell_m: f64) -> Axis {
        let origin_m = (low_m / cell_m).floor() * cell_m - cell_m;
        let cells = ((high_m - origin_m) / cell_m).ceil() as usize + 1;
        Axis {
            origin_m,
            cell_m,
            cells: cells.max(1),
        }
    }

    /// The cells that [low_m, high_m] overlaps, as a half-open index range
    /// clipped to the grid (empty when it misses the grid). A box thinner
    /// than a cell still covers the cell it lies in: a wrist that only moves
    /// in a plane still occupies space.
    fn covered(&self, low_m: f64, high_m: f64) -> (usize, usize) {
        let first = ((low_m - self.origin_m) / self.cell_m).floor();
        let end = ((high_m - self.origin_m) / self.cell_m)
            .ceil()
            .max(first + 1.0);
        let (first, end) = (first.max(0.0), end.min(self.cells as f64));
        if first >= end || first.is_nan() || end.is_nan() {
            return (0, 0);
        }
        (first as usize, end as usize)
    }

    /// The centre of cell `i`, metres.
    pub fn centre_m(&self, i: usize) -> f64 {
        self.origin_m + (i as f64 + 0.5) * self.cell_m
    }
}

/// Counts per cell; the first axis varies fastest.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub axes: Vec<Axis>,
    pub counts: Vec<u32>,
}

impl Grid {
    /// Cells with at least `threshold` boxes.
    pub fn support(&self, threshold: u32) -> Vec<bool> {
        self.counts.iter().map(|&c| c >= threshold.max(1)).collect()
    }

    /// The volume (or area) of one cell.
    pub fn cell_size(&self) -> f64 {
        self.axes.iter().map(|a| a.cell_m).product()
    }
}

/// Counts, for each cell of `axes`, the boxes overlapping it. A box is
/// (lx, ux, ly, uy, lz, uz) in metres; grid axis k is box axis `dims[k]`
/// (0 = x, 1 = y, 2 = z), so `dims = [0, 1]` is the front view.
pub fn count(axes: &[Axis], dims: &[usize], boxes: impl IntoIterator<Item = [f64; 6]>) -> Grid {
    assert_eq!(axes.len(), dims.len(), "one box axis per grid axis");
    let shape: Vec<usize> = axes.iter().map(|a| a.cells + 1).collect();
    let strides: Vec<usize> = shape
        .iter()
        .scan(1, |s, &n| {
            let here = *s;
            *s *= n;
            Some(here)
        })
        .collect();
    let mut diff = vec![0i64; shape.iter().product()];
    for b in boxes {
        let ranges: Vec<(usize, usize)> = axes
            .iter()
            .zip(dims)
            .map(|(axis, &d)| axis.covered(b[2 * d], b[2 * d + 1]))
            .collect();
        if ranges.iter().any(|(lo, hi)| lo >= hi) {
            continue;
        }
        // Inclusion–exclusion over the 2^d corners.
        for corner in 0..1usize << axes.len() {
            let mut at = 0;
            let mut sign = 1;
            for (k, &(lo, hi)) in ranges.iter().enumerate() {
                if corner >> k & 1 == 1 {
                    at += hi * strides[k];
                    sign = -sign;
                } else {
                    at += lo * strides[k];
                }
            }
            diff[at] += sign;
        }
    }
    for (k, &n) in shape.iter().enumerate() {
        let stride = strides[k];
        for i in 0..diff.len() {
            if !(i / stride).is_multiple_of(n) {
                diff[i] += diff[i - stride];
            }
        }
    }
    // Drop the extra boundary cell of each axis.
    let cells: usize = axes.iter().map(|a| a.cells).product();
    let mut counts = Vec::with_capacity(cells);
    for flat in 0..cells {
        let mut at = 0;
        let mut rest = flat;
        for (k, axis) in axes.iter().enumerate() {
            at += (rest % axis.cells) * strides[k];
            rest /= axis.cells;
        }
        counts.push(diff[at].max(0) as u32);
    }
    Grid {
        axes: axes.to_vec(),
        counts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The direct count: every box against every cell, by interval
    /// overlap (a positive length in common, or a flat box inside the cell).
    fn brute(axes: &[Axis], dims: &[usize], boxes: &[[f64; 6]]) -> Vec<u32> {
        let cells: usize = axes.iter().map(|a| a.cells).product();
        (0..cells)
            .map(|flat| {
                let mut rest = flat;
                let spans: Vec<(f64, f64)> = axes
                    .iter()
                    .map(|a| {
                        let i = rest % a.cells;
                        rest /= a.cells;
                        let start = a.origin_m + i as f64 * a.cell_m;
                        (start, start + a.cell_m)
                    })
                    .collect();
                boxes
                    .iter()
                    .filter(|b| {
                        dims.iter().zip(&spans).all(|(&d, &(start, end))| {
                            let (lo, hi) = (b[2 * d], b[2 * d + 1]);
                            hi.min(end) - lo.max(start) > 0.0
                                || (lo == hi && start <= lo && lo < end)
                        })
                    })
                    .count() as u32
            })
            .collect()
    }

    #[test]
    fn counts_equal_the_direct_count_in_two_and_three_dimensions() {
        // Bounds off the cell edges, where floor and a comparison could
        // round differently.
        let boxes = [
            [-0.312, 0.121, 0.013, 0.517, -0.207, 0.333],
            [0.051, 0.058, 0.107, 0.213, 0.003, 0.011], // thinner than a cell in x
            [0.131, 0.131, 0.273, 0.273, 0.057, 0.057], // a point
            [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0],          // past the grid
            [0.203, 0.397, 0.301, 0.353, 0.107, 0.893],
        ];
        let axes3 = [
            Axis::spanning(-0.4, 0.5, 0.05),
            Axis::spanning(0.0, 0.6, 0.04),
            Axis::spanning(-0.3, 0.4, 0.1),
        ];
        let grid = count(&axes3, &[0, 1, 2], boxes);
        assert_eq!(grid.counts, brute(&axes3, &[0, 1, 2], &boxes));
        let side = [axes3[2], axes3[1]];
        assert_eq!(
            count(&side, &[2, 1], boxes).counts,
            brute(&side, &[2, 1], &boxes)
        );
        // The big box covers every cell, so no count is below one.
        assert!(grid.counts.iter().all(|&c| c >= 1));
        assert!(grid.counts.iter().any(|&c| c >= 2));
    }

    #[test]
    fn a_box_covers_the_cells_it_overlaps() {
        // Cells of 0.125 m from -0.25 m (spanning adds a margin cell; the
        // numbers are exact in binary): [0, 0.375] overlaps three cells per
        // axis, a flat box one row of them.
        let axis = Axis::spanning(-0.125, 0.5, 0.125);
        assert_eq!(axis.origin_m, -0.25);
        let grid = count(&[axis, axis], &[0, 1], [[0.0, 0.375, 0.0, 0.375, 0.0, 0.0]]);
        assert_eq!(grid.counts.iter().sum::<u32>(), 9);
        assert_eq!(grid.cell_size(), 0.015625);
        assert_eq!(grid.support(1).iter().filter(|&&s| s).count(), 9);
        let flat = count(&[axis, axis], &[0, 1], [[0.0, 0.375, 0.1, 0.1, 0.0, 0.0]]);
        assert_eq!(flat.counts.iter().sum::<u32>(), 3);
    }
}
