"""The docstrings' examples (of the installed package) and the tutorial run and assert."""

import doctest
import importlib
import runpy
from pathlib import Path

import pytest

MODULES = ["meshformer.raster", "meshformer.delaunay", "meshformer.metrics", "meshformer.mesh",
           "meshformer.model", "meshformer.torch"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    if name == "meshformer.torch":
        pytest.importorskip("torch")
    mod = importlib.import_module(name)
    failed, tried = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failed == 0


def test_tutorial_fits_a_silhouette_and_meshes_an_image():
    pytest.importorskip("torch")
    out = runpy.run_path(str(Path(__file__).parents[1] / "examples" / "fit_silhouette.py"),
                         run_name="__main__")
    assert out["final_iou"] >= 0.95, out["final_iou"]
    for method in ("model", "classical", "refined"):
        assert out["meshes"][method]["faces"].shape[1] == 3
