"""The bad-input table: each row a clear exception naming the argument, or a documented
result. None reaches Rust as a wrong value."""

import numpy as np
import pytest

from meshformer import delaunay, mesh_image, metrics, model, raster

V = np.array([[[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]]])
F = np.array([[0, 1, 2]])
L = np.array([[2.0]])


def silhouette(**kw):
    args = dict(vertices=V, faces=F, logits=L, height=8, width=8)
    args.update(kw)
    return raster.soft_silhouette(**args)


@pytest.mark.parametrize("kw,error,needle", [
    (dict(vertices=V.tolist()), TypeError, "vertices must be a numpy array, not list"),
    (dict(vertices=V.astype(np.int64)), TypeError, "vertices must be floating point"),
    (dict(faces=F.astype(np.float64)), TypeError, "faces must hold integers"),
    (dict(vertices=V[0]), ValueError, "vertices must have 3 dimensions"),
    (dict(vertices=np.concatenate([V, V], -1)), ValueError, "vertices must have 2 values in its last axis"),
    (dict(faces=np.array([[0, 1, 3]])), ValueError, "= 3 is out of range for 3 vertices"),
    (dict(faces=np.array([[0, -1, 2]])), ValueError, "out of range"),
    (dict(vertices=np.where(np.arange(6).reshape(1, 3, 2) == 4, np.nan, V)), ValueError, "vertices holds nan at index (0, 2, 0)"),
    (dict(logits=np.array([[np.inf]])), ValueError, "logits holds inf"),
    (dict(logits=np.array([[1.0, 2.0]])), ValueError, "logits must be (B, F) = (1, 1)"),
    (dict(height=0), ValueError, "height must be from 1 to"),
    (dict(width=-3), ValueError, "width must be from 1 to"),
    (dict(height=1 << 20), ValueError, "height must be from 1 to"),
    (dict(width=8.0), TypeError, "width must be an int"),
    (dict(sigma=0.0), ValueError, "sigma must be a finite number > 0"),
    (dict(epsilon=-1.0), ValueError, "epsilon must be a finite number ≥ 0"),
    (dict(max_faces=0), ValueError, "max_faces must be None or an int ≥ 1"),
])
def test_silhouette_refuses_by_name(kw, error, needle):
    with pytest.raises(error) as e:
        silhouette(**kw)
    assert needle in str(e.value)


def test_non_contiguous_read_only_and_float32_arrays_are_read_as_copies():
    wide = np.zeros((1, 3, 4))
    wide[..., ::2] = V
    strided = wide[..., ::2]
    assert not strided.flags.c_contiguous
    ro = V.copy()
    ro.setflags(write=False)
    want = silhouette()
    assert np.array_equal(silhouette(vertices=strided), want)
    assert np.array_equal(silhouette(vertices=ro), want)
    assert np.allclose(silhouette(vertices=V.astype(np.float32)), want, atol=1e-6)


def test_an_empty_mesh_renders_zeros():
    img = silhouette(faces=np.zeros((0, 3), np.int64), logits=np.zeros((1, 0)))
    assert img.shape == (1, 8, 8) and not img.any()


def test_the_other_functions_name_their_arguments():
    with pytest.raises(ValueError, match="points must hold at least 3 points"):
        delaunay.triangulate(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"surface must be \(V, V\) = \(3, 3\)"):
        delaunay.face_scores(V[0], np.zeros((3, 4)))
    with pytest.raises(ValueError, match="grad has 2 values for 1 faces"):
        metrics.knupp_shape_backward(V[0], F, np.zeros(2))
    with pytest.raises(ValueError, match="pred has shape"):
        raster.soft_iou(np.zeros((2, 4)), np.zeros((2, 5)))
    with pytest.raises(ValueError, match="method must be one of model, classical, refined"):
        mesh_image(np.zeros((8, 8)), "triangle")
    with pytest.raises(ValueError, match="image holds nan"):
        mesh_image(np.full((8, 8), np.nan), "classical")
    with pytest.raises(ValueError, match="max_vertices must be None or an int ≥ 3"):
        mesh_image(np.zeros((8, 8)), "classical", max_vertices=2)
    # What only Rust can judge comes back as its message.
    img = np.zeros((28, 28))
    for k in range(6):
        img[2 + 4 * k:4 + 4 * k, 2:26:4] = 1.0
    with pytest.raises(ValueError, match="over the budget of 12"):
        mesh_image(img, "classical", max_vertices=12)
    with pytest.raises(ValueError, match="tolerance"):
        mesh_image(img, "classical", tolerance=-1.0)
    for bad in (-1, 0.5, True):
        with pytest.raises(ValueError, match="min_feature must be None or an int ≥ 0"):
            mesh_image(img, "model", min_feature=bad)
    for bad in (-1, 0.5, True):
        with pytest.raises(ValueError, match="smooth_boundary must be None or an int ≥ 0"):
            mesh_image(img, "model", smooth_boundary=bad)
    with pytest.raises(ValueError, match="view must be None, 28 or 56"):
        model.train("unused", view=42)
    for bad in (4, 513, 112.0, True):
        with pytest.raises(ValueError, match="render must be None or an int from 8 to 512"):
            model.train("unused", render=bad)
    with pytest.raises(ValueError, match="regions must be True or False"):
        mesh_image(img, "classical", regions="yes")
    with pytest.raises(ValueError, match="not by model"):
        mesh_image(img, "model", regions=True)
    rgb = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ValueError, match="pass regions=True"):
        mesh_image(rgb, "classical")
    with pytest.raises(TypeError, match="must be uint8"):
        mesh_image(rgb.astype(np.float64), "classical", regions=True)
    with pytest.raises(ValueError, match=r"\(H, W, 3\) or \(H, W, 4\)"):
        mesh_image(np.zeros((8, 8, 2), np.uint8), "classical", regions=True)
    with pytest.raises(ValueError, match="at least one pixel"):
        mesh_image(np.zeros((0, 8, 3), np.uint8), "classical", regions=True)
    with pytest.raises(ValueError, match="tolerance"):
        mesh_image(img, "classical", regions=True, tolerance=float("nan"))


def test_the_fused_silhouette_iou_names_its_target():
    with pytest.raises(ValueError, match="target has 3 images for a batch of 1"):
        raster.silhouette_iou(V, F, L, np.zeros((3, 8, 8)))
    with pytest.raises(ValueError, match="target must have 3 dimensions"):
        raster.silhouette_iou(V, F, L, np.zeros(8))
    with pytest.raises(ValueError, match="target's height must be from 1"):
        raster.silhouette_iou(V, F, L, np.zeros((1, 0, 8)))
    with pytest.raises(ValueError, match="target holds nan at index"):
        raster.silhouette_iou(V, F, L, np.full((8, 8), np.nan))
    with pytest.raises(TypeError, match="target must be floating point"):
        raster.silhouette_iou(V, F, L, np.zeros((8, 8), np.int64))
    with pytest.raises(ValueError, match="grad has 2 values for a batch of 1"):
        raster.silhouette_iou_backward(V, F, L, np.zeros((8, 8)), np.zeros(2))


def test_torch_ops_refuse_wrong_devices_and_wrong_grads():
    torch = pytest.importorskip("torch")
    import meshformer.torch as mt

    v, f, lg = torch.tensor(V), torch.tensor(F), torch.tensor(L)
    with pytest.raises(ValueError, match="target requires grad"):
        mt.soft_iou(torch.rand(1, 4), torch.rand(1, 4, requires_grad=True))
    with pytest.raises(ValueError, match="target requires grad"):
        mt.silhouette_iou(v, f, lg, torch.rand(8, 8, dtype=torch.float64, requires_grad=True))
    with pytest.raises(TypeError, match="faces must hold integers"):
        mt.soft_silhouette(v, f.double(), lg, 8, 8)
    # A tensor off the CPU (a CUDA one where there is a GPU; here the meta device, which
    # only the kernel's device check can tell apart) is refused with the reason.
    with pytest.raises(ValueError, match="is on meta: meshformer's ops run on the CPU"):
        mt._np(v.to("meta"), "vertices")
