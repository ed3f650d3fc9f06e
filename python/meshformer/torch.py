"""meshformer's differentiable primitives as PyTorch operators (``torch.library.custom_op``),
each with a fake implementation for ``torch.compile`` and a backward that is the Rust
backward.

The ops run on the CPU, in float64 (float32 tensors are computed in float64 and returned
in float32); a CUDA tensor is a ``ValueError``. A float64, contiguous CPU tensor is read
without a copy.

>>> import torch
>>> from meshformer import torch as mt
>>> v = torch.tensor([[[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]]], dtype=torch.float64, requires_grad=True)
>>> f = torch.tensor([[0, 1, 2]])
>>> img = mt.soft_silhouette(v, f, torch.full((1, 1), 4.0, dtype=torch.float64), 16, 16)
>>> img.shape
torch.Size([1, 16, 16])
>>> img.sum().backward()
>>> v.grad.shape
torch.Size([1, 3, 2])
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor
from torch.utils._python_dispatch import _get_current_dispatch_mode

from . import _check, _core
from . import delaunay as _delaunay
from . import metrics as _metrics
from . import raster as _raster

__all__ = ["soft_silhouette", "soft_iou", "silhouette_iou", "knupp_shape", "face_scores"]


def _np(t: Tensor, name: str):
    if not isinstance(t, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, not {type(t).__name__}")
    if not t.is_cpu:
        raise ValueError(f"{name} is on {t.device}: meshformer's ops run on the CPU (move it with .cpu())")
    # numpy makes a strided tensor (an expanded target) contiguous: a torch copy would run
    # on torch's OpenMP threads, which then spin on the cores the Rust kernels need next.
    return np.ascontiguousarray(t.detach().numpy())


def _out(a, like: Tensor) -> Tensor:
    return torch.from_numpy(a).to(like.dtype)


def _limit(max_faces: int):
    return None if max_faces < 0 else max_faces


_function_mode_on = getattr(torch._C, "_is_torch_function_mode_enabled", lambda: False)


def _direct(*tensors) -> bool:
    """Whether a call may skip ``torch.library``'s dispatch (about 0.2 ms an op and its
    backward) and run the same forward and backward through a ``torch.autograd.Function``:
    in eager mode, on plain CPU tensors and parameters, with no dispatch or function mode
    (FakeTensorMode, ``opcheck``'s). Anywhere else the registered op runs. Both give the
    same values and gradients, bit for bit (test)."""
    return (all((type(t) is Tensor or type(t) is torch.nn.Parameter) and t.is_cpu
                for t in tensors)
            and not torch.compiler.is_compiling()
            and _get_current_dispatch_mode() is None
            and not _function_mode_on())


def _f64(t: Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().numpy(), dtype=np.float64)


def _i64(t: Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().numpy(), dtype=np.int64)


# The direct path's backward passes are handed the tensors their forward checked (autograd
# refuses to run one on a tensor changed since) and a gradient of the output's shape: only
# the gradient's values are checked (an image gradient's by the Rust core).

def _eager_autograd(forward, backward, saved, grads):
    """A ``torch.autograd.Function`` running ``forward(*inputs)`` and, from the inputs at
    positions ``saved`` and the output's gradient, ``backward(grad, *saved_inputs,
    *options)``, whose results are the gradients of the inputs at positions ``grads``;
    every input after the last saved tensor is an option passed to both."""
    class Direct(torch.autograd.Function):
        @staticmethod
        def forward(ctx, *inputs):
            ctx.save_for_backward(*(inputs[i] for i in saved))
            ctx.opts = inputs[max(saved) + 1:]
            ctx.count = len(inputs)
            return forward(*inputs)

        @staticmethod
        def backward(ctx, grad):
            out = backward(grad, *ctx.saved_tensors, *ctx.opts)
            out = out if isinstance(out, tuple) else (out,)
            result = [None] * ctx.count
            for i, g in zip(grads, out):
                result[i] = g
            return tuple(result)

    return Direct.apply


# --- soft silhouette -------------------------------------------------------------------

def _silhouette_impl(vertices: Tensor, faces: Tensor, logits: Tensor, height: int, width: int,
                     sigma: float, epsilon: float, max_faces: int) -> Tensor:
    img = _raster.soft_silhouette(_np(vertices, "vertices"), _np(faces, "faces"),
                                  _np(logits, "logits"), height, width, sigma, epsilon,
                                  _limit(max_faces))
    return _out(img, vertices)


_silhouette = torch.library.custom_op("meshformer::soft_silhouette", _silhouette_impl,
                                      mutates_args=())


@_silhouette.register_fake
def _(vertices, faces, logits, height, width, sigma, epsilon, max_faces):
    return vertices.new_empty((vertices.shape[0], height, width))


def _silhouette_backward_impl(grad: Tensor, vertices: Tensor, faces: Tensor, logits: Tensor,
                              sigma: float, epsilon: float,
                              max_faces: int) -> tuple[Tensor, Tensor]:
    dv, dl = _raster.soft_silhouette_backward(
        _np(vertices, "vertices"), _np(faces, "faces"), _np(logits, "logits"),
        _np(grad, "grad"), sigma, epsilon, _limit(max_faces))
    return _out(dv, vertices), _out(dl, logits)


_silhouette_backward = torch.library.custom_op("meshformer::soft_silhouette_backward",
                                               _silhouette_backward_impl, mutates_args=())


@_silhouette_backward.register_fake
def _(grad, vertices, faces, logits, sigma, epsilon, max_faces):
    return vertices.new_empty(vertices.shape), logits.new_empty(logits.shape)


def _silhouette_setup(ctx, inputs, output):
    vertices, faces, logits, _, _, sigma, epsilon, max_faces = inputs
    ctx.save_for_backward(vertices, faces, logits)
    ctx.opts = (sigma, epsilon, max_faces)


def _silhouette_grad(ctx, grad):
    vertices, faces, logits = ctx.saved_tensors
    dv, dl = _silhouette_backward(grad, vertices, faces, logits, *ctx.opts)
    return dv, None, dl, None, None, None, None, None


_silhouette.register_autograd(_silhouette_grad, setup_context=_silhouette_setup)


def _silhouette_direct_backward(grad, vertices, faces, logits, height, width, sigma, epsilon,
                                max_faces):
    dv, dl = _core.soft_silhouette_backward(_f64(vertices), _i64(faces), _f64(logits),
                                            _f64(grad), sigma, epsilon, _limit(max_faces))
    return _out(dv, vertices), _out(dl, logits)


_silhouette_direct = _eager_autograd(_silhouette_impl, _silhouette_direct_backward,
                                     saved=(0, 1, 2), grads=(0, 2))


def soft_silhouette(vertices: Tensor, faces: Tensor, logits: Tensor, height: int, width: int,
                    sigma: float = _raster.SIGMA, epsilon: float = _raster.EPSILON,
                    max_faces: int | None = None) -> Tensor:
    """Soft silhouettes ``[B, H, W]`` of vertices ``[B, V, 2]`` (NDC), faces ``[B, F, 3]``
    or ``[F, 3]`` shared by the batch (integers) and gate logits ``[B, F]``; differentiable
    in the vertices and the logits. See :func:`meshformer.raster.soft_silhouette`."""
    if isinstance(faces, Tensor) and faces.dim() == 2:
        faces = faces.unsqueeze(0)
    op = _silhouette_direct if _direct(vertices, faces, logits) else _silhouette
    return op(vertices, faces, logits, height, width, float(sigma), float(epsilon),
              -1 if max_faces is None else int(max_faces))


# --- soft IoU --------------------------------------------------------------------------

def _iou_impl(pred: Tensor, target: Tensor) -> Tensor:
    return _out(_raster.soft_iou(_np(pred, "pred"), _np(target, "target")), pred)


_iou = torch.library.custom_op("meshformer::soft_iou", _iou_impl, mutates_args=())


@_iou.register_fake
def _(pred, target):
    return pred.new_empty((pred.shape[0],))


def _iou_backward_impl(grad: Tensor, pred: Tensor, target: Tensor) -> Tensor:
    d = _raster.soft_iou_backward(_np(pred, "pred"), _np(target, "target"), _np(grad, "grad"))
    return _out(d, pred)


_iou_backward = torch.library.custom_op("meshformer::soft_iou_backward", _iou_backward_impl,
                                        mutates_args=())


@_iou_backward.register_fake
def _(grad, pred, target):
    return pred.new_empty(pred.shape)


def _save_inputs(ctx, inputs, output):
    ctx.save_for_backward(*inputs)


def _iou_grad(ctx, grad):
    pred, target = ctx.saved_tensors
    return _iou_backward(grad, pred, target), None


_iou.register_autograd(_iou_grad, setup_context=_save_inputs)
def _iou_direct_backward(grad, pred, target):
    p, t = _f64(pred), _f64(target)
    g = _check.floats("grad", _f64(grad), 1)
    d = _core.soft_iou_backward(p.reshape(p.shape[0], -1), t.reshape(t.shape[0], -1), g)
    return _out(d.reshape(p.shape), pred)


_iou_direct = _eager_autograd(_iou_impl, _iou_direct_backward, saved=(0, 1), grads=(0,))


def soft_iou(pred: Tensor, target: Tensor) -> Tensor:
    """Soft IoU ``[B]`` of images ``[B, ...]`` against targets of the same shape;
    differentiable in ``pred`` only (a ``target`` that requires grad is a ``ValueError``)."""
    if isinstance(target, Tensor) and target.requires_grad:
        raise ValueError("target requires grad, but soft_iou differentiates pred only: pass target.detach()")
    return (_iou_direct if _direct(pred, target) else _iou)(pred, target)


# --- the silhouette's soft IoU, fused ----------------------------------------------------

def _silhouette_iou_impl(vertices: Tensor, faces: Tensor, logits: Tensor, target: Tensor,
                         sigma: float, epsilon: float, max_faces: int) -> Tensor:
    iou = _raster.silhouette_iou(_np(vertices, "vertices"), _np(faces, "faces"),
                                 _np(logits, "logits"), _np(target, "target"), sigma, epsilon,
                                 _limit(max_faces))
    return _out(iou, vertices)


_silhouette_iou = torch.library.custom_op("meshformer::silhouette_iou", _silhouette_iou_impl,
                                          mutates_args=())


@_silhouette_iou.register_fake
def _(vertices, faces, logits, target, sigma, epsilon, max_faces):
    return vertices.new_empty((vertices.shape[0],))


def _silhouette_iou_backward_impl(grad: Tensor, vertices: Tensor, faces: Tensor,
                                  logits: Tensor, target: Tensor, sigma: float, epsilon: float,
                                  max_faces: int) -> tuple[Tensor, Tensor]:
    dv, dl = _raster.silhouette_iou_backward(
        _np(vertices, "vertices"), _np(faces, "faces"), _np(logits, "logits"),
        _np(target, "target"), _np(grad, "grad"), sigma, epsilon, _limit(max_faces))
    return _out(dv, vertices), _out(dl, logits)


_silhouette_iou_backward = torch.library.custom_op(
    "meshformer::silhouette_iou_backward", _silhouette_iou_backward_impl, mutates_args=())


@_silhouette_iou_backward.register_fake
def _(grad, vertices, faces, logits, target, sigma, epsilon, max_faces):
    return vertices.new_empty(vertices.shape), logits.new_empty(logits.shape)


def _silhouette_iou_setup(ctx, inputs, output):
    vertices, faces, logits, target, sigma, epsilon, max_faces = inputs
    ctx.save_for_backward(vertices, faces, logits, target)
    ctx.opts = (sigma, epsilon, max_faces)


def _silhouette_iou_grad(ctx, grad):
    vertices, faces, logits, target = ctx.saved_tensors
    dv, dl = _silhouette_iou_backward(grad, vertices, faces, logits, target, *ctx.opts)
    return dv, None, dl, None, None, None, None


_silhouette_iou.register_autograd(_silhouette_iou_grad, setup_context=_silhouette_iou_setup)
def _silhouette_iou_direct_backward(grad, vertices, faces, logits, target, sigma, epsilon,
                                    max_faces):
    dv, dl = _core.silhouette_iou_backward(_f64(vertices), _i64(faces), _f64(logits),
                                           _f64(target), _check.floats("grad", _f64(grad), 1),
                                           sigma, epsilon, _limit(max_faces))
    return _out(dv, vertices), _out(dl, logits)


_silhouette_iou_direct = _eager_autograd(_silhouette_iou_impl, _silhouette_iou_direct_backward,
                                         saved=(0, 1, 2, 3), grads=(0, 2))


def silhouette_iou(vertices: Tensor, faces: Tensor, logits: Tensor, target: Tensor,
                   sigma: float = _raster.SIGMA, epsilon: float = _raster.EPSILON,
                   max_faces: int | None = None) -> Tensor:
    """Soft IoU ``[B]`` of each item's soft silhouette against its target, fused:
    ``soft_iou(soft_silhouette(vertices, faces, logits, H, W, ...), target)`` in one op whose
    images stay in Rust (the training loss is ``1 - silhouette_iou(...).mean()``). ``target``
    is ``[B, H, W]``, or ``[H, W]`` / ``[1, H, W]`` shared by the batch (an expanded target
    is read without a copy); its size is the image size. Differentiable in the vertices and
    the logits; a ``target`` that requires grad is a ``ValueError``.

    >>> import torch
    >>> from meshformer import torch as mt
    >>> v = torch.tensor([[[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]]], dtype=torch.float64, requires_grad=True)
    >>> f, lg, t = torch.tensor([[0, 1, 2]]), torch.full((1, 1), 4.0, dtype=torch.float64), torch.ones(16, 16, dtype=torch.float64)
    >>> fused = mt.silhouette_iou(v, f, lg, t)
    >>> composed = mt.soft_iou(mt.soft_silhouette(v, f, lg, 16, 16), t[None])
    >>> bool(torch.allclose(fused, composed, rtol=0, atol=1e-15))
    True
    """
    if isinstance(faces, Tensor) and faces.dim() == 2:
        faces = faces.unsqueeze(0)
    if isinstance(target, Tensor):
        if target.requires_grad:
            raise ValueError("target requires grad, but silhouette_iou differentiates the vertices and logits only: pass target.detach()")
        if target.dim() == 2:
            target = target.unsqueeze(0)
        elif target.dim() == 3 and target.shape[0] > 1 and target.stride(0) == 0:
            target = target[:1]
    op = _silhouette_iou_direct if _direct(vertices, faces, logits, target) else _silhouette_iou
    return op(vertices, faces, logits, target, float(sigma), float(epsilon),
              -1 if max_faces is None else int(max_faces))


# --- Knupp's shape ---------------------------------------------------------------------

@torch.library.custom_op("meshformer::knupp_shape", mutates_args=())
def _shape(vertices: Tensor, faces: Tensor) -> Tensor:
    v, f = _np(vertices, "vertices"), _np(faces, "faces")
    rows = [_metrics.knupp_shape(v[b], f[b if f.shape[0] > 1 else 0]) for b in range(v.shape[0])]
    return torch.stack([_out(r, vertices) for r in rows]) if rows else vertices.new_empty((0, f.shape[1]))


@_shape.register_fake
def _(vertices, faces):
    return vertices.new_empty((vertices.shape[0], faces.shape[1]))


@torch.library.custom_op("meshformer::knupp_shape_backward", mutates_args=())
def _shape_backward(grad: Tensor, vertices: Tensor, faces: Tensor) -> Tensor:
    v, f, g = _np(vertices, "vertices"), _np(faces, "faces"), _np(grad, "grad")
    rows = [_metrics.knupp_shape_backward(v[b], f[b if f.shape[0] > 1 else 0], g[b])
            for b in range(v.shape[0])]
    return torch.stack([_out(r, vertices) for r in rows]) if rows else vertices.new_empty(vertices.shape)


@_shape_backward.register_fake
def _(grad, vertices, faces):
    return vertices.new_empty(vertices.shape)


def _shape_grad(ctx, grad):
    vertices, faces = ctx.saved_tensors
    return _shape_backward(grad, vertices, faces), None


_shape.register_autograd(_shape_grad, setup_context=_save_inputs)


def knupp_shape(vertices: Tensor, faces: Tensor) -> Tensor:
    """Knupp's shape ``[B, F]`` of each face of a batch of meshes (vertices ``[B, V, 2]``,
    faces ``[B, F, 3]`` or ``[F, 3]``); differentiable in the vertices."""
    if isinstance(faces, Tensor) and faces.dim() == 2:
        faces = faces.unsqueeze(0)
    return _shape(vertices, faces)


# --- face scores -----------------------------------------------------------------------

@torch.library.custom_op("meshformer::face_scores", mutates_args=())
def _scores(points: Tensor, surface: Tensor, flips: bool, k: int, tau: float) -> tuple[Tensor, Tensor]:
    r = _delaunay.face_scores(_np(points, "points"), _np(surface, "surface"), flips, k, tau)
    return torch.from_numpy(r["triangles"]), _out(r["s"], points)


@_scores.register_fake
def _(points, surface, flips, k, tau):
    t = torch.library.get_ctx().new_dynamic_size()
    return points.new_empty((t, 3), dtype=torch.int64), points.new_empty((t,))


@torch.library.custom_op("meshformer::face_scores_backward", mutates_args=())
def _scores_backward(grad: Tensor, points: Tensor, surface: Tensor, flips: bool, k: int,
                     tau: float) -> tuple[Tensor, Tensor]:
    dp, ds = _delaunay.face_scores_backward(_np(points, "points"), _np(surface, "surface"),
                                            _np(grad, "grad"), flips, k, tau)
    return _out(dp, points), _out(ds, surface)


@_scores_backward.register_fake
def _(grad, points, surface, flips, k, tau):
    return points.new_empty(points.shape), surface.new_empty(surface.shape)


def _scores_setup(ctx, inputs, output):
    points, surface, flips, k, tau = inputs
    ctx.save_for_backward(points, surface)
    ctx.opts = (flips, k, tau)


def _scores_grad(ctx, _d_triangles, d_s):
    points, surface = ctx.saved_tensors
    dp, ds = _scores_backward(d_s, points, surface, *ctx.opts)
    return dp, ds, None, None, None


_scores.register_autograd(_scores_grad, setup_context=_scores_setup)


def face_scores(points: Tensor, surface: Tensor, flips: bool = False, k: int = _delaunay.K,
                tau: float = _delaunay.TAU) -> tuple[Tensor, Tensor]:
    """The candidate triangles ``[T, 3]`` (int64, computed in the forward) of points
    ``[V, 2]`` and their face scores ``s = min(s_triag/τ, s_surf)`` ``[T]`` given a surface
    matrix ``[V, V]``; differentiable in the points and the surface matrix."""
    return _scores(points, surface, bool(flips), int(k), float(tau))
