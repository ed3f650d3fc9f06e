"""The numpy functions against the Rust crates' own results: the command line's JSON for the
same image, the Delaunay property checked by brute force, the scores' signs; GIL-free calls
from several threads equal the sequential ones; Hypothesis over shapes and values."""

import json
import os
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from meshformer import delaunay, mesh_image, metrics, model, raster

ROOT = Path(__file__).resolve().parents[2]


def digit():
    img = np.zeros((28, 28))
    yy, xx = np.mgrid[0:28, 0:28]
    r = np.hypot(yy - 13.5, xx - 13.5)
    img[(r > 5) & (r < 9)] = 1.0
    return img


def cli():
    exe = os.environ.get("MESHFORMER_BIN") or str(ROOT / "target" / "release" / "meshformer")
    if not Path(exe).exists():
        pytest.skip(f"no meshformer binary at {exe} (set MESHFORMER_BIN)")
    return exe


@pytest.mark.parametrize("method", ["classical", "refined", "model"])
def test_mesh_image_is_the_mesh_the_command_line_writes(method):
    img = digit()
    with tempfile.TemporaryDirectory() as d:
        from PIL import Image  # noqa: F401  (only when Pillow is there)
        png = Path(d) / "ring.png"
        Image.fromarray((img * 255).astype(np.uint8)).save(png)
        subprocess.run([cli(), "mesh", str(png), "--method", method, "--format", "json",
                        "--out", d], check=True, capture_output=True)
        want = json.loads((Path(d) / "ring.json").read_text())
    got = mesh_image(img, method)
    assert np.array_equal(got["faces"], np.array(want["faces"]))
    assert np.array_equal(got["vertices"], np.array(want["vertices"]))
    assert np.array_equal(got["vertices_px"], np.array(want["vertices_px"]))


@pytest.mark.parametrize("method", ["classical", "refined"])
def test_regions_and_tolerance_are_the_command_line_s(method):
    """A label image with regions, and a silhouette with a tolerance, as `mesh` writes them."""
    labels = np.full((20, 30), 0.2)
    labels[:, 15:] = 0.6
    yy, xx = np.mgrid[0:20, 0:30]
    labels[np.hypot(yy - 9.5, xx - 14.5) < 6] = 1.0
    from PIL import Image
    for img, flags, kw in [(labels, ["--regions"], {"regions": True}),
                           (labels, ["--regions", "--tolerance", "1.5"], {"regions": True, "tolerance": 1.5}),
                           (digit(), ["--tolerance", "0.8"], {"tolerance": 0.8})]:
        with tempfile.TemporaryDirectory() as d:
            png = Path(d) / "in.png"
            Image.fromarray((img * 255).round().astype(np.uint8)).save(png)
            subprocess.run([cli(), "mesh", str(png), "--method", method, "--format", "json",
                            "--out", d] + flags, check=True, capture_output=True)
            want = json.loads((Path(d) / "in.json").read_text())
        # The PNG holds 8-bit levels: mesh those.
        got = mesh_image((img * 255).round() / 255, method, **kw)
        assert np.array_equal(got["faces"], np.array(want["faces"]))
        assert np.array_equal(got["vertices_px"], np.array(want["vertices_px"]))
        if "regions" in kw:
            assert np.array_equal(got["regions"], np.array(want["regions"]))
            assert sorted(set(got["regions"].tolist())) == [1, 2, 3]


@pytest.mark.parametrize("method", ["classical", "refined"])
def test_colour_regions_are_the_command_line_s(method):
    """A colour label image (two colours of one grey level among them) meshes as `mesh
    --regions` meshes its PNG: the same vertices, faces, regions and region colours."""
    from PIL import Image
    rgb = np.full((18, 26, 3), 255, np.uint8)
    rgb[3:15, 3:13] = (212, 0, 0)
    rgb[5:13, 13:22] = (0, 61, 20)
    with tempfile.TemporaryDirectory() as d:
        png = Path(d) / "in.png"
        Image.fromarray(rgb).save(png)
        subprocess.run([cli(), "mesh", str(png), "--method", method, "--format", "json",
                        "--regions", "--out", d],
                       check=True, capture_output=True)
        want = json.loads((Path(d) / "in.json").read_text())
    got = mesh_image(rgb, method, regions=True)
    assert np.array_equal(got["faces"], np.array(want["faces"]))
    assert np.array_equal(got["vertices_px"], np.array(want["vertices_px"]))
    assert np.array_equal(got["regions"], np.array(want["regions"]))
    assert np.array_equal(got["region_colours"], np.array(want["region_colours"]))
    assert len(got["region_colours"]) == 3
    values = got["region_values"].tolist()
    assert values[1] == values[2]  # red and green: one grey level, two regions


def cli_model_mesh(img, *flags):
    """The JSON mesh `meshformer mesh --model fine FLAGS` writes for `img` (as a PNG)."""
    from PIL import Image
    with tempfile.TemporaryDirectory() as d:
        png = Path(d) / "ring.png"
        Image.fromarray((img * 255).astype(np.uint8)).save(png)
        subprocess.run([cli(), "mesh", str(png), "--model", "fine", *flags,
                        "--format", "json", "--out", d], check=True, capture_output=True)
        return json.loads((Path(d) / "ring.json").read_text())


def test_the_model_s_small_features_go_as_the_command_line_s():
    """`min_feature` is `mesh --min-feature`: the same faces; one above the image's pixel
    count removes every component."""
    img = digit()
    want = cli_model_mesh(img, "--min-feature", "3")
    got = mesh_image(img, "model", model="fine", min_feature=3)
    assert np.array_equal(got["faces"], np.array(want["faces"]))
    assert len(mesh_image(img, "model", model="fine", min_feature=10**6)["faces"]) == 0


def test_the_model_s_boundary_smoothing_goes_as_the_command_line_s():
    """`smooth_boundary` is `mesh --smooth-boundary`: the same vertices and faces; the
    faces are those as predicted, the vertices moved."""
    img = digit()
    want = cli_model_mesh(img, "--smooth-boundary", "2")
    got = mesh_image(img, "model", model="fine", smooth_boundary=2)
    plain = mesh_image(img, "model", model="fine", smooth_boundary=0)
    assert np.array_equal(got["faces"], np.array(want["faces"]))
    assert np.array_equal(got["vertices"], np.array(want["vertices"]))
    assert np.array_equal(got["faces"], plain["faces"])
    assert not np.allclose(got["vertices"], plain["vertices"])


def test_triangulate_is_delaunay_by_brute_force():
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (40, 2))
    f = delaunay.triangulate(p)
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    assert (cross > 0).all()
    # No point strictly inside any face's circumcircle (the in-circle determinant).
    for (i, j, k) in f:
        m = np.c_[p - p[i], ((p - p[i]) ** 2).sum(1)]
        rows = np.stack([m[j], m[k]])
        det = np.array([np.linalg.det(np.stack([rows[0], rows[1], m[q]])) for q in range(len(p))])
        assert (det >= -1e-12).all()
    # Euler: F = 2V − 2 − hull vertices.
    assert len(f) <= 2 * len(p) - 5


def test_face_scores_sign_the_delaunay_faces():
    rng = np.random.default_rng(1)
    p = rng.uniform(-1, 1, (12, 2))
    r = delaunay.face_scores(p, np.ones((12, 12)), flips=True, k=8)
    faces = {tuple(sorted(t)) for t in delaunay.triangulate(p)}
    for t, s in zip(r["triangles"], r["s_triag"]):
        assert (s > 0) == (tuple(sorted(t)) in faces)
    assert np.allclose(r["s_surf"], 3.0)


def test_knupp_shape_is_one_for_equilateral_and_scale_free():
    v = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 3 ** 0.5 / 2], [0.0, 2.0]])
    f = np.array([[0, 1, 2], [0, 1, 3]])
    q = metrics.knupp_shape(v, f)
    assert abs(q[0] - 1) < 1e-12 and 0 < q[1] < 1
    assert np.allclose(metrics.knupp_shape(v * 7.5, f), q)


def test_calls_from_several_threads_equal_sequential_calls():
    rng = np.random.default_rng(2)
    batches = [(rng.uniform(-1, 1, (4, 30, 2)), rng.integers(0, 30, (4, 40, 3)),
                rng.normal(size=(4, 40))) for _ in range(6)]
    seq = [raster.soft_silhouette(v, f, lg, 32, 32) for v, f, lg in batches]
    with ThreadPoolExecutor(4) as ex:
        par = list(ex.map(lambda a: raster.soft_silhouette(*a, 32, 32), batches))
    assert all(np.array_equal(a, b) for a, b in zip(seq, par))
    imgs = np.stack([digit()] * 3)
    with ThreadPoolExecutor(3) as ex:
        meshes = list(ex.map(lambda i: model.predict(imgs[i:i + 1])[0], range(3)))
    assert all(np.array_equal(m["faces"], meshes[0]["faces"]) for m in meshes)


@settings(max_examples=30, deadline=None)
@given(b=st.integers(1, 3), v=st.integers(3, 9), f=st.integers(0, 6),
       h=st.integers(1, 12), w=st.integers(1, 12), seed=st.integers(0, 2**31))
def test_silhouette_shapes_and_range(b, v, f, h, w, seed):
    rng = np.random.default_rng(seed)
    verts = rng.uniform(-1.5, 1.5, (b, v, 2))
    faces = rng.integers(0, v, (b, f, 3))
    logits = rng.normal(size=(b, f)) * 3
    img = raster.soft_silhouette(verts, faces, logits, h, w)
    assert img.shape == (b, h, w) and (img >= 0).all() and (img <= 1).all()
    dv, dl = raster.soft_silhouette_backward(verts, faces, logits, np.ones((b, h, w)))
    assert dv.shape == (b, v, 2) and dl.shape == (b, f) and np.isfinite(dv).all()
    # More gate, more image.
    assert (dl >= -1e-12).all()


@settings(max_examples=30, deadline=None)
@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 3), st.integers(1, 20)),
                  elements=st.floats(0, 1)))
def test_soft_iou_of_an_image_with_itself_is_one_unless_empty(p):
    iou = raster.soft_iou(p, p)
    mass = (p + p - p * p).sum(1)
    assert iou.shape == (p.shape[0],)
    assert np.all((iou <= 1 + 1e-12) & (iou >= 0))
    assert np.allclose(iou[mass > 1e-3], ((p * p).sum(1) / (mass + 1e-6))[mass > 1e-3])
