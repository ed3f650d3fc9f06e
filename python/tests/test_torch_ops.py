"""gradcheck (float64, central differences) and opcheck for every op, on random meshes and on
the nasty cases of the Rust tests: a zero-area face, a vertex on a pixel centre, culled pairs,
a face limit that binds; and the op against eq. 7 written in plain PyTorch."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
import meshformer.torch as mt  # noqa: E402
from reference import soft_silhouette as reference_silhouette  # noqa: E402

F64 = torch.float64


def random_mesh(batch=2, v=6, f=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    verts = (torch.rand(batch, v, 2, generator=g, dtype=F64) * 1.6 - 0.8).requires_grad_()
    faces = torch.stack([torch.randperm(v, generator=g)[:3] for _ in range(f)])
    logits = (torch.randn(batch, f, generator=g, dtype=F64) * 2).requires_grad_()
    return verts, faces, logits


def nasty_meshes():
    # A sliver of area ~1e-5 (three nearly collinear vertices) and a face far outside the
    # image, whose pairs are all culled at ε > 0.
    verts = torch.tensor([[[-0.3, -0.5], [0.5, -0.4], [0.1, 0.6],
                           [-0.9, -0.8], [-0.5, -0.68], [0.0, -0.5299],
                           [3.0, 3.0], [3.2, 3.0], [3.0, 3.3]]], dtype=F64, requires_grad=True)
    faces = torch.tensor([[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    logits = torch.tensor([[1.0, 2.0, 0.5]], dtype=F64, requires_grad=True)
    return verts, faces, logits


def test_a_vertex_on_a_pixel_centre_has_a_finite_gradient_and_is_smooth_beside_it():
    # Pixel (2, 2) of an 8 × 8 image is centred at (−0.375, −0.375): the distance has a kink
    # there (the one-sided derivatives differ), so the gradient is checked finite; 1e-3 away
    # the kink is gone and gradcheck passes.
    f, lg = torch.tensor([[0, 1, 2]]), torch.tensor([[1.0]], dtype=F64)
    for x in (-0.375, -0.374):
        v = torch.tensor([[[x, x], [0.5, -0.4], [0.1, 0.6]]], dtype=F64, requires_grad=True)
        img = mt.soft_silhouette(v, f, lg, 8, 8, sigma=0.1, epsilon=0.0)
        (g,) = torch.autograd.grad(img.sum(), v)
        assert torch.isfinite(g).all()
    fn = lambda v: mt.soft_silhouette(v, f, lg, 8, 8, sigma=0.1, epsilon=0.0)  # noqa: E731
    assert torch.autograd.gradcheck(fn, (v,), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_an_exactly_degenerate_face_renders_nothing_and_gets_no_gradient():
    v = torch.tensor([[[-0.5, -0.5], [0.0, 0.0], [0.5, 0.5]]], dtype=F64, requires_grad=True)
    lg = torch.tensor([[3.0]], dtype=F64, requires_grad=True)
    img = mt.soft_silhouette(v, torch.tensor([[0, 1, 2]]), lg, 8, 8, sigma=0.1, epsilon=0.0)
    assert torch.equal(img, torch.zeros_like(img))
    gv, gl = torch.autograd.grad(img.sum(), (v, lg))
    assert torch.equal(gv, torch.zeros_like(gv)) and torch.equal(gl, torch.zeros_like(gl))


CASES = [("random", random_mesh()), ("random-b1", random_mesh(1, 5, 3, seed=3)), ("nasty", nasty_meshes())]


@pytest.mark.parametrize("name,mesh", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("epsilon,max_faces", [(0.0, None), (1e-4, None), (0.0, 1)])
def test_silhouette_gradcheck_and_opcheck(name, mesh, epsilon, max_faces):
    v, f, lg = mesh
    # σ large enough that a pixel's distance changes smoothly within the step.
    fn = lambda v, lg: mt.soft_silhouette(v, f, lg, 8, 8, sigma=0.1, epsilon=epsilon, max_faces=max_faces)  # noqa: E731
    assert torch.autograd.gradcheck(fn, (v, lg), eps=1e-6, atol=1e-5, rtol=1e-4)
    res = torch.library.opcheck(torch.ops.meshformer.soft_silhouette.default,
                                (v, f[None], lg, 8, 8, 0.1, epsilon, -1 if max_faces is None else max_faces))
    assert all(r == "SUCCESS" for r in res.values()), res


def test_silhouette_equals_eq7_in_plain_pytorch_with_its_gradients():
    v, f, lg = random_mesh(3, 8, 6, seed=5)
    ours = mt.soft_silhouette(v, f, lg, 12, 10, sigma=0.05, epsilon=0.0)
    ref = reference_silhouette(v, f, lg, 12, 10, 0.05)
    assert torch.allclose(ours, ref, atol=1e-12)
    w = torch.rand(ref.shape, dtype=F64, generator=torch.Generator().manual_seed(1))
    g_ours = torch.autograd.grad((ours * w).sum(), (v, lg))
    g_ref = torch.autograd.grad((ref * w).sum(), (v, lg))
    for a, b in zip(g_ours, g_ref):
        assert torch.allclose(a, b, atol=1e-9), (a - b).abs().max()


def test_per_item_faces_equal_running_each_item_alone():
    v, _, lg = random_mesh(2, 6, 4, seed=2)
    faces = torch.stack([torch.tensor([[0, 1, 2], [1, 2, 3], [3, 4, 5], [0, 2, 4]]),
                         torch.tensor([[5, 4, 3], [0, 1, 5], [2, 3, 4], [1, 3, 5]])])
    both = mt.soft_silhouette(v, faces, lg, 8, 8)
    for b in range(2):
        alone = mt.soft_silhouette(v[b:b + 1], faces[b], lg[b:b + 1], 8, 8)
        assert torch.equal(both[b], alone[0])


def test_float32_is_computed_in_float64_and_returned_in_float32():
    v, f, lg = random_mesh()
    out32 = mt.soft_silhouette(v.detach().float(), f, lg.detach().float(), 8, 8)
    out64 = mt.soft_silhouette(v.detach(), f, lg.detach(), 8, 8)
    assert out32.dtype == torch.float32
    assert torch.allclose(out32.double(), out64, atol=1e-6)


def test_soft_iou_gradcheck_and_opcheck():
    g = torch.Generator().manual_seed(4)
    pred = torch.rand(3, 5, 6, dtype=F64, generator=g).requires_grad_()
    target = (torch.rand(3, 5, 6, dtype=F64, generator=g) > 0.5).to(F64)
    assert torch.autograd.gradcheck(lambda p: mt.soft_iou(p, target), (pred,))
    res = torch.library.opcheck(torch.ops.meshformer.soft_iou.default, (pred, target))
    assert all(r == "SUCCESS" for r in res.values()), res
    manual = (pred * target).sum((1, 2)) / ((pred + target - pred * target).sum((1, 2)) + 1e-6)
    assert torch.allclose(mt.soft_iou(pred, target), manual, atol=1e-12)


@pytest.mark.parametrize("name,mesh", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("epsilon,max_faces", [(0.0, None), (1e-4, None), (0.0, 1)])
def test_fused_silhouette_iou_gradcheck_and_opcheck(name, mesh, epsilon, max_faces):
    v, f, lg = mesh
    g = torch.Generator().manual_seed(6)
    target = (torch.rand(v.shape[0], 8, 8, dtype=F64, generator=g) > 0.5).to(F64)
    fn = lambda v, lg: mt.silhouette_iou(v, f, lg, target, sigma=0.1, epsilon=epsilon, max_faces=max_faces)  # noqa: E731
    assert torch.autograd.gradcheck(fn, (v, lg), eps=1e-6, atol=1e-5, rtol=1e-4)
    res = torch.library.opcheck(torch.ops.meshformer.silhouette_iou.default,
                                (v, f[None], lg, target, 0.1, epsilon, -1 if max_faces is None else max_faces))
    assert all(r == "SUCCESS" for r in res.values()), res


@pytest.mark.parametrize("shared", [False, True])
def test_fused_silhouette_iou_is_the_two_ops_composed_bit_for_bit(shared):
    v, f, lg = random_mesh(3, 8, 6, seed=9)
    g = torch.Generator().manual_seed(2)
    one = torch.rand(1, 10, 12, dtype=F64, generator=g)
    # A shared target: one image expanded over the batch (read without a copy) or given once.
    target = one.expand(3, 10, 12) if shared else torch.rand(3, 10, 12, dtype=F64, generator=g)
    w = torch.rand(3, dtype=F64, generator=g)
    fused = mt.silhouette_iou(v, f, lg, target, sigma=0.05, epsilon=1e-4)
    composed = mt.soft_iou(mt.soft_silhouette(v, f, lg, 10, 12, sigma=0.05, epsilon=1e-4), target)
    assert torch.equal(fused, composed)
    gf = torch.autograd.grad((fused * w).sum(), (v, lg))
    gc = torch.autograd.grad((composed * w).sum(), (v, lg))
    for a, b in zip(gf, gc):
        assert torch.equal(a, b)
    if shared:
        assert torch.equal(mt.silhouette_iou(v, f, lg, one[0], sigma=0.05, epsilon=1e-4), fused)


def test_knupp_shape_gradcheck_and_opcheck():
    v, f, _ = random_mesh(2, 6, 4, seed=7)
    assert torch.autograd.gradcheck(lambda v: mt.knupp_shape(v, f), (v,))
    res = torch.library.opcheck(torch.ops.meshformer.knupp_shape.default, (v, f[None]))
    assert all(r == "SUCCESS" for r in res.values()), res


def test_face_scores_gradcheck_and_opcheck():
    g = torch.Generator().manual_seed(8)
    pts = (torch.rand(7, 2, dtype=F64, generator=g) * 2 - 1).requires_grad_()
    surf = torch.randn(7, 7, dtype=F64, generator=g).requires_grad_()
    tri, s = mt.face_scores(pts, surf, flips=True, k=4)
    assert tri.dtype == torch.int64 and tri.shape == (s.shape[0], 3)
    # Away from the min's switch and the kNN's reorderings the scores are smooth.
    assert torch.autograd.gradcheck(lambda p, q: mt.face_scores(p, q, True, 4)[1], (pts, surf),
                                    eps=1e-7, atol=1e-5, rtol=1e-4)
    res = torch.library.opcheck(torch.ops.meshformer.face_scores.default, (pts, surf, True, 4, 1e-2),
                                test_utils=("test_schema", "test_autograd_registration", "test_faketensor"))
    assert all(r == "SUCCESS" for r in res.values()), res


def test_the_kept_forward_changes_no_bit_of_the_backward():
    """The backward reuses the last forward's rasterizers when its inputs are the same; the
    gradient equals the one computed after a fresh rasterization, bit for bit, and other
    inputs in between are not confused with them."""
    from meshformer import raster

    rng = np.random.default_rng(3)
    v = rng.uniform(-0.9, 0.9, (3, 9, 2))
    f = np.array([[[0, 1, 2], [2, 3, 4], [4, 5, 6], [6, 7, 8], [1, 3, 5]]] * 3)
    lg = rng.normal(size=(3, 5))
    g = rng.normal(size=(3, 20, 24))
    raster.soft_silhouette(v, f, lg, 20, 24, 1e-2, 1e-4)
    kept = raster.soft_silhouette_backward(v, f, lg, g, 1e-2, 1e-4)
    fresh = raster.soft_silhouette_backward(v, f, lg, g, 1e-2, 1e-4)
    raster.soft_silhouette(v + 0.01, f, lg, 20, 24, 1e-2, 1e-4)
    other = raster.soft_silhouette_backward(v, f, lg, g, 1e-2, 1e-4)
    for a, b, c in zip(kept, fresh, other):
        assert np.array_equal(a, b) and np.array_equal(a, c)
    # A backward at other options after a forward is rasterized at its own.
    raster.soft_silhouette(v, f, lg, 20, 24, 1e-2, 1e-4)
    wide = raster.soft_silhouette_backward(v, f, lg, g, 5e-2, 1e-4)
    assert not np.array_equal(wide[0], kept[0])


def _paths(run):
    """``run(direct)`` on the eager path and through the registered op (``_direct`` forced
    off): the values and every input's gradient of both."""
    out = []
    for direct in (True, False):
        saved = mt._direct
        if not direct:
            mt._direct = lambda *t: False
        try:
            out.append(run())
        finally:
            mt._direct = saved
    return out


@pytest.mark.parametrize("name,mesh", CASES, ids=[c[0] for c in CASES])
def test_the_eager_path_is_the_registered_op_bit_for_bit(name, mesh):
    v, f, lg = mesh
    target = torch.rand(v.shape[0], 12, 10, dtype=F64, generator=torch.Generator().manual_seed(1))
    ops = {
        "soft_silhouette": lambda: mt.soft_silhouette(v, f, lg, 12, 10),
        "silhouette_iou": lambda: mt.silhouette_iou(v, f, lg, target),
        "soft_iou": lambda: mt.soft_iou(mt.soft_silhouette(v, f, lg, 12, 10), target),
    }
    for op, call in ops.items():
        def run():
            y = call()
            w = torch.linspace(0.5, 1.5, y.numel(), dtype=F64).reshape(y.shape)
            return (y.detach(), *torch.autograd.grad((y * w).sum(), (v, lg)))
        direct, registered = _paths(run)
        for a, b in zip(direct, registered):
            assert torch.equal(a, b), op


def test_the_registered_op_runs_wherever_the_eager_path_cannot():
    v, f, lg = random_mesh()
    assert mt._direct(v, f, lg)
    assert not mt._direct(v.to("meta"), f, lg)
    with torch._subclasses.fake_tensor.FakeTensorMode() as mode:
        fake = mode.from_tensor(v)
        assert not mt._direct(fake, f, lg)
    # A meta tensor gets the op's fake result, its shape.
    assert mt.soft_silhouette(v.to("meta"), f, lg.to("meta"), 8, 8).shape == (2, 8, 8)


def test_a_non_finite_gradient_is_refused_on_the_eager_path():
    v, f, lg = random_mesh()
    img = mt.soft_silhouette(v, f, lg, 8, 8)
    with pytest.raises(ValueError, match="image gradient at pixel 0 is not finite"):
        img.backward(torch.full_like(img, float("nan")))
    iou = mt.silhouette_iou(v, f, lg, torch.ones(8, 8, dtype=F64))
    with pytest.raises(ValueError, match="grad holds nan at index"):
        iou.backward(torch.full_like(iou, float("nan")))
    pred = torch.rand(2, 9, dtype=F64, requires_grad=True)
    iou = mt.soft_iou(pred, torch.rand(2, 9, dtype=F64))
    with pytest.raises(ValueError, match="grad holds inf at index"):
        iou.backward(torch.full_like(iou, float("inf")))
