"""Argument checks shared by every function: each error names the argument and what is wrong.

Arrays are converted, not refused, where the conversion is exact and documented: float32 to
float64, a non-contiguous or read-only array to a contiguous copy. Everything else that the
Rust core cannot take is a ``TypeError`` (wrong kind) or a ``ValueError`` (wrong value).
"""

from __future__ import annotations

import numpy as np

#: Largest image side accepted, in pixels.
MAX_SIDE = 1 << 14


def floats(name: str, x, ndim: int | None, last: int | None = None) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of ``ndim`` dimensions (any, for ``None``),
    finite everywhere."""
    if not isinstance(x, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, not {type(x).__name__}")
    if x.dtype.kind != "f":
        raise TypeError(f"{name} must be floating point (float32 or float64), not {x.dtype}")
    if ndim is not None and x.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, not {x.ndim} (shape {x.shape})")
    if last is not None and x.shape[-1] != last:
        raise ValueError(f"{name} must have {last} values in its last axis, not shape {x.shape}")
    x = np.ascontiguousarray(x, dtype=np.float64)
    # A sum is finite exactly when every term is and nothing overflows (NaN and ±inf
    # propagate): one pass without a temporary decides for every good array; only a sum
    # that overflowed or an array that is bad pays for the elementwise test.
    if not np.isfinite(np.add.reduce(x, axis=None)) and not np.isfinite(x).all():
        at = tuple(int(i) for i in np.argwhere(~np.isfinite(x))[0])
        raise ValueError(f"{name} holds {x[at]} at index {at}: every value must be finite")
    return x


def faces(name: str, f, ndim: int, vertices: int) -> np.ndarray:
    """``f`` as a C-contiguous int64 array of vertex triples, each index in range."""
    if not isinstance(f, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, not {type(f).__name__}")
    if f.dtype.kind not in "iu":
        raise TypeError(f"{name} must hold integers (vertex indices), not {f.dtype}")
    if f.ndim != ndim or f.shape[-1] != 3:
        raise ValueError(f"{name} must be {'(B, F, 3)' if ndim == 3 else '(F, 3)'}, not shape {f.shape}")
    f = np.ascontiguousarray(f, dtype=np.int64)
    # Two reductions decide for a good array; only a bad one pays for finding where.
    if f.size and (f.min() < 0 or f.max() >= vertices):
        out = (f < 0) | (f >= vertices)
        at = tuple(int(i) for i in np.argwhere(out)[0])
        raise ValueError(f"{name}{list(at)} = {f[at]} is out of range for {vertices} vertices")
    return f


def side(name: str, n) -> int:
    """An image side: an int from 1 to ``MAX_SIDE``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TypeError(f"{name} must be an int, not {type(n).__name__}")
    if not 1 <= n <= MAX_SIDE:
        raise ValueError(f"{name} must be from 1 to {MAX_SIDE}, not {n}")
    return int(n)


def positive(name: str, v, allow_zero: bool = False) -> float:
    """A finite float above zero (or at least zero)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a number, not {type(v).__name__}")
    v = float(v)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} must be a finite number {'≥' if allow_zero else '>'} 0, not {v}")
    return v


def same_shape(a_name: str, a: np.ndarray, b_name: str, b: np.ndarray) -> None:
    if a.shape != b.shape:
        raise ValueError(f"{a_name} has shape {a.shape} but {b_name} has {b.shape}")
