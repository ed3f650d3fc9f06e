"""Real readers of the files `meshformer mesh` writes: meshio for every mesh format, the
gmsh Python module for MSH, compared with the JSON the same run wrote.

Run from the repository root after `cargo build --release -p meshformer-cli`:
`pytest meshformer-cli/tests/readers` (set MESHFORMER_BIN to use another binary).
"""

import json
import os
import subprocess
from pathlib import Path

import meshio
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
BIN = Path(os.environ.get("MESHFORMER_BIN", ROOT / "target" / "release" / "meshformer"))
FORMATS = ["obj", "msh", "vtu", "ply", "off"]


@pytest.fixture(scope="module", params=["classical", "refined", "model"])
def written(request, tmp_path_factory):
    """The drawing meshed by one method into every format, with its JSON."""
    out = tmp_path_factory.mktemp(request.param)
    subprocess.run(
        [str(BIN), "mesh", str(ROOT / "docs" / "drawing.png"), "--method", request.param,
         "--format", ",".join(FORMATS + ["json"]), "--out", str(out)],
        check=True, capture_output=True,
    )
    j = json.loads((out / "drawing.json").read_text())
    # The y-up pixel frame of the mesh formats, and faces counter-clockwise in it.
    px = np.array(j["vertices_px"], dtype=float).reshape(-1, 2)
    points = np.column_stack([px[:, 0], j["height"] - px[:, 1]])
    faces = np.array(j["faces"], dtype=np.int64).reshape(-1, 3)[:, [0, 2, 1]]
    return out, points, faces


def boundary(faces):
    """The edges of one face only, as that face lists them."""
    seen = {}
    for f in faces:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            seen.setdefault((min(a, b), max(a, b)), []).append((a, b))
    return sorted(tuple(v[0]) for v in seen.values() if len(v) == 1)


def signed_areas(points, faces):
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])


@pytest.mark.parametrize("fmt", FORMATS)
def test_meshio_reads_the_vertices_and_faces_of_the_json(written, fmt):
    out, points, faces = written
    m = meshio.read(out / f"drawing.{fmt}")
    np.testing.assert_allclose(m.points[:, :2], points, rtol=0, atol=1e-9)
    assert np.all(m.points[:, 2] == 0) if m.points.shape[1] == 3 else True
    tri = np.concatenate([c.data for c in m.cells if c.type == "triangle"])
    np.testing.assert_array_equal(tri, faces)
    # Finite-element codes want positive areas: counter-clockwise in the y-up frame.
    assert np.all(signed_areas(points, faces) > 0)


def test_meshio_reads_regions_and_boundary_tags(written):
    out, points, faces = written
    msh = meshio.read(out / "drawing.msh")
    kinds = {c.type: i for i, c in enumerate(msh.cells)}
    phys = msh.cell_data["gmsh:physical"]
    assert set(phys[kinds["triangle"]]) == {1}
    lines = msh.cells[kinds["line"]].data
    assert sorted(map(tuple, lines)) == boundary(faces)
    assert set(phys[kinds["line"]]) == {1}
    assert msh.field_data["boundary"].tolist() == [1, 1]
    assert msh.field_data["region 1"].tolist() == [1, 2]
    vtu = meshio.read(out / "drawing.vtu")
    assert vtu.cell_data["region"][0].tolist() == [1] * len(faces)


@pytest.mark.parametrize("fmt", ["obj", "ply", "off"])
def test_trimesh_reads_the_graphics_formats(written, fmt):
    import trimesh

    out, points, faces = written
    m = trimesh.load(out / f"drawing.{fmt}", process=False)
    # trimesh's OBJ loader drops vertices no face uses (the model's hidden ones): compare
    # each face's corners.
    corners = np.asarray(m.vertices)[np.asarray(m.faces)][:, :, :2]
    np.testing.assert_allclose(corners, points[faces], rtol=0, atol=1e-9)


def test_gmsh_reads_the_msh_file(written):
    import gmsh

    out, points, faces = written
    gmsh.initialize(["-v", "0"])
    try:
        gmsh.open(str(out / "drawing.msh"))
        tags, coords, _ = gmsh.model.mesh.getNodes()
        xyz = coords.reshape(-1, 3)[np.argsort(tags)]
        np.testing.assert_allclose(xyz[:, :2], points, rtol=0, atol=1e-9)
        types, _, nodes = gmsh.model.mesh.getElements(2)
        assert list(types) == [2]
        np.testing.assert_array_equal(nodes[0].reshape(-1, 3) - 1, faces)
        types, _, nodes = gmsh.model.mesh.getElements(1)
        assert sorted(map(tuple, nodes[0].reshape(-1, 2) - 1)) == boundary(faces)
        groups = {gmsh.model.getPhysicalName(d, t): (d, t) for d, t in gmsh.model.getPhysicalGroups()}
        assert groups == {"boundary": (1, 1), "region 1": (2, 1)}
    finally:
        gmsh.finalize()


@pytest.fixture(scope="module")
def regions(tmp_path_factory):
    """The label image (five grey levels) meshed with --regions into MSH, VTU and JSON."""
    out = tmp_path_factory.mktemp("regions")
    subprocess.run(
        [str(BIN), "mesh", str(ROOT / "docs" / "regions.png"), "--method", "classical",
         "--regions", "--max-vertices", "none", "--format", "msh,vtu,json", "--out", str(out)],
        check=True, capture_output=True,
    )
    j = json.loads((out / "regions.json").read_text())
    px = np.array(j["vertices_px"], dtype=float).reshape(-1, 2)
    points = np.column_stack([px[:, 0], j["height"] - px[:, 1]])
    faces = np.array(j["faces"], dtype=np.int64).reshape(-1, 3)[:, [0, 2, 1]]
    return out, points, faces, np.array(j["regions"]), j["region_values"]


def interfaces(faces, regions):
    """Edges between faces of two regions, as the face of the smaller region lists them."""
    seen = {}
    for f, r in zip(faces, regions):
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            seen.setdefault((min(a, b), max(a, b)), []).append((r, (a, b)))
    return sorted(tuple(int(x) for x in min(v)[1]) for v in seen.values()
                  if len(v) == 2 and v[0][0] != v[1][0])


def test_readers_get_every_region_and_the_interfaces(regions):
    import gmsh

    out, points, faces, region, values = regions
    assert sorted(set(region.tolist())) == [1, 2, 3, 4, 5] and len(values) == 5
    msh = meshio.read(out / "regions.msh")
    np.testing.assert_allclose(msh.points[:, :2], points, rtol=0, atol=1e-9)
    tri = [i for i, c in enumerate(msh.cells) if c.type == "triangle"]
    np.testing.assert_array_equal(np.concatenate([msh.cells[i].data for i in tri]), faces)
    phys = msh.cell_data["gmsh:physical"]
    np.testing.assert_array_equal(np.concatenate([phys[i] for i in tri]), region)
    lines = {int(phys[i][0]): sorted(map(tuple, msh.cells[i].data.tolist()))
             for i, c in enumerate(msh.cells) if c.type == "line"}
    assert lines[1] == boundary(faces)
    assert lines[2] == interfaces(faces, region)
    vtu = meshio.read(out / "regions.vtu")
    np.testing.assert_array_equal(vtu.cell_data["region"][0], region)
    gmsh.initialize(["-v", "0"])
    try:
        gmsh.open(str(out / "regions.msh"))
        groups = {gmsh.model.getPhysicalName(d, t): (d, t) for d, t in gmsh.model.getPhysicalGroups()}
        assert groups == {"boundary": (1, 1), "interface": (1, 2),
                          **{f"region {k}": (2, k) for k in range(1, 6)}}
        for k in range(1, 6):
            # Each region's triangles on its own surface entity.
            _, tags, nodes = gmsh.model.mesh.getElements(2, k)
            np.testing.assert_array_equal(nodes[0].reshape(-1, 3) - 1, faces[region == k])
    finally:
        gmsh.finalize()
