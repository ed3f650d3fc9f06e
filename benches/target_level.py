"""Where a model's meshes put the boundary of the ink, and how far its soft render is from
its hard one; prints JSON.

For the first N MNIST test digits, the model's visible faces (one forward pass) are
hard-rasterized at the 56 × 56 render's pixel centres and compared with the input
upsampled bilinearly to 56 × 56 (as the loss's target is) and thresholded at each level:
`iou_by_level[L]` is the pooled IoU of the meshes against `upsampled ≥ L`. Evaluation
scores against L = 0.5, so a model whose best level is lower draws the ink too wide.
`soft_vs_hard[σ]` renders the same faces, fully opaque, through the soft rasterizer at
distance temperature σ and gives the mean soft value over the hard mask's pixels, the
mean over the others, and the IoU of `soft > 0.5` against the hard mask: how far the
render the loss sees is from the raster evaluation counts. `targets_at_112` needs no model:
the IoU at 112 × 112 (what `eval --upsample 4` counts: the input upsampled 4×, at 0.5) of
each loss target drawn exactly, the ceiling of a model that fits it: `pixels`, each ink
pixel's own square, `binary`, the upsampled input at 0.5 sampled at the 56 × 56
render's centres, and `level_set_with_centres`, a 112 × 112 target: the level set with the
middle 2 × 2 of each pixel's 4 × 4 set to that pixel's ink.

    python benches/target_level.py [--model fine33] [--images 300]

Needs the Python package (`pip install ./python`).
"""

import argparse
import json

import numpy as np

import meshformer.model
import meshformer.raster

from mnist_digits import mnist_test, upsample

LEVELS = [0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]
SIGMAS = [0.01, 0.005, 0.0025]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="fine33", help="a built-in model's name or a model file")
    ap.add_argument("--images", type=int, default=300)
    a = ap.parse_args()
    images = mnist_test(a.images)
    side = 56
    meshes = meshformer.model.predict(images, model=a.model)
    hard, soft = [], {s: [] for s in SIGMAS}
    for m in meshes:
        v = m["vertices"].astype(np.float64)
        f = m["faces"].astype(np.int64).reshape(-1, 3)
        if len(f) == 0:
            hard.append(np.zeros((side, side), dtype=bool))
            for s in SIGMAS:
                soft[s].append(np.zeros((side, side)))
            continue
        hard.append(np.asarray(meshformer.raster.hard_mask(v, f, side, side)).astype(bool))
        opaque = np.full((1, len(f)), 50.0)
        for s in SIGMAS:
            soft[s].append(meshformer.raster.soft_silhouette(v[None], f, opaque, side, side, sigma=s)[0])
    ups = [upsample(img, side // img.shape[0]) for img in images]

    def pooled_iou(pred, want):
        inter = sum(int((p & w).sum()) for p, w in zip(pred, want))
        union = sum(int((p | w).sum()) for p, w in zip(pred, want))
        return inter / union

    by_level = {str(l): pooled_iou(hard, [u >= l for u in ups]) for l in LEVELS}
    at_112 = [upsample(img, 4) >= 0.5 for img in images]
    block = lambda m, k: np.kron(m, np.ones((k, k), dtype=bool))  # noqa: E731
    middle = np.tile(np.pad(np.ones((2, 2), dtype=bool), 1), (images.shape[1], images.shape[2]))
    targets_at_112 = {
        "pixels": pooled_iou([block(img >= 0.5, 4) for img in images], at_112),
        "binary": pooled_iou([block(u >= 0.5, 2) for u in ups], at_112),
        "level_set_with_centres": pooled_iou(
            [np.where(middle, block(img >= 0.5, 4), t) for img, t in zip(images, at_112)], at_112),
    }
    soft_vs_hard = {}
    for s in SIGMAS:
        inside = np.mean([r[h].mean() for r, h in zip(soft[s], hard) if h.any()])
        outside = np.mean([r[~h].mean() for r, h in zip(soft[s], hard)])
        soft_vs_hard[str(s)] = {
            "mean_soft_inside": float(inside),
            "mean_soft_outside": float(outside),
            "iou_soft_half_vs_hard": pooled_iou([r > 0.5 for r in soft[s]], hard),
        }
    print(json.dumps({
        "model": a.model,
        "images": a.images,
        "render": side,
        "iou_by_level": by_level,
        "best_level": max(by_level, key=by_level.get),
        "soft_vs_hard": soft_vs_hard,
        "targets_at_112": targets_at_112,
    }, indent=1))


if __name__ == "__main__":
    main()
