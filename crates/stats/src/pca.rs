//! Principal component analysis of motion frames (the PCA view of Fig. 2):
//! the covariance of a sample in f64, its symmetric eigendecomposition, and
//! the projection onto the leading components.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// A fitted PCA: the mean and the leading components (unit rows), with the
/// share of the variance each explains.
#[derive(Clone, Debug)]
pub struct Pca {
    pub mean: Vec<f64>,
    pub components: Vec<Vec<f64>>,
    pub explained: Vec<f64>,
}

impl Pca {
    /// Fits `keep` components to `rows` (each of the same length). The sign
    /// of each component is fixed so that its largest-magnitude entry is
    /// positive, so the same data always gives the same picture. `None` when
    /// there are fewer than two rows.
    pub fn fit(rows: &[&[f32]], keep: usize) -> Option<Pca> {
        let n = rows.len();
        let dim = rows.first()?.len();
        if n < 2 {
            return None;
        }
        let mut mean = vec![0.0; dim];
        for row in rows {
            for (m, &v) in mean.iter_mut().zip(row.iter()) {
                *m += f64::from(v);
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let centred = DMatrix::from_fn(n, dim, |r, c| f64::from(rows[r][c]) - mean[c]);
        let covariance = centred.tr_mul(&centred) / (n as f64 - 1.0);
        let eigen = SymmetricEigen::new(covariance);
        let mut order: Vec<usize> = (0..dim).collect();
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        let total: f64 = eigen.eigenvalues.iter().map(|v| v.max(0.0)).sum();
        let mut components = Vec::new();
        let mut explained = Vec::new();
        for &k in order.iter().take(keep) {
            let mut v: DVector<f64> = eigen.eigenvectors.column(k).into_owned();
            let largest = v.iter().copied().max_by(|a, b| a.abs().total_cmp(&b.abs()));
            if largest.is_some_and(|l| l < 0.0) {
                v = -v;
            }
            components.push(v.iter().copied().collect());
            explained.push(if total > 0.0 {
                eigen.eigenvalues[k].max(0.0) / total
            } else {
                0.0
            });
        }
        Some(Pca {
            mean,
            components,
            explained,
        })
    }

    /// The coordinates of `row` on the components.
    pub fn project(&self, row: &[f32]) -> Vec<f64> {
        self.components
            .iter()
            .map(|c| {
                c.iter()
                    .zip(row.iter().zip(&self.mean))
                    .map(|(w, (&x, m))| w * (f64::from(x) - m))
                    .sum()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_a_planted_direction_and_its_variance_share() {
        // Points t·u + s·w with t in ±3 and s in ±1 along orthogonal unit
        // vectors u and w: PC1 is ±u (sign fixed positive on its largest
        // entry), PC2 is ±w, and the shares are 9:1 of the total because
        // t and s take the same sequence of values scaled by 3 and 1. The
        // rows are f32 around 10, so 1e-6 is the rounding the data allows.
        let u = [0.6, 0.8, 0.0, 0.0];
        let w = [0.0, 0.0, -1.0, 0.0];
        let values = [-1.0, -0.5, 0.0, 0.5, 1.0];
        let mut rows = Vec::new();
        for &t in &values {
            for &s in &values {
                rows.push(
                    (0..4)
                        .map(|k| (3.0 * t * u[k] + s * w[k] + 10.0) as f32)
                        .collect::<Vec<f32>>(),
                );
            }
        }
        let refs: Vec<&[f32]> = rows.iter().map(|r| r.as_slice()).collect();
        let pca = Pca::fit(&refs, 2).unwrap();
        for (found, expected) in pca.components[0].iter().zip(u) {
            assert!((found - expected).abs() < 1e-6, "{:?}", pca.components[0]);
        }
        for (found, expected) in pca.components[1].iter().zip([0.0, 0.0, 1.0, 0.0]) {
            assert!((found - expected).abs() < 1e-6, "{:?}", pca.components[1]);
        }
        assert!((pca.explained[0] - 0.9).abs() < 1e-6);
        assert!((pca.explained[1] - 0.1).abs() < 1e-6);
        // The mean maps to the origin; a step along u to (3, 0).
        assert!(pca.project(&[10.0; 4]).iter().all(|c| c.abs() < 1e-6));
        let along: Vec<f32> = (0..4).map(|k| (10.0 + 3.0 * u[k]) as f32).collect();
        let p = pca.project(&along);
        assert!((p[0] - 3.0).abs() < 1e-5 && p[1].abs() < 1e-5, "{p:?}");
        assert!(Pca::fit(&refs[..1], 2).is_none());
    }
}
