"""3x3 determinant and solve in closed form: a control step needs a few, and numpy's per-call
overhead is larger than the arithmetic. loop.c has the same formulas, term for term."""

from __future__ import annotations

import numpy as np

__all__ = ["det3", "solve3"]


def det3(A: np.ndarray) -> float:
    """Determinant of one 3x3 matrix."""
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def solve3(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x (3,) with A x = y, by the adjugate; ``numpy.linalg.LinAlgError`` if A is singular."""
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    y0, y1, y2 = y.tolist()
    c00, c01, c02 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * c00 + b * c01 + c * c02
    if det == 0.0 or det != det:
        raise np.linalg.LinAlgError("singular matrix")
    x0 = (c00 * y0 + (c * h - b * i) * y1 + (b * f - c * e) * y2) / det
    x1 = (c01 * y0 + (a * i - c * g) * y1 + (c * d - a * f) * y2) / det
    x2 = (c02 * y0 + (b * g - a * h) * y1 + (a * e - b * d) * y2) / det
    return np.array([x0, x1, x2])
