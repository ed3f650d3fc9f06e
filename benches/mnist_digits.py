"""The vendored MNIST test digits and the bilinear upsampling the meshers' evaluation and
the loss's target use, shared by the bench scripts."""

import gzip
import struct
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def mnist_test(n):
    """The first `n` test digits, `(n, 28, 28)` in [0, 1]."""
    with gzip.open(ROOT / "data" / "mnist" / "t10k-images-idx3-ubyte.gz") as f:
        _, count, rows, cols = struct.unpack(">IIII", f.read(16))
        data = np.frombuffer(f.read(count * rows * cols), dtype=np.uint8)
    return data.reshape(count, rows, cols)[:n].astype(np.float64) / 255.0


def upsample(img, k):
    """Bilinear, pixel centres aligned, clamped at the border."""
    h, w = img.shape
    ys = np.clip((np.arange(h * k) + 0.5) / k - 0.5, 0, h - 1)
    xs = np.clip((np.arange(w * k) + 0.5) / k - 0.5, 0, w - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    fy, fx = (ys - y0)[:, None], (xs - x0)[None, :]
    top = img[y0][:, x0] * (1 - fx) + img[y0][:, x1] * fx
    bottom = img[y1][:, x0] * (1 - fx) + img[y1][:, x1] * fx
    return top * (1 - fy) + bottom * fy
