//! The cross-recording envelope analysis (paper §III-C): for every window,
//! the distance from its envelope to the nearest envelope of another
//! recording. Envelopes are points in the six-bound space; a k-d tree with a
//! recording filter answers each query in O(log n) on typical data, so
//! 400k windows take seconds, not the hours of the all-pairs search.

use rayon::prelude::*;

/// Points per leaf: below this a linear scan is faster than splitting.
const LEAF: usize = 16;

/// A k-d tree over six-dimensional points, each tagged with its group (the
/// recording), answering "nearest point of another group".
pub struct Tree<'a> {
    points: &'a [[f32; 6]],
    groups: &'a [u32],
    /// Point indices, arranged so every node's points are contiguous.
    order: Vec<u32>,
    nodes: Vec<Node>,
}

enum Node {
    Leaf {
        start: usize,
        end: usize,
    },
    Split {
        axis: usize,
        value: f32,
        below: usize,
        above: usize,
    },
}

impl<'a> Tree<'a> {
    /// Builds the tree; `groups[i]` is point i's group.
    pub fn new(points: &'a [[f32; 6]], groups: &'a [u32]) -> Tree<'a> {
        assert_eq!(points.len(), groups.len(), "one group per point");
        let mut tree = Tree {
            points,
            groups,
            order: (0..points.len() as u32).collect(),
            nodes: Vec::new(),
        };
        if !points.is_empty() {
            tree.split(0, points.len());
        }
        tree
    }

    /// Splits `order[start..end]` on its widest axis at the median, and
    /// returns the node's index.
    fn split(&mut self, start: usize, end: usize) -> usize {
        if end - start <= LEAF {
            self.nodes.push(Node::Leaf { start, end });
            return self.nodes.len() - 1;
        }
        let points = self.points;
        let slice = &mut self.order[start..end];
        let axis = (0..6)
            .max_by(|&a, &b| {
                spread(points, slice, a)
                    .partial_cmp(&spread(points, slice, b))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .unwrap_or(0);
        let middle = slice.len() / 2;
        slice.select_nth_unstable_by(middle, |&i, &j| {
            points[i as usize][axis].total_cmp(&points[j as usize][axis])
        });
        let value = points[slice[middle] as usize][axis];
        let me = self.nodes.len();
        self.nodes.push(Node::Leaf { start, end });
        let below = self.split(start, start + middle);
        let above = self.split(start + middle, end);
        self.nodes[me] = Node::Split {
            axis,
            value,
            below,
            above,
        };
        me
    }

    /// The Euclidean distance from point `query` to the nearest point of
    /// another group, or `None` when every point is in its group.
    pub fn nearest_other(&self, query: usize) -> Option<f64> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = f64::INFINITY;
        self.search(0, query, &mut best);
        best.is_finite().then(|| best.sqrt())
    }

    /// Branch and bound: `best` is the smallest squared distance found.
    fn search(&self, node: usize, query: usize, best: &mut f64) {
        let q = &self.points[query];
        let group = self.groups[query];
        match self.nodes[node] {
            Node::Leaf { start, end } => {
                for &i in &self.order[start..end] {
                    let i = i as usize;
                    if self.groups[i] == group {
                        continue;
                    }
                    let d = squared(q, &self.points[i]);
                    if d < *best {
                        *best = d;
                    }
                }
            }
            Node::Split {
                axis,
                value,
                below,
                above,
            } => {
                let gap = f64::from(q[axis]) - f64::from(value);
                let (near, far) = if gap < 0.0 {
                    (below, above)
                } else {
                    (above, below)
                };
                self.search(near, query, best);
                if gap * gap < *best {
                    self.search(far, query, best);
                }
            }
        }
    }
}

fn spread(points: &[[f32; 6]], indices: &[u32], axis: usize) -> f32 {
    let (mut low, mut high) = (f32::INFINITY, f32::NEG_INFINITY);
    for &i in indices {
        let v = points[i as usize][axis];
        low = low.min(v);
        high = high.max(v);
    }
    high - low
}

fn squared(a: &[f32; 6], b: &[f32; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = f64::from(x) - f64::from(y);
            d * d
        })
        .sum()
}

/// For every point, the distance to the nearest point of another group
/// (in the points' units), in parallel.
pub fn nearest_other_all(points: &[[f32; 6]], groups: &[u32]) -> Vec<Option<f64>> {
    let tree = Tree::new(points, groups);
    (0..points.len())
        .into_par_iter()
        .map(|i| tree.nearest_other(i))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (SplitMix64), so the test needs no
    /// RNG crate.
    fn random(seed: &mut u64) -> f32 {
        *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn brute(points: &[[f32; 6]], groups: &[u32], i: usize) -> Option<f64> {
        (0..points.len())
            .filter(|&j| groups[j] != groups[i])
            .map(|j| squared(&points[i], &points[j]).sqrt())
            .min_by(|a, b| a.total_cmp(b))
    }

    #[test]
    fn agrees_with_the_all_pairs_search_on_clustered_points() {
        // Groups are tight clusters (like a recording's overlapping
        // windows), so the nearest point is nearly always of the same group
        // and the filter is what is tested.
        let mut seed = 7;
        let mut points = Vec::new();
        let mut groups = Vec::new();
        for g in 0..40u32 {
            let centre: [f32; 6] = std::array::from_fn(|_| random(&mut seed) * 4.0);
            for _ in 0..(5 + g as usize % 30) {
                points.push(std::array::from_fn(|k| {
                    centre[k] + random(&mut seed) * 0.05
                }));
                groups.push(g);
            }
        }
        let fast = nearest_other_all(&points, &groups);
        for (i, found) in fast.iter().enumerate() {
            let expected = brute(&points, &groups, i).unwrap();
            let found = found.unwrap();
            assert!(
                (found - expected).abs() < 1e-12,
                "{i}: {found} vs {expected}"
            );
        }
    }

    #[test]
    fn a_known_distance_and_a_lone_group() {
        // Two recordings: A at the origin (twice), B at (3, 4, 0, 0, 0, 0):
        // every nearest distance is 5.
        let points = [[0.0; 6], [0.0; 6], [3.0, 4.0, 0.0, 0.0, 0.0, 0.0]];
        let groups = [0, 0, 1];
        assert_eq!(nearest_other_all(&points, &groups), vec![Some(5.0); 3]);
        // One recording alone has no neighbour.
        assert_eq!(nearest_other_all(&points[..2], &groups[..2]), vec![None; 2]);
        assert!(nearest_other_all(&[], &[]).is_empty());
    }

    #[test]
    fn duplicate_points_split_cleanly() {
        // Many equal coordinates on the split axis must not recurse forever.
        let points = vec![[1.0; 6]; 1000];
        let groups: Vec<u32> = (0..1000).map(|i| i % 2).collect();
        assert!(nearest_other_all(&points, &groups)
            .iter()
            .all(|d| *d == Some(0.0)));
    }
}
