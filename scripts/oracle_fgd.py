"""The Fréchet distance as the public gesture-generation code computes it
(Trimodal's embedding_space_evaluator, itself from pytorch-fid): np.cov
covariances, scipy.linalg.sqrtm of their product, its real part.

Usage: python3 scripts/oracle_fgd.py SETS.json
SETS.json holds {"a": [[...], ...], "b": [[...], ...]} (rows = feature
vectors). Prints {"fgd": value, "scipy": version, "numpy": version}.
"""

import json
import sys

import numpy as np
import scipy
import scipy.linalg


def frechet(a, b, eps=1e-6):
    mu_a, mu_b = a.mean(axis=0), b.mean(axis=0)
    sigma_a = np.cov(a, rowvar=False)
    sigma_b = np.cov(b, rowvar=False)
    covmean, _ = scipy.linalg.sqrtm(sigma_a.dot(sigma_b), disp=False)
    if not np.isfinite(covmean).all():
        offset = np.eye(sigma_a.shape[0]) * eps
        covmean = scipy.linalg.sqrtm((sigma_a + offset).dot(sigma_b + offset))
    if np.iscomplexobj(covmean):
        if not np.allclose(np.diagonal(covmean).imag, 0, atol=1e-3):
            raise ValueError("imaginary component %g" % np.max(np.abs(covmean.imag)))
        covmean = covmean.real
    diff = mu_a - mu_b
    return float(diff.dot(diff) + np.trace(sigma_a) + np.trace(sigma_b) - 2 * np.trace(covmean))


def main():
    with open(sys.argv[1]) as f:
        sets = json.load(f)
    a = np.asarray(sets["a"], dtype=np.float64)
    b = np.asarray(sets["b"], dtype=np.float64)
    print(json.dumps({"fgd": frechet(a, b), "scipy": scipy.__version__, "numpy": np.__version__}))


if __name__ == "__main__":
    main()
