"""Gaussian RBF networks (48) with the node layout of §5 (the reading of docs/paper-notes.md)."""

from __future__ import annotations

import numpy as np

__all__ = ["rbf_features", "grid_centres"]


def grid_centres(ranges: list[tuple[float, float]], counts: list[int]) -> np.ndarray:
    """Centres evenly spaced on a box, endpoints included: ``(prod(counts), len(ranges))``."""
    axes = [np.linspace(lo, hi, n) for (lo, hi), n in zip(ranges, counts, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def rbf_features(Z: np.ndarray, centres: np.ndarray, width: float, *, factor: float = 1.0) -> np.ndarray:
    """``s_j(Z) = exp(-‖Z - c_j‖² / (factor · w²))`` for ``Z`` (N, d), ``centres`` (m, d): (N, m).

    ``factor`` is 1 (the default reading) or 2 (the other convention the paper leaves open).
    """
    d2 = ((Z[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
    return np.exp(-d2 / (factor * width * width))
