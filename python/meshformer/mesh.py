"""Meshing an image with one of the three meshers, as ``meshformer mesh`` does.

- ``"model"``: the learned mesh of the shipped model (or a model file), on the image's
  28 × 28 view, mapped back to its frame;
- ``"classical"``: a constrained Delaunay mesh of the ink's traced contours;
- ``"refined"``: the classical mesh with its boundary vertices moved onto the ink's edges.

>>> import numpy as np
>>> from meshformer import mesh_image
>>> img = np.zeros((28, 28)); img[6:22, 10:18] = 1.0
>>> m = mesh_image(img, "classical")
>>> m["iou"], m["faces"].shape[1]
(1.0, 3)
"""

from __future__ import annotations

import os

import numpy as np

from . import _check, _core

METHODS = ("model", "classical", "refined")


def mesh_image(image, method: str = "refined", *, max_vertices: int | None = None,
               min_angle: float | None = None, max_area: float | None = None,
               refined_sweeps: int | None = None, model: str | os.PathLike | None = None,
               tolerance: float | None = None, regions: bool = False,
               min_feature: int | None = None, smooth_boundary: int | None = None) -> dict:
    """Meshes an ``(H, W)`` image with values in [0, 1] (ink ≥ 0.5).

    Returns a dict of ``vertices`` (NDC, x right, y down, the image covering [-1, 1]²),
    ``vertices_px`` (pixels, origin at the top-left corner, pixel (r, c) centred at
    (c + 0.5, r + 0.5)), ``faces`` (F, 3) and the metrics of the command line's JSON:
    ``pixel_accuracy``, ``iou``, ``genus_match``, ``triangles``. ``model`` is a built-in
    model (``"small"``, the default, ``"fine"``, ``"fine33"`` or ``"fine33-2h"``) or a model file's path.
    ``tolerance`` (pixels, ≥ 0) lets the contours stray that far for fewer vertices (with
    ``regions``, the boundaries the regions share).
    ``min_feature`` (the model method) removes the predicted mesh's components, and fills
    its holes, that cover fewer than that many pixel centres of its 28 × 28 view (1: those
    no pixel shows; 0: every face as predicted; ``None``: the model's own, 2 for
    ``"fine33"`` and ``"fine33-2h"``, 0 for the others). ``smooth_boundary`` (the model method) is the number of
    steps of boundary smoothing after that: each vertex on two boundary edges moves half-way
    to the midpoint of its two boundary neighbours where no face turns over (0: the vertices
    as predicted; ``None``: the model's own, 1 for ``"fine33"`` and ``"fine33-2h"``, 0 for the others).
    With ``regions``, every distinct value of the image is a region (a label image; the
    classical and refined methods): the dict holds ``regions`` (each face's, from 1) and
    ``region_values`` (region k's value at k − 1) instead of the metrics. A colour label
    image is an ``(H, W, 3)`` or ``(H, W, 4)`` uint8 array (RGB or RGBA, as a picture file
    holds it): every distinct colour is a region, two colours of one grey level too,
    ordered by their ink and then their RGBA, and ``region_colours`` ``(K, 4)`` gives each
    region's colour.

    >>> rgb = np.full((10, 12, 3), 255, np.uint8)
    >>> rgb[2:8, 2:6] = (212, 0, 0); rgb[2:8, 6:10] = (0, 61, 20)  # one grey level
    >>> m = mesh_image(rgb, "classical", regions=True)
    >>> m["region_colours"].tolist()
    [[255, 255, 255, 255], [0, 61, 20, 255], [212, 0, 0, 255]]

    >>> labels = np.zeros((12, 16)); labels[:, 8:] = 0.5; labels[4:8, 2:6] = 1.0
    >>> m = mesh_image(labels, "classical", regions=True)
    >>> sorted(set(m["regions"].tolist())), m["region_values"].tolist()
    ([1, 2, 3], [0.0, 0.5, 1.0])
    """
    colours = None
    if isinstance(image, np.ndarray) and image.ndim == 3:
        colours = _colours(image, regions)
        im = None
    else:
        im = _check.floats("image", image, 2)
    shape = (colours if im is None else im).shape
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    if min(shape[:2]) < 1:
        raise ValueError(f"image must have at least one pixel, not shape {shape}")
    if max_vertices is not None and (not isinstance(max_vertices, (int, np.integer)) or max_vertices < 3):
        raise ValueError(f"max_vertices must be None or an int ≥ 3, not {max_vertices!r}")
    if min_angle is not None:
        min_angle = _check.positive("min_angle", min_angle, allow_zero=True)
    if max_area is not None:
        max_area = _check.positive("max_area", max_area)
    if refined_sweeps is not None and (not isinstance(refined_sweeps, (int, np.integer)) or refined_sweeps < 0):
        raise ValueError(f"refined_sweeps must be None or an int ≥ 0, not {refined_sweeps!r}")
    if tolerance is not None:
        tolerance = _check.positive("tolerance", tolerance, allow_zero=True)
    if min_feature is not None and (isinstance(min_feature, bool)
                                    or not isinstance(min_feature, (int, np.integer))
                                    or min_feature < 0):
        raise ValueError(f"min_feature must be None or an int ≥ 0, not {min_feature!r}")
    if smooth_boundary is not None and (isinstance(smooth_boundary, bool)
                                        or not isinstance(smooth_boundary, (int, np.integer))
                                        or smooth_boundary < 0):
        raise ValueError(f"smooth_boundary must be None or an int ≥ 0, not {smooth_boundary!r}")
    if not isinstance(regions, bool):
        raise ValueError(f"regions must be True or False, not {regions!r}")
    return _core.mesh_image(im, method, max_vertices, min_angle, max_area, refined_sweeps,
                            None if model is None else os.fspath(model), tolerance, regions,
                            min_feature, colours, smooth_boundary)


def _colours(image: np.ndarray, regions) -> np.ndarray:
    """A colour label image as contiguous (H, W, 4) uint8 RGBA."""
    if regions is not True:
        raise ValueError(f"a colour image (shape {image.shape}) is a label image: pass regions=True")
    if image.dtype != np.uint8:
        raise TypeError(f"a colour image must be uint8 (as a picture file holds it), not {image.dtype}")
    if image.shape[2] not in (3, 4):
        raise ValueError(f"a colour image must be (H, W, 3) or (H, W, 4), not shape {image.shape}")
    if image.shape[2] == 3:
        image = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=2)
    return np.ascontiguousarray(image)
