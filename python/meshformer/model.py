"""The mesh transformer: meshes of 28 × 28 images in one batched forward pass.

>>> import numpy as np
>>> from meshformer import model
>>> img = np.zeros((28, 28)); img[6:22, 11:17] = 1.0
>>> meshes = model.predict(img[None])
>>> len(meshes), meshes[0]["vertices"].shape
(1, (81, 2))
"""

from __future__ import annotations

import os

import numpy as np

from . import _check, _core


def predict(images, model: str | os.PathLike | None = None) -> list:
    """The model's meshes of ``(B, 28, 28)`` images in [0, 1]: a list of dicts of
    ``vertices`` (NDC), ``faces`` (the visible faces), ``all_faces`` (every Delaunay face)
    and ``s_surf`` (each Delaunay face's surface score). ``model`` is ``"small"`` (the
    shipped model, the default) or a model file's path."""
    im = _check.floats("images", images, 3)
    if im.shape[1:] != (28, 28) or im.shape[0] < 1:
        raise ValueError(f"images must be (B, 28, 28) with B ≥ 1, not {im.shape}")
    return _core.predict(im, None if model is None else os.fspath(model))
