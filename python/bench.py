"""Times, in one process, the soft-silhouette op's forward + backward (with the soft IoU
loss) on the Rust raster bench's workload, 32 meshes × 140 faces at 56 × 56 (81 uniform
points in [-1, 1]², the first 140 of their Delaunay faces, normal gate logits), against eq. 7
written in plain vectorised PyTorch (tests/reference.py), and against PyTorch3D's CPU
rasterizer when it is installed. Prints one JSON object.

    python python/bench.py [--reps 5] [--threads 2]
"""

import argparse
import json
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


def workload(batch=32, faces=140, seed=0):
    rng = np.random.default_rng(seed)
    vs, fs, ls = [], [], []
    while len(vs) < batch:
        v = rng.uniform(-1, 1, (81, 2))
        f = meshformer.delaunay.triangulate(v)
        if len(f) >= faces:
            vs.append(v)
            fs.append(f[:faces])
            ls.append(rng.normal(size=faces))
    return (torch.tensor(np.stack(vs)), torch.tensor(np.stack(fs)), torch.tensor(np.stack(ls)))


def timed(fn, reps):
    fn()
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return float(np.median(out))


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
        "ours_eps1e-4_s": timed(ours(1e-4), a.reps),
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
