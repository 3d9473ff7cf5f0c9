//! The Fréchet distance between two sets of feature vectors, in f64:
//! ‖μ₁ − μ₂‖² + tr Σ₁ + tr Σ₂ − 2 tr (Σ₁Σ₂)^½, with unbiased (N − 1)
//! covariances as `np.cov` computes them.
//!
//! The public implementations (Trimodal, BEAT, EMAGE, DiffSHEG, all from
//! pytorch-fid) take the trace of `scipy.linalg.sqrtm(Σ₁Σ₂)`. The
//! eigenvalues of Σ₁Σ₂ are those of the symmetric positive semi-definite
//! S = Σ₁^½ Σ₂ Σ₁^½, so the trace is Σ √λᵢ(S), which is the sum of the
//! singular values of Σ₂^½ Σ₁^½: two symmetric eigendecompositions (the
//! roots, negative round-off eigenvalues clamped to 0) and one SVD instead
//! of a general matrix square root. For identical sets the result is 0 to
//! round-off (it can come out a hair below, as sqrtm's can).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// Why a distance cannot be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DistanceError {
    #[error("the {which} set has {rows} feature vectors; a covariance needs at least 2")]
    TooFew { which: &'static str, rows: usize },
    #[error("the {which} set's vector {row} has {found} values, the first has {wanted}")]
    Ragged {
        which: &'static str,
        row: usize,
        found: usize,
        wanted: usize,
    },
    #[error("the two sets have {a}- and {b}-dimensional features")]
    Dimensions { a: usize, b: usize },
    #[error("the {which} set holds a non-finite value")]
    NonFinite { which: &'static str },
}

/// Mean and unbiased covariance of a feature set.
#[derive(Clone, Debug)]
pub struct Gaussian {
    pub mean: DVector<f64>,
    pub covariance: DMatrix<f64>,
}

impl Gaussian {
    /// Fitted to `rows` (one feature vector each); `which` names the set in
    /// errors.
    pub fn fit(rows: &[Vec<f64>], which: &'static str) -> Result<Gaussian, DistanceError> {
        if rows.len() < 2 {
            return Err(DistanceError::TooFew {
                which,
                rows: rows.len(),
            });
        }
        let dim = rows[0].len();
        for (row, v) in rows.iter().enumerate() {
            if v.len() != dim {
                return Err(DistanceError::Ragged {
                    which,
                    row,
                    found: v.len(),
                    wanted: dim,
                });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(DistanceError::NonFinite { which });
            }
        }
        let n = rows.len() as f64;
        let mut mean = DVector::zeros(dim);
        for v in rows {
            mean += DVector::from_column_slice(v);
        }
        mean /= n;
        let mut covariance = DMatrix::zeros(dim, dim);
        for v in rows {
            let d = DVector::from_column_slice(v) - &mean;
            covariance.ger(1.0, &d, &d, 1.0);
        }
        covariance /= n - 1.0;
        Ok(Gaussian { mean, covariance })
    }
}

/// The Fréchet distance between the Gaussians fitted to `a` and `b`.
pub fn frechet_distance(a: &[Vec<f64>], b: &[Vec<f64>]) -> Result<f64, DistanceError> {
    let a = Gaussian::fit(a, "first")?;
    let b = Gaussian::fit(b, "second")?;
    between(&a, &b)
}

/// The Fréchet distance between two Gaussians.
pub fn between(a: &Gaussian, b: &Gaussian) -> Result<f64, DistanceError> {
    if a.mean.len() != b.mean.len() {
        return Err(DistanceError::Dimensions {
            a: a.mean.len(),
            b: b.mean.len(),
        });
    }
    let mean_term = (&a.mean - &b.mean).norm_squared();
    // tr (Σ₁^½ Σ₂ Σ₁^½)^½ is the sum of the singular values of Σ₂^½ Σ₁^½
    // (M Mᵀ = Σ₂^½ Σ₁ Σ₂^½ has the same eigenvalues). Taking them from the
    // product of the roots, not as square roots of the eigenvalues of
    // Σ₁^½ Σ₂ Σ₁^½, keeps the small ones accurate: an eigenvalue error δ
    // would become √δ.
    let product = psd_sqrt(&b.covariance) * psd_sqrt(&a.covariance);
    let trace_root: f64 = product.singular_values().iter().sum();
    Ok(mean_term + a.covariance.trace() + b.covariance.trace() - 2.0 * trace_root)
}

/// The symmetric square root of a positive semi-definite matrix (negative
/// round-off eigenvalues clamped to 0).
fn psd_sqrt(m: &DMatrix<f64>) -> DMatrix<f64> {
    let eigen = SymmetricEigen::new(m.clone());
    let roots = eigen.eigenvalues.map(|l| l.max(0.0).sqrt());
    &eigen.eigenvectors * DMatrix::from_diagonal(&roots) * eigen.eigenvectors.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestadapt_dataset::rng::Rng;

    /// The research notes' test vector (§1.5): scipy's sqrtm route gives
    /// 1.1717355559 (to the 10 digits printed there).
    fn research_sets() -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let value = |i: usize, j: usize, f: f64, g: f64, shift: f64| {
            let (i, j) = (i as f64, j as f64);
            (f * i + g * j).sin() + 0.1 * (0.7 * i * j / 8.0).cos() + 0.01 * j + shift
        };
        let a = (0..200)
            .map(|i| (0..8).map(|j| value(i, j, 0.37, 1.3, 0.0)).collect())
            .collect();
        let b = (0..150)
            .map(|i| (0..8).map(|j| value(i, j, 0.41, 1.1, 0.2)).collect())
            .collect();
        (a, b)
    }

    #[test]
    fn the_research_test_vector_gives_scipys_value() {
        let (a, b) = research_sets();
        let d = frechet_distance(&a, &b).unwrap();
        assert!((d - 1.1717355559).abs() < 1e-9, "{d}");
        // Symmetric.
        assert!((frechet_distance(&b, &a).unwrap() - d).abs() < 1e-12);
    }

    #[test]
    fn identical_sets_are_at_distance_zero() {
        let (a, _) = research_sets();
        let d = frechet_distance(&a, &a).unwrap();
        assert!(d.abs() < 1e-9, "{d}");
    }

    /// Two fitted Gaussians against the closed form: with diagonal
    /// covariances the trace term is Σ √(σ₁ᵢ² σ₂ᵢ²).
    #[test]
    fn gaussian_pairs_match_the_closed_form() {
        let mut rng = Rng::new(3);
        let draw = |rng: &mut Rng, n: usize, mean: [f64; 3], sd: [f64; 3]| -> Vec<Vec<f64>> {
            (0..n)
                .map(|_| {
                    let z = rng.normals(3);
                    (0..3).map(|k| mean[k] + sd[k] * z[k] as f64).collect()
                })
                .collect()
        };
        let a = draw(&mut rng, 4000, [0.0, 1.0, -2.0], [1.0, 0.5, 2.0]);
        let b = draw(&mut rng, 3000, [0.5, 1.0, -1.0], [2.0, 0.5, 1.0]);
        let (ga, gb) = (
            Gaussian::fit(&a, "a").unwrap(),
            Gaussian::fit(&b, "b").unwrap(),
        );
        // The closed form on the fitted moments, which are diagonal only
        // approximately: the exact value for the general case is checked
        // against a diagonal pair built directly below.
        let direct = between(&ga, &gb).unwrap();
        let expected =
            0.25 + 1.0 + (1.0 + 0.25 + 4.0) + (4.0 + 0.25 + 1.0) - 2.0 * (2.0 + 0.25 + 2.0);
        // Sampling error of 3-4 thousand draws: a few per cent.
        assert!((direct - expected).abs() < 0.15, "{direct} vs {expected}");

        let diagonal = |mean: [f64; 3], var: [f64; 3]| Gaussian {
            mean: DVector::from_column_slice(&mean),
            covariance: DMatrix::from_diagonal(&DVector::from_column_slice(&var)),
        };
        let p = diagonal([0.0, 1.0, -2.0], [1.0, 0.25, 4.0]);
        let q = diagonal([0.5, 1.0, -1.0], [4.0, 0.25, 1.0]);
        assert!((between(&p, &q).unwrap() - expected).abs() < 1e-12);
        // A rotated pair: the distance does not depend on the basis.
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        let r = DMatrix::from_iterator(3, 3, r.iter().copied());
        let turn = |g: &Gaussian| Gaussian {
            mean: &r * &g.mean,
            covariance: &r * &g.covariance * r.transpose(),
        };
        assert!((between(&turn(&p), &turn(&q)).unwrap() - expected).abs() < 1e-12);
    }

    #[test]
    fn bad_sets_are_named() {
        let one = vec![vec![1.0, 2.0]];
        assert_eq!(
            frechet_distance(&one, &one),
            Err(DistanceError::TooFew {
                which: "first",
                rows: 1
            })
        );
        let ragged = vec![vec![1.0, 2.0], vec![1.0]];
        assert!(matches!(
            frechet_distance(&ragged, &ragged),
            Err(DistanceError::Ragged { row: 1, .. })
        ));
        let two = vec![vec![1.0, 2.0], vec![0.0, 1.0]];
        let three = vec![vec![1.0, 2.0, 3.0], vec![0.0, 1.0, 2.0]];
        assert_eq!(
            frechet_distance(&two, &three),
            Err(DistanceError::Dimensions { a: 2, b: 3 })
        );
        let nan = vec![vec![1.0, f64::NAN], vec![0.0, 1.0]];
        assert!(matches!(
            frechet_distance(&two, &nan),
            Err(DistanceError::NonFinite { which: "second" })
        ));
    }
}
