"""Shared fixtures: the model is compiled once per session; JAX's compile cache is on."""

import hashlib

import pytest

from mjxfoot.errors import ModelNotFoundError
from mjxfoot.jax_setup import setup_jax
from mjxfoot.paths import MODELS

setup_jax()


def _shipped_digests() -> dict:
    return {str(p.relative_to(MODELS)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(MODELS.rglob("*")) if p.is_file()}


@pytest.fixture(scope="session", autouse=True)
def shipped_files_unchanged():
    """No test may write into models/ (a test's 4-group DynSyn grouping once replaced the
    shipped one, and a commit carried it)."""
    before = _shipped_digests()
    yield
    after = _shipped_digests()
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    assert not changed, f"the tests changed shipped files under models/: {changed}"


@pytest.fixture(scope="session")
def model_dir():
    from mjxfoot.model.musculoskeletal import find_model_dir

    try:
        return find_model_dir()
    except ModelNotFoundError as err:
        pytest.skip(f"MS-Human-700 not available here ({err})")


@pytest.fixture(scope="session")
def built(model_dir):
    from mjxfoot.model.build import build

    return {v: build(v, model_dir=model_dir) for v in ("rigid", "flex", "flex-native")}


@pytest.fixture(scope="session")
def right_foot():
    from mjxfoot.model.build import foot_meshes

    return foot_meshes()["r"]
