"""What a model's genus misses are; prints JSON.

For the first N MNIST test digits, the model method's mesh (`mesh_image(..., "model")`, the
model file's own feature filter and smoothing, as `meshformer mesh` and `eval` mesh it):
of the images whose mesh has not the input's components and holes (`genus_match`), how
many have fewer holes than the input (a hole the mesh closed), more holes, fewer or more
components. The mesh's components join faces that share a vertex, its holes are the
components less its Euler characteristic `V − E + F`; the input's components are its
8-connected ink (≥ 0.5), its holes the 4-connected paper regions that do not touch the
frame. An image can count under two kinds. For the images with a hole closed, the area
(pixels) of the input's smallest hole, binned: whether the holes lost are the ones a few
pixels wide.

    python benches/genus_misses.py [--model fine33] [--images 1000]

Needs the Python package (`pip install ./python`) and scipy.
"""

import argparse
import json

import numpy as np
from scipy import ndimage

from meshformer.mesh import mesh_image
from mnist_digits import mnist_test


def mesh_topology(faces):
    """(components, holes) of a mesh's faces."""
    if len(faces) == 0:
        return 0, 0
    parent = {}

    def find(a):
        parent.setdefault(a, a)
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for t in faces:
        for a, b in ((t[0], t[1]), (t[1], t[2])):
            ra, rb = find(int(a)), find(int(b))
            if ra != rb:
                parent[ra] = rb
    used = {int(x) for x in np.unique(faces)}
    components = len({find(x) for x in used})
    edges = {tuple(sorted((int(t[i]), int(t[(i + 1) % 3])))) for t in faces for i in range(3)}
    euler = len(used) - len(edges) + len(faces)
    return components, components - euler


def image_topology(img):
    """(components, holes, the smallest hole's area in pixels) of an image's ink."""
    ink = img >= 0.5
    _, components = ndimage.label(ink, structure=np.ones((3, 3)))
    labels, paper = ndimage.label(np.pad(~ink, 1, constant_values=True))
    # Label 1 is the paper round the frame (the padding's corner).
    areas = np.bincount(labels.ravel())[labels[0, 0] + 1:] if paper > 1 else []
    return components, paper - 1, min(areas, default=0)


BINS = (("1", 1, 1), ("2", 2, 2), ("3-5", 3, 5), ("6-10", 6, 10), (">10", 11, 1 << 30))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="fine33")
    ap.add_argument("--images", type=int, default=1000)
    a = ap.parse_args()
    kinds = {"hole closed": 0, "extra hole": 0, "component missing": 0, "extra component": 0}
    misses = 0
    closed_area = {name: 0 for name, _, _ in BINS}
    for img in mnist_test(a.images):
        m = mesh_image(img, "model", model=a.model)
        if m["genus_match"]:
            continue
        misses += 1
        (mc, mh), (ic, ih, smallest) = mesh_topology(m["faces"]), image_topology(img)
        kinds["hole closed"] += mh < ih
        if mh < ih:
            closed_area[next(n for n, lo, hi in BINS if lo <= smallest <= hi)] += 1
        kinds["extra hole"] += mh > ih
        kinds["component missing"] += mc < ic
        kinds["extra component"] += mc > ic
    print(json.dumps({"model": a.model, "images": a.images, "misses": misses, **kinds,
                      "smallest hole of the images with one closed (pixels)": closed_area}))


if __name__ == "__main__":
    main()
