"""Our meshers against Triangle, one thread, one sitting, the same pictures; prints JSON.

For the first N MNIST test digits upsampled F× (bilinear, as `meshformer eval --upsample`
does), or one picture resized to a side (`--picture`, needs Pillow), Triangle (the `triangle` package) meshes with `pq<angle>`, a point in every hole:
- `triangle_same_contours`: the boundary edges of our `classical` mesh at the same budget
  (the same contour vertices; its triangulation time alone);
- `triangle_exact_contours`: those of our budget-free, pixel-exact contours;
- `triangle_from_picture`: scikit-image's marching-squares contours of the picture, the
  time covering tracing and triangulation, as a Python user would mesh it.
Ours come from `meshformer eval` on the same images, one thread: `mesh_ms_per_image` is the
mesher alone, `ms_per_image` adds the evaluation; `classical_small_angles` counts the
corners of our classical triangles under the minimum angle, and those of them at contour
vertices whose own corner is under it (which no triangle can avoid). Quality: the median and 5th percentile of
the Knupp shape 2·√3·A / Σ edge².

    python benches/triangle_compare.py [--images 300] [--upsample 4] [--angle 20]
        [--max-vertices 81|N|none] [--min-angle DEG] [--picture PNG --side 1024 --copies 5]

Needs `pip install triangle numpy` (and scikit-image for the row of Triangle meshing the
picture from its own contours) and a release build (`cargo build --release -p meshformer-cli`).
"""

import argparse
import json
import os
import struct
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import triangle

from mnist_digits import ROOT, mnist_test, upsample

BIN = Path(os.environ.get("MESHFORMER_BIN", ROOT / "target" / "release" / "meshformer"))


def write_idx(path, images):
    n, h, w = images.shape
    with open(path, "wb") as f:
        f.write(struct.pack(">IIII", 0x00000803, n, h, w))
        f.write(np.round(images * 255).astype(np.uint8).tobytes())


def boundary(faces):
    seen = {}
    for f in faces:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            seen.setdefault((min(a, b), max(a, b)), []).append((a, b))
    return [v[0] for v in seen.values() if len(v) == 1]


def hole_points(px, segs):
    """A point inside each hole: the boundary edges chain into loops (the mesh on each
    edge's left, as the faces list them); a loop whose signed area has the opposite sign of
    the outlines' is a hole, and a point just beside its longest edge, away from the mesh,
    lies in it."""
    nxt = {int(a): int(b) for a, b in segs}
    seen, loops = set(), []
    for start in nxt:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        loops.append(loop)
    def area(loop):
        p = px[loop]
        return 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    areas = [area(l) for l in loops]
    outline = np.sign(max(areas, key=abs))
    points = []
    for loop, a in zip(loops, areas):
        if np.sign(a) == outline:
            continue
        edges = [(loop[i], loop[(i + 1) % len(loop)]) for i in range(len(loop))]
        i, j = max(edges, key=lambda e: np.linalg.norm(px[e[1]] - px[e[0]]))
        d = px[j] - px[i]
        # The mesh is on the edge's left in this frame's orientation; step the other way.
        side = np.array([d[1], -d[0]]) * outline
        points.append((px[i] + px[j]) / 2 + 1e-3 * side / np.linalg.norm(d))
    return np.array(points).reshape(-1, 2)


def areas(points, faces):
    p = np.asarray(points, dtype=float)
    f = np.asarray(faces, dtype=int).reshape(-1, 3)
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    return np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])) / 2


def shapes(points, faces):
    p = np.asarray(points, dtype=float)
    f = np.asarray(faces, dtype=int)
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    l2 = ((b - a) ** 2).sum(1) + ((c - b) ** 2).sum(1) + ((a - c) ** 2).sum(1)
    return 4 * np.sqrt(3) * areas(points, faces) / l2


def eval_ms(method, idx, n, extra):
    """`meshformer eval --json` on one thread, with the process's peak memory (MB)."""
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    with tempfile.TemporaryFile("w+") as out:
        p = subprocess.Popen(
            [str(BIN), "eval", "--images", str(idx), "--method", method, "--json", "--limit",
             str(n)] + extra,
            stdout=out, stderr=subprocess.DEVNULL, env=env,
        )
        _, status, usage = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            raise SystemExit(f"meshformer eval --method {method} failed ({p.returncode})")
        out.seek(0)
        report = json.loads(out.read())
    report["peak_rss_mb"] = usage.ru_maxrss / 1024
    return report


def triangle_on(meshes, n, angle):
    """Triangle `pq<angle>` on the contours of our `n` JSON meshes in `meshes`: time,
    shapes, vertex counts and the largest relative area difference to our mesh."""
    seconds, all_shapes, vertices, area_gap = 0.0, [], [], 0.0
    for k in range(n):
        j = json.loads((meshes / f"digits_{k}.json").read_text())
        allpx = np.array(j["vertices_px"], dtype=float).reshape(-1, 2)
        edges = np.array(boundary(j["faces"]), dtype=np.int64).reshape(-1, 2)
        if len(edges) == 0:
            continue
        # The contours alone: the boundary vertices, re-indexed (no interior points).
        used, segs = np.unique(edges, return_inverse=True)
        px, segs = allpx[used], segs.reshape(-1, 2).astype(np.int32)
        holes = hole_points(px, segs)
        pslg = {"vertices": px, "segments": segs}
        if len(holes):
            pslg["holes"] = holes
        t0 = time.perf_counter()
        t = triangle.triangulate(pslg, f"pq{angle:g}Q")
        seconds += time.perf_counter() - t0
        if "triangles" in t:
            all_shapes.extend(shapes(t["vertices"], t["triangles"]))
            vertices.append(len(t["vertices"]))
            # Both meshes cover the same region: the holes were found.
            ours_area = areas(allpx, j["faces"]).sum()
            area_gap = max(area_gap, abs(areas(t["vertices"], t["triangles"]).sum() - ours_area) / ours_area)
    return {
        "switches": f"pq{angle:g}",
        "ms_per_image": 1000 * seconds / n,
        "f_shape_median": float(np.median(all_shapes)),
        "f_shape_p05": float(np.percentile(all_shapes, 5)),
        "vertices_mean": float(np.mean(vertices)),
        "largest_area_gap_to_ours": area_gap,
    }


def triangle_from_pictures(imgs, angle):
    """Triangle as a Python user meshes a picture: scikit-image's marching squares at 0.5
    (pixel-exact contours, no simplification), then `pq<angle>` with a point in every hole;
    the time covers both. None without scikit-image."""
    try:
        from skimage import measure
    except ImportError:
        return None
    seconds, all_shapes, vertices = 0.0, [], []
    for im in imgs:
        t0 = time.perf_counter()
        loops = [c[:-1, ::-1] - 0.5 for c in measure.find_contours(np.pad(im, 1), 0.5)]
        signed = [0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
                  for c in loops]
        outline = np.sign(max(signed, key=abs))
        segs, holes, base = [], [], 0
        for c, a in zip(loops, signed):
            n = len(c)
            segs.extend((base + i, base + (i + 1) % n) for i in range(n))
            base += n
            if np.sign(a) != outline:
                # Inside a loop is on its left when its area is positive.
                d = np.diff(c, axis=0, append=c[:1])
                i = int(np.argmax((d ** 2).sum(1)))
                left = np.array([-d[i, 1], d[i, 0]]) * np.sign(a)
                holes.append(c[i] + d[i] / 2 + 1e-3 * left / np.linalg.norm(d[i]))
        pslg = {"vertices": np.concatenate(loops), "segments": np.array(segs, dtype=np.int32)}
        if holes:
            pslg["holes"] = np.array(holes)
        # At 30° Triangle's refinement around the contours' sharp pixel corners runs away
        # (past 24 GB on one digit): cap its Steiner points at 50 per contour vertex.
        t = triangle.triangulate(pslg, f"pq{angle:g}S{50 * len(pslg['vertices'])}Q")
        seconds += time.perf_counter() - t0
        all_shapes.extend(shapes(t["vertices"], t["triangles"]))
        vertices.append(len(t["vertices"]))
    return {
        "switches": f"pq{angle:g}",
        "ms_per_image": 1000 * seconds / len(imgs),
        "f_shape_median": float(np.median(all_shapes)),
        "f_shape_p05": float(np.percentile(all_shapes, 5)),
        "vertices_mean": float(np.mean(vertices)),
    }


def small_angles(meshes, n, limit):
    """Triangle corners under `limit` degrees in our JSON meshes: all of them, and those at
    a contour vertex whose own corner (inside the mesh) is under the limit, which no
    triangle there can avoid."""
    below = forced = 0
    for k in range(n):
        j = json.loads((meshes / f"digits_{k}.json").read_text())
        px = np.array(j["vertices_px"], dtype=float).reshape(-1, 2)
        faces = np.array(j["faces"], dtype=np.int64).reshape(-1, 3)
        if len(faces) == 0:
            continue
        # The mesh's corner at each boundary vertex: the sum of its faces' angles there.
        corner = np.zeros(len(px))
        angles = np.zeros(faces.shape)
        for i in range(3):
            a, b, c = px[faces[:, i]], px[faces[:, (i + 1) % 3]], px[faces[:, (i + 2) % 3]]
            u, v = b - a, c - a
            cos = (u * v).sum(1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
            angles[:, i] = np.degrees(np.arccos(np.clip(cos, -1, 1)))
            np.add.at(corner, faces[:, i], angles[:, i])
        on_boundary = np.zeros(len(px), bool)
        for a, b in boundary(faces.tolist()):
            on_boundary[a] = on_boundary[b] = True
        small = angles < limit - 1e-9
        below += int(small.sum())
        at = faces[small]
        forced += int((on_boundary[at] & (corner[at] < limit - 1e-9)).sum())
    return {"limit_deg": limit, "corners_below": below, "at_contour_corners_below_the_limit": forced}


def classical_meshes(idx, n, out, budget):
    subprocess.run(
        [str(BIN), "mesh", str(idx), "--method", "classical", "--format", "json", "--limit",
         str(n), "--out", str(out)] + budget,
        check=True, capture_output=True,
    )
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=300)
    ap.add_argument("--upsample", type=int, default=4)
    ap.add_argument("--angle", type=float, default=20.0)
    ap.add_argument("--max-vertices", default="81")
    ap.add_argument("--min-angle", type=float, default=None,
                    help="our meshers' --min-angle (default: theirs)")
    ap.add_argument("--picture", type=Path, default=None,
                    help="mesh this PNG (resized to --side, dark ink on light paper) instead of MNIST")
    ap.add_argument("--side", type=int, default=1024)
    ap.add_argument("--copies", type=int, default=5,
                    help="with --picture, mesh it this many times and report the mean "
                         "(a single run is dominated by first-touch costs)")
    a = ap.parse_args()
    if a.picture is not None:
        from PIL import Image

        grey = Image.open(a.picture).convert("L").resize((a.side, a.side), Image.BILINEAR)
        imgs = (1.0 - np.asarray(grey, dtype=np.float64) / 255.0)[None]
        imgs = np.repeat(imgs, a.copies, axis=0)
        a.images = a.copies
    else:
        imgs = np.stack([upsample(i, a.upsample) for i in mnist_test(a.images)])
    with tempfile.TemporaryDirectory() as d:
        idx = Path(d) / "digits.idx"
        write_idx(idx, imgs)
        budget = ["--max-vertices", a.max_vertices]
        if a.min_angle is not None:
            budget += ["--min-angle", f"{a.min_angle:g}"]
        ours = {m: eval_ms(m, idx, a.images, budget) for m in ("classical", "refined")}
        report = {
            "images": a.images,
            "side": int(imgs.shape[1]),
            "max_vertices": a.max_vertices,
            # On the contours of our classical mesh with the same budget: the same vertices.
            "triangle_same_contours": triangle_on(
                classical_meshes(idx, a.images, Path(d) / "m", budget), a.images, a.angle),
            "classical_small_angles": small_angles(
                Path(d) / "m", a.images, a.min_angle if a.min_angle is not None else 20.0),
            # On the pixel-exact contours (no budget), as Triangle needs them to keep every
            # centre on its side: what it takes to mesh the picture exactly.
            "triangle_exact_contours": triangle_on(
                classical_meshes(idx, a.images, Path(d) / "exact",
                                 ["--max-vertices", "none", "--min-angle", "0"]),
                a.images, a.angle),
            "triangle_from_picture": triangle_from_pictures(imgs, a.angle),
        }
    keys = ("ms_per_image", "mesh_ms_per_image", "f_shape_median", "f_shape_p05", "vertices_mean", "iou",
            "peak_rss_mb")
    for m, r in ours.items():
        report[m] = {k: r[k] for k in keys}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
