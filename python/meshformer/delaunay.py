"""The Delaunay triangulation and the differentiable face scores (paper §3.1, eq. 1–6).

``face_scores`` returns, for the candidate triangles of a point set, the inclusion score
``s_triag`` (a signed length: > 0 for Delaunay triangles), the surface score
``s_surf = S_jk + S_kl + S_lj`` and the face score ``s = min(s_triag/τ, s_surf)``.

>>> import numpy as np
>>> from meshformer import delaunay
>>> p = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]])
>>> delaunay.triangulate(p).shape
(2, 3)
>>> r = delaunay.face_scores(p, np.ones((4, 4)), flips=True, k=3)
>>> int((r["s_triag"] > 0).sum()), len(r["triangles"])
(2, 4)
"""

from __future__ import annotations

import numpy as np

from . import _check, _core

#: τ and K of the training recipe.
TAU = 1e-2
K = 8


def _points(points):
    p = _check.floats("points", points, 2, last=2)
    if p.shape[0] < 3:
        raise ValueError(f"points must hold at least 3 points to triangulate, not {p.shape[0]}")
    return p


def triangulate(points) -> np.ndarray:
    """Delaunay faces ``(F, 3)`` (int64, counter-clockwise in the coordinates as given) of
    points ``(V, 2)``."""
    return _core.triangulate(_points(points))


def _args(points, surface, k):
    p = _points(points)
    s = _check.floats("surface", surface, 2)
    if s.shape != (p.shape[0], p.shape[0]):
        raise ValueError(f"surface must be (V, V) = {(p.shape[0], p.shape[0])}, not {s.shape}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be an int ≥ 1, not {k!r}")
    return p, s, int(k)


def face_scores(points, surface, flips: bool = False, k: int = K, tau: float = TAU) -> dict:
    """Scores of the candidate triangles (the Delaunay faces, and with ``flips`` the
    triangles of each flipped interior edge): a dict of ``triangles`` (T, 3) and
    ``s_triag``, ``s_surf``, ``s`` (T,)."""
    p, s, k = _args(points, surface, k)
    return _core.face_scores(p, s, bool(flips), k, _check.positive("tau", tau))


def face_scores_backward(points, surface, grad, flips: bool = False, k: int = K,
                         tau: float = TAU):
    """``(∂L/∂points (V, 2), ∂L/∂surface (V, V))`` from ``grad = ∂L/∂s (T,)``."""
    p, s, k = _args(points, surface, k)
    g = _check.floats("grad", grad, 1)
    return _core.face_scores_backward(p, s, g, bool(flips), k, _check.positive("tau", tau))
