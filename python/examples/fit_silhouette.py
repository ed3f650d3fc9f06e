"""Tutorial: fit a mesh to a silhouette through the soft rasterizer, then mesh an image with
each of meshformer's three meshers.

Run it with ``python python/examples/fit_silhouette.py`` after ``pip install "./python[torch]"``.

1. The target: a ring (a disc with a hole), 32 × 32.
2. The mesh: a 9 × 9 grid of vertices over [-1, 1]², its Delaunay faces, and one gate logit
   per face (the face's visibility, sigmoid(logit)).
3. Adam moves the vertices and the gates to maximise the soft IoU of the render; the faces
   stay fixed (the grid's Delaunay triangulation), so the fit is what gates and vertex
   motion can do.
"""

import numpy as np
import torch

import meshformer
import meshformer.torch as mt

SIDE = 32
yy, xx = np.mgrid[0:SIDE, 0:SIDE]
r = np.hypot(yy + 0.5 - SIDE / 2, xx + 0.5 - SIDE / 2)
target_np = ((r > 5) & (r < 12)).astype(np.float64)
target = torch.from_numpy(target_np)[None]

n = 9
g = np.linspace(-1, 1, n)
grid = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
faces = torch.from_numpy(meshformer.delaunay.triangulate(grid))
vertices = torch.tensor(grid[None], requires_grad=True)
logits = torch.zeros(1, len(faces), dtype=torch.float64, requires_grad=True)

opt = torch.optim.Adam([vertices, logits], lr=0.02)
for step in range(300):
    opt.zero_grad()
    render = mt.soft_silhouette(vertices, faces, logits, SIDE, SIDE, sigma=0.01)
    loss = 1 - mt.soft_iou(render, target).mean()
    loss.backward()
    opt.step()
    if step % 100 == 0:
        print(f"step {step}: soft IoU {1 - loss.item():.3f}")

# The hard mesh: the faces whose gate is over one half, rasterized exactly.
visible = faces[(logits[0] > 0)].numpy()
mask = meshformer.raster.hard_mask(vertices[0].detach().numpy(), visible, SIDE, SIDE)
final_iou = (mask & (target_np > 0.5)).sum() / (mask | (target_np > 0.5)).sum()
print(f"hard IoU of the fitted mesh: {final_iou:.3f} with {len(visible)} faces")

# The three meshers on a 28 × 28 picture of the same ring.
img = np.zeros((28, 28))
rr = np.hypot(*np.mgrid[0:28, 0:28] - 13.5)
img[(rr > 5) & (rr < 9)] = 1.0
meshes = {m: meshformer.mesh_image(img, m) for m in ("model", "classical", "refined")}
for m, out in meshes.items():
    print(f"{m:9}: {len(out['faces'])} faces, IoU {out['iou']:.3f}")
