import numpy as np
import pytest

from mjxfoot.errors import ModelFormatError
from mjxfoot.model import foot_mesh as fm
from mjxfoot.model.build import MESH_DIR


@pytest.fixture(scope="module")
def generated():
    return fm.generate_foot_mesh("r")


def test_counts_rim_and_bbox(generated):
    assert generated.vertices.shape == (223, 3)
    assert generated.faces.shape == (426, 3)
    loops = fm.boundary_loops(generated.faces)
    assert len(loops) == 1 and len(loops[0]) == 18
    extent = generated.vertices.max(0) - generated.vertices.min(0)
    np.testing.assert_allclose(extent, [0.298, 0.116, 0.120], atol=1e-9)
    assert generated.to_trimesh().is_winding_consistent


def test_rim_is_at_the_ankle_and_sole_is_low(generated):
    z = generated.vertices[:, 2] - generated.vertices[:, 2].min()
    assert z[generated.rim].min() > 0.06  # the rim sits up at the leg, away from the ground
    assert (z < 0.01).sum() >= 30  # a sole of many vertices near the ground


def test_left_is_mirror_of_right(generated):
    left = fm.mirror(generated)
    np.testing.assert_allclose(left.vertices[:, 1], -generated.vertices[:, 1])
    fm.validate_foot_mesh(left, "left")
    normals_r = generated.to_trimesh().face_normals
    normals_l = left.to_trimesh().face_normals
    np.testing.assert_allclose(normals_l[:, 1], -normals_r[:, 1], atol=1e-9)


def test_shipped_obj_matches_generator(generated):
    shipped = fm.load_obj(MESH_DIR / "foot_r.obj", "r")
    np.testing.assert_allclose(shipped.vertices, generated.vertices, atol=2e-6)
    np.testing.assert_array_equal(shipped.faces, generated.faces)


def test_wrong_counts_rejected(generated, tmp_path):
    bad = fm.FootMesh(generated.vertices, generated.faces[:-2], generated.rim)
    path = fm.save_obj(bad, tmp_path / "bad.obj")
    with pytest.raises(ModelFormatError, match="bad.obj.*426"):
        fm.load_obj(path)


def test_non_manifold_rejected(generated):
    faces = generated.faces.copy()
    a, b, _ = faces[0]
    # a third triangle on edge (a, b): a non-manifold edge
    other = np.setdiff1d(np.arange(223), faces[0])[0]
    faces[-1] = [a, b, other]
    with pytest.raises(ModelFormatError, match="non-manifold|rim|wound"):
        fm.validate_foot_mesh(fm.FootMesh(generated.vertices, faces, generated.rim), "x.obj")


def test_missing_file_names_the_fix(tmp_path):
    with pytest.raises(ModelFormatError, match="foot-mesh"):
        fm.load_obj(tmp_path / "nope.obj")
