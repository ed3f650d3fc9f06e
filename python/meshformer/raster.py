"""The soft silhouette rasterizer (paper eq. 7–9), its backward, the soft IoU, the two fused
(the training loss's silhouette IoU) and the exact coverage mask, over numpy arrays.

Coordinates are NDC: x right, y down, the image covering ``[-1, 1]²``; pixel ``(r, c)`` of an
``H × W`` image is centred at ``(-1 + (2c + 1)/W, -1 + (2r + 1)/H)``. Vertices are float64
(float32 is converted); faces are integer vertex triples of either orientation.

>>> import numpy as np
>>> from meshformer import raster
>>> v = np.array([[[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]]])
>>> f = np.array([[[0, 1, 2]]])
>>> img = raster.soft_silhouette(v, f, np.array([[4.0]]), 16, 16)
>>> img.shape, bool(img[0, 8, 8] > 0.9), bool(img[0, 0, 0] < 1e-3)
((1, 16, 16), True, True)
"""

from __future__ import annotations

import numpy as np

from . import _check, _core

#: Distance temperature γ_d and culling threshold ε of the training recipe.
SIGMA = 1e-2
EPSILON = 1e-4


def _batch(vertices, faces, logits):
    v = _check.floats("vertices", vertices, 3, last=2)
    f = faces
    if isinstance(f, np.ndarray) and f.ndim == 2:
        f = f[None]
    f = _check.faces("faces", f, 3, v.shape[1])
    lg = _check.floats("logits", logits, 2)
    if f.shape[0] not in (1, v.shape[0]):
        raise ValueError(f"faces has {f.shape[0]} meshes for a batch of {v.shape[0]}: give one per item or one shared")
    if lg.shape != (v.shape[0], f.shape[1]):
        raise ValueError(f"logits must be (B, F) = {(v.shape[0], f.shape[1])}, not {lg.shape}")
    return v, f, lg


def _limit(max_faces):
    if max_faces is None:
        return None
    if isinstance(max_faces, bool) or not isinstance(max_faces, (int, np.integer)) or max_faces < 1:
        raise ValueError(f"max_faces must be None or an int ≥ 1, not {max_faces!r}")
    return int(max_faces)


def soft_silhouette(vertices, faces, logits, height: int, width: int, sigma: float = SIGMA,
                    epsilon: float = EPSILON, max_faces: int | None = None) -> np.ndarray:
    """Soft silhouettes ``(B, H, W)`` of a batch: vertices ``(B, V, 2)``, faces ``(B, F, 3)``
    or ``(F, 3)`` shared by every item, one gate logit per face ``(B, F)``.

    ``sigma`` is the distance temperature, ``epsilon`` the culling threshold (0: no culling),
    ``max_faces`` the per-pixel face limit (keeping the largest α). An empty mesh (``F = 0``)
    renders zeros. Items run in parallel over the cores, with the GIL released.
    """
    v, f, lg = _batch(vertices, faces, logits)
    h, w = _check.side("height", height), _check.side("width", width)
    sigma = _check.positive("sigma", sigma)
    epsilon = _check.positive("epsilon", epsilon, allow_zero=True)
    return _core.soft_silhouette(v, f, lg, h, w, sigma, epsilon, _limit(max_faces))


def soft_silhouette_backward(vertices, faces, logits, grad, sigma: float = SIGMA,
                             epsilon: float = EPSILON, max_faces: int | None = None):
    """``(∂L/∂vertices (B, V, 2), ∂L/∂logits (B, F))`` from ``grad = ∂L/∂images (B, H, W)``."""
    v, f, lg = _batch(vertices, faces, logits)
    g = _check.floats("grad", grad, 3)
    if g.shape[0] != v.shape[0]:
        raise ValueError(f"grad has {g.shape[0]} images for a batch of {v.shape[0]}")
    sigma = _check.positive("sigma", sigma)
    epsilon = _check.positive("epsilon", epsilon, allow_zero=True)
    return _core.soft_silhouette_backward(v, f, lg, g, sigma, epsilon, _limit(max_faces))


def _images(pred, target):
    p = _check.floats("pred", pred, None)
    t = _check.floats("target", target, None)
    _check.same_shape("pred", p, "target", t)
    if p.ndim < 2:
        raise ValueError(f"pred must be (B, ...) with one image per row, not shape {p.shape}")
    return p.reshape(p.shape[0], -1), t.reshape(t.shape[0], -1)


def soft_iou(pred, target) -> np.ndarray:
    """Soft IoU ``Σ pt / Σ (p + t − pt)`` of each image of a batch ``(B, ...)``: ``(B,)``."""
    p, t = _images(pred, target)
    return _core.soft_iou(p, t)


def soft_iou_backward(pred, target, grad) -> np.ndarray:
    """``∂L/∂pred`` (the shape of ``pred``) from ``grad = ∂L/∂IoU`` ``(B,)``."""
    p, t = _images(pred, target)
    g = _check.floats("grad", grad, 1)
    if g.shape[0] != p.shape[0]:
        raise ValueError(f"grad has {g.shape[0]} values for a batch of {p.shape[0]}")
    return _core.soft_iou_backward(p, t, g).reshape(np.shape(pred))


def _targets(target, batch: int) -> np.ndarray:
    t = target
    if isinstance(t, np.ndarray) and t.ndim == 2:
        t = t[None]
    t = _check.floats("target", t, 3)
    if t.shape[0] not in (1, batch):
        raise ValueError(f"target has {t.shape[0]} images for a batch of {batch}: give one per item or one shared")
    _check.side("target's height", t.shape[1])
    _check.side("target's width", t.shape[2])
    return t


def silhouette_iou(vertices, faces, logits, target, sigma: float = SIGMA,
                   epsilon: float = EPSILON, max_faces: int | None = None) -> np.ndarray:
    """Soft IoU ``(B,)`` of each item's soft silhouette against its target, in one call:
    ``soft_iou(soft_silhouette(...), target)`` without the images leaving Rust. ``target``
    is ``(B, H, W)``, or ``(H, W)`` / ``(1, H, W)`` shared by the batch; its size is the
    image size.

    >>> import numpy as np
    >>> from meshformer import raster
    >>> v = np.array([[[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]]])
    >>> f, lg, t = np.array([[0, 1, 2]]), np.array([[4.0]]), np.ones((16, 16))
    >>> one = raster.silhouette_iou(v, f, lg, t)
    >>> two = raster.soft_iou(raster.soft_silhouette(v, f, lg, 16, 16), t[None])
    >>> bool(np.allclose(one, two, rtol=0, atol=1e-15))
    True
    """
    v, f, lg = _batch(vertices, faces, logits)
    t = _targets(target, v.shape[0])
    sigma = _check.positive("sigma", sigma)
    epsilon = _check.positive("epsilon", epsilon, allow_zero=True)
    return _core.silhouette_iou(v, f, lg, t, sigma, epsilon, _limit(max_faces))


def silhouette_iou_backward(vertices, faces, logits, target, grad, sigma: float = SIGMA,
                            epsilon: float = EPSILON, max_faces: int | None = None):
    """``(∂L/∂vertices (B, V, 2), ∂L/∂logits (B, F))`` of :func:`silhouette_iou` from
    ``grad = ∂L/∂IoU`` ``(B,)``."""
    v, f, lg = _batch(vertices, faces, logits)
    t = _targets(target, v.shape[0])
    g = _check.floats("grad", grad, 1)
    if g.shape[0] != v.shape[0]:
        raise ValueError(f"grad has {g.shape[0]} values for a batch of {v.shape[0]}")
    sigma = _check.positive("sigma", sigma)
    epsilon = _check.positive("epsilon", epsilon, allow_zero=True)
    return _core.silhouette_iou_backward(v, f, lg, t, g, sigma, epsilon, _limit(max_faces))


def hard_mask(vertices, faces, height: int, width: int) -> np.ndarray:
    """Which pixel centres of an ``(H, W)`` image the mesh covers: bool ``(H, W)``."""
    v = _check.floats("vertices", vertices, 2, last=2)
    f = _check.faces("faces", faces, 2, v.shape[0])
    return _core.hard_mask(v, f, _check.side("height", height), _check.side("width", width))
