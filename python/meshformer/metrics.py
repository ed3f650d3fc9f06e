"""Mesh quality: Knupp's shape metric ``f_shape = 4√3·A / Σ l²`` of each triangle (1 for an
equilateral triangle, 0 for a degenerate one) and its gradient.

>>> import numpy as np
>>> from meshformer import metrics
>>> v = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 3 ** 0.5 / 2]])
>>> round(float(metrics.knupp_shape(v, np.array([[0, 1, 2]]))[0]), 12)
1.0
"""

from __future__ import annotations

import numpy as np

from . import _check, _core


def knupp_shape(vertices, faces) -> np.ndarray:
    """``f_shape`` of each face ``(F,)`` of a mesh: vertices ``(V, 2)``, faces ``(F, 3)``."""
    v = _check.floats("vertices", vertices, 2, last=2)
    return _core.knupp_shape(v, _check.faces("faces", faces, 2, v.shape[0]))


def knupp_shape_backward(vertices, faces, grad) -> np.ndarray:
    """``∂L/∂vertices (V, 2)`` from ``grad = ∂L/∂f_shape (F,)``."""
    v = _check.floats("vertices", vertices, 2, last=2)
    f = _check.faces("faces", faces, 2, v.shape[0])
    g = _check.floats("grad", grad, 1)
    if g.shape[0] != f.shape[0]:
        raise ValueError(f"grad has {g.shape[0]} values for {f.shape[0]} faces")
    return _core.knupp_shape_backward(v, f, g)
