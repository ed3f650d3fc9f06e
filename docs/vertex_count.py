"""Draws docs/vertex_count.png: IoU and genus match against the template's vertex count at
equal training time, from the `meshformer eval --json` files of the runs in
docs/performance.md ("Template size, attention and the fine model").

    python docs/vertex_count.py runs/eq_side9.eval.json runs/eq_side17.eval.json runs/eq_side33w5.eval.json
"""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

VERTICES = {"eq_side9": 81, "eq_side17": 289, "eq_side33w5": 1089}

rows = []
for path in sys.argv[1:]:
    name = path.split("/")[-1].split(".")[0]
    d = json.load(open(path))
    rows.append((VERTICES[name], d["iou"], d["genus_match"], d["pixel_accuracy"]))
rows.sort()
x = [r[0] for r in rows]
fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
ax.plot(x, [r[1] for r in rows], "o-", label="IoU")
ax.plot(x, [r[2] for r in rows], "s-", label="genus match")
ax.set_xscale("log")
ax.set_xticks(x, [str(v) for v in x])
ax.set_xlabel("template vertices (equal training time, 8 min)")
ax.set_ylim(0.5, 1.0)
ax.grid(alpha=0.3)
ax.legend()
fig.tight_layout()
fig.savefig("docs/vertex_count.png")
print("wrote docs/vertex_count.png")
