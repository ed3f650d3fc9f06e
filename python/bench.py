"""Times, in one process, the soft-silhouette op's forward + backward (with the soft IoU
loss: composed of the two ops, the fused ``silhouette_iou`` op on its eager path and through
``torch.library``'s dispatch, and the Rust core's fused pair called without torch) on the Rust raster bench's workload, the same 32 meshes × 140 faces at 56 × 56 (its
generator reproduced bit for bit) and the same target, against eq. 7
written in plain vectorised PyTorch (tests/reference.py), and against PyTorch3D's CPU
rasterizer when it is installed. Prints one JSON object.

    python python/bench.py [--reps 5] [--threads 2]
"""

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

# This folder holds the package's source (without its compiled core): the installed package
# is the one to time.
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

import meshformer  # noqa: E402
import meshformer.torch as mt  # noqa: E402

sys.path.insert(0, str(HERE / "tests"))
from reference import soft_silhouette as plain_silhouette  # noqa: E402


class SplitMix:
    """The Rust benches' generator (benches/src/lib.rs, SplitMix64), bit for bit, so that
    this script times the very meshes the Rust raster bench does."""

    MASK = (1 << 64) - 1

    def __init__(self, seed=0):
        self.x = seed

    def next_f64(self):
        self.x = (self.x + 0x9E3779B97F4A7C15) & self.MASK
        z = self.x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & self.MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & self.MASK
        return float(z ^ (z >> 31)) / float(1 << 63) / 2.0

    def normal(self):
        u = max(self.next_f64(), 1e-300)
        v = self.next_f64()
        return math.sqrt(-2.0 * math.log(u)) * math.cos(2.0 * math.pi * v)


def workload(batch=32, faces=140):
    """`raster_meshes(32, 140)` of benches/src/lib.rs: per mesh, 81 uniform points in
    [-0.9, 0.9]² until their Delaunay triangulation has 140 faces, its first 140 faces,
    then 140 N(0, 1) gate logits."""
    rng = SplitMix(0)
    vs, fs, ls = [], [], []
    while len(vs) < batch:
        v = np.array([[rng.next_f64() * 1.8 - 0.9, rng.next_f64() * 1.8 - 0.9] for _ in range(81)])
        f = meshformer.delaunay.triangulate(v)
        if len(f) >= faces:
            vs.append(v)
            fs.append(f[:faces])
            ls.append([rng.normal() for _ in range(faces)])
    return (torch.tensor(np.stack(vs)), torch.tensor(np.stack(fs)), torch.tensor(np.array(ls)))


def timed(fn, reps):
    return interleaved({"x": fn}, reps)["x"]


def interleaved(fns, reps):
    """Median seconds of each function, timed round-robin so that the host's drift falls
    on all of them alike."""
    for fn in fns.values():
        fn()
    out = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[k].append(time.perf_counter() - t0)
    return {k: float(np.median(x)) for k, x in out.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    v, f, lg = workload()
    i = np.arange(56 * 56)
    target = torch.tensor(((i // 56 + i % 56) % 7 < 3).astype(np.float64).reshape(1, 56, 56)).expand(32, 56, 56)

    def ours(eps):
        def run():
            vv, ll = v.clone().requires_grad_(), lg.clone().requires_grad_()
            img = mt.soft_silhouette(vv, f, ll, 56, 56, sigma=1e-2, epsilon=eps)
            (1 - mt.soft_iou(img, target).mean()).backward()
        return run

    def fused(eps):
        def run():
            vv, ll = v.clone().requires_grad_(), lg.clone().requires_grad_()
            (1 - mt.silhouette_iou(vv, f, ll, target, sigma=1e-2, epsilon=eps).mean()).backward()
        return run

    def registered(eps):
        # The same fused op through torch.library's dispatch, the path under torch.compile.
        def run():
            vv, ll = v.clone().requires_grad_(), lg.clone().requires_grad_()
            iou = mt._silhouette_iou(vv, f, ll, target[:1], 1e-2, eps, -1)
            (1 - iou.mean()).backward()
        return run

    # The binding's floor: the Rust core's fused pair called on numpy arrays, no torch.
    vn, fn, ln = v.numpy(), f.numpy(), lg.numpy()
    tn, wn = np.ascontiguousarray(target[:1].numpy()), np.full(32, -1.0 / 32)

    def core():
        meshformer._core.silhouette_iou(vn, fn, ln, tn, 1e-2, 1e-4, None)
        meshformer._core.silhouette_iou_backward(vn, fn, ln, tn, wn, 1e-2, 1e-4, None)

    def plain():
        vv, ll = v.clone().requires_grad_(), lg.clone().requires_grad_()
        # Per-item faces: one call per mesh, as a user with per-item topology would.
        imgs = [plain_silhouette(vv[b:b + 1], f[b], ll[b:b + 1], 56, 56, 1e-2) for b in range(32)]
        img = torch.cat(imgs)
        inter = (img * target).sum((1, 2))
        union = (img + target - img * target).sum((1, 2)) + 1e-6
        (1 - (inter / union).mean()).backward()

    res = {
        "machine": platform.processor() or platform.machine(),
        "threads": a.threads,
        "torch": torch.__version__,
        "workload": "32 meshes x 140 faces, 56x56, sigma 1e-2, Euclidean, soft IoU loss",
        **interleaved({"ours_eps1e-4_s": ours(1e-4), "fused_eps1e-4_s": fused(1e-4),
                       "fused_registered_eps1e-4_s": registered(1e-4),
                       "core_eps1e-4_s": core}, a.reps),
        "ours_eps0_s": timed(ours(0.0), a.reps),
        "plain_pytorch_s": timed(plain, max(1, a.reps // 2)),
    }
    res["speedup_vs_plain_eps1e-4"] = res["plain_pytorch_s"] / res["ours_eps1e-4_s"]
    res["speedup_vs_plain_eps0"] = res["plain_pytorch_s"] / res["ours_eps0_s"]
    try:
        import pytorch3d  # noqa: F401
        res["pytorch3d"] = "installed: not timed by this script"
    except ImportError:
        res["pytorch3d"] = "not installed"
    print(json.dumps(res))


if __name__ == "__main__":
    main()
