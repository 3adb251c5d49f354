"""PCA shape space of rest-pose bodies (the SMPL-style beta space)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ShapeSpace:
    """mean (V, 3); dirs (B, V, 3) unit-variance directions (component * std);
    std (B,) standard deviation of each component's coefficient in metres-of-vector-norm."""

    mean: np.ndarray
    dirs: np.ndarray
    std: np.ndarray

    def project(self, vertices: np.ndarray, n: int | None = None, chunk: int = 256) -> np.ndarray:
        """(N, V, 3) bodies -> (N, n) betas (least squares in the orthogonal basis), ``chunk``
        bodies at a time (the float64 copy of 2,781 bodies would be 0.9 GB)."""
        n = self.dirs.shape[0] if n is None else n
        D = self.dirs[:n].reshape(n, -1).astype(np.float64)
        out = np.empty((vertices.shape[0], n))
        for lo in range(0, vertices.shape[0], chunk):
            X = (vertices[lo : lo + chunk] - self.mean).reshape(-1, D.shape[1]).astype(np.float64)
            out[lo : lo + chunk] = X @ D.T
        return out / self.std[:n] ** 2

    def reconstruct(self, betas: np.ndarray) -> np.ndarray:
        """(N, n) -> (N, V, 3)."""
        n = betas.shape[1]
        return self.mean + np.tensordot(betas, self.dirs[:n], axes=1)


def align_bodies(vertices: np.ndarray, pelvis: np.ndarray) -> np.ndarray:
    """Translate each body so its lowest vertex is at y = 0 and its pelvis at x = z = 0.
    vertices (N, V, 3), pelvis (N, 3) -> (N, 3) offsets to add."""
    offset = -pelvis.copy()
    offset[:, 1] = -vertices[..., 1].min(axis=1)
    return offset


def fit_shape_space(vertices: np.ndarray, n_components: int = 50) -> ShapeSpace:
    """PCA of (N, V, 3) aligned rest bodies through the N x N Gram matrix (N << 3V)."""
    N, V, _ = vertices.shape
    mean = vertices.mean(axis=0, dtype=np.float64)
    X = (vertices.reshape(N, -1) - mean.reshape(1, -1)).astype(np.float64)
    gram = X @ X.T
    evals, evecs = np.linalg.eigh(gram)
    order = np.argsort(evals)[::-1][:n_components]
    evals, evecs = np.maximum(evals[order], 1e-30), evecs[:, order]
    comps = (X.T @ evecs) / np.sqrt(evals)  # (3V, B) orthonormal columns
    comps *= np.sign(comps[np.abs(comps).argmax(axis=0), np.arange(comps.shape[1])])  # deterministic sign
    std = np.sqrt(evals / max(N - 1, 1))
    dirs = (comps * std).T.reshape(-1, V, 3)
    return ShapeSpace(mean=mean.astype(np.float32), dirs=dirs.astype(np.float32), std=std.astype(np.float32))


def reconstruction_rmse_mm(space: ShapeSpace, vertices: np.ndarray, n: int) -> float:
    """Per-vertex RMSE (mm, Euclidean distance, over all vertices of all bodies) of
    reconstructing (N, V, 3) bodies with the first n components."""
    rec = space.reconstruct(space.project(vertices, n))
    return float(np.sqrt(np.mean(np.sum((rec - vertices) ** 2, axis=-1))) * 1000.0)
