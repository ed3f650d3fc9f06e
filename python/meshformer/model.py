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
    ``vertices`` (NDC, as the network predicts them) and ``faces`` (the visible faces: the
    model file's ``min_feature`` filter and ``smooth_boundary`` steps are applied by
    ``mesh_image``, not here),
    ``all_faces`` (every Delaunay face) and ``s_surf`` (each Delaunay face's surface
    score). ``model`` is a built-in model (``"small"``, the default, ``"fine"``,
    ``"fine33"`` or ``"fine33-2h"``) or a model file's path."""
    im = _check.floats("images", images, 3)
    if im.shape[1:] != (28, 28) or im.shape[0] < 1:
        raise ValueError(f"images must be (B, 28, 28) with B ≥ 1, not {im.shape}")
    return _core.predict(im, None if model is None else os.fspath(model))


def train(out: str | os.PathLike, *, resume: bool = False, force: bool = False,
          preset: str | None = None, steps: int | None = None, batch: int | None = None,
          train_n: int | None = None, lr: float | None = None, seed: int | None = None,
          side: int | None = None, window: int | None = None, view: int | None = None,
          init_from: str | os.PathLike | None = None, eval_every: int | None = None,
          eval_n: int | None = None, checkpoint_every: int | None = None,
          minutes: float | None = None, stop_after: int | None = None,
          threads: int | None = None, data: str | os.PathLike | None = None,
          warmup: int | None = None, quality: float | None = None, sigma: float | None = None,
          target: str | None = None, render: int | None = None,
          hole_weight: float | None = None, centre_weight: float | None = None) -> dict:
    """Trains (or resumes) a run in directory ``out`` exactly as ``meshformer train`` does:
    ``checkpoint.safetensors``, ``metrics.jsonl`` and ``curve.png`` are written there; a
    directory that holds a run is refused unless ``resume`` (continue it exactly; a changed
    definition is refused by name) or ``force`` (start over). Arguments left ``None`` take
    the recipe's value (or the run's, on resume). Ctrl-C stops at the end of the step with a
    checkpoint. Returns ``{"end": "finished" | "stopped" | "interrupted" |
    "already_complete", "step": int, "checkpoint": str | None}``. ``view`` is the side the
    encoder reads the 28 × 28 view at: 28, or 56 (upsampled); ``render`` the side the loss
    renders at (twice the view unless given). ``warmup``, ``quality`` (λ), ``sigma`` (γ_d)
    ``target`` (``"grey"``, ``"binary"``, ``"pixels"`` or ``"centred"``) and
    ``hole_weight`` (the extra weight of paper inside the digits' holes, ≥ 0) and
    ``centre_weight`` (the weight of each view centre's face against its pixel, ≥ 0) are
    the flags of the same names."""
    if view is not None and view not in (28, 56):
        raise ValueError(f"view must be None, 28 or 56, not {view!r}")
    if render is not None and (isinstance(render, bool) or not isinstance(render, int)
                               or not 8 <= render <= 512):
        raise ValueError(f"render must be None or an int from 8 to 512, not {render!r}")
    if resume and force:
        raise ValueError("resume and force exclude each other")
    mode = "resume" if resume else "restart" if force else "new"
    return _core.train(os.fspath(out), mode, preset, steps, batch, train_n, lr, seed, side,
                       window, None if init_from is None else os.fspath(init_from), eval_every,
                       eval_n, checkpoint_every, minutes, stop_after, threads,
                       None if data is None else os.fspath(data), view, warmup, quality, sigma,
                       target, render, hole_weight, centre_weight)
