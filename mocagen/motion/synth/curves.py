"""Smooth time curves the generators blend motion with: ``t`` (T,) seconds (or a 0..1
parameter) in, (T,) weights or (T, 3) values out."""

from __future__ import annotations

import numpy as np


def ease(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smoothstep from 0 (t <= t0) to 1 (t >= t1)."""
    s = np.clip((t - t0) / max(t1 - t0, 1e-9), 0.0, 1.0)
    return s * s * (3 - 2 * s)


def bump(t: np.ndarray, t0: float, t1: float, t2: float, t3: float) -> np.ndarray:
    """0 -> 1 over [t0, t1], hold, 1 -> 0 over [t2, t3]."""
    return ease(t, t0, t1) * (1 - ease(t, t2, t3))


def keys(s: np.ndarray, at: list[float], values: list[np.ndarray]) -> np.ndarray:
    """Eased piecewise interpolation of ``values`` (each (3,)) at parameters ``at`` -> (T, 3)."""
    v = np.asarray(values, np.float64)
    i = np.clip(np.searchsorted(at, s, side="right") - 1, 0, len(at) - 2)
    a = np.asarray(at)
    f = ease(s, 0.0, 1.0) if len(at) == 2 else ease((s - a[i]) / (a[i + 1] - a[i]), 0.0, 1.0)
    return v[i] + (v[i + 1] - v[i]) * f[:, None]
