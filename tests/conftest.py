"""Shared fixtures: the model is compiled once per session; JAX's compile cache is on."""

import pytest

from mjxfoot.errors import ModelNotFoundError
from mjxfoot.jax_setup import setup_jax

setup_jax()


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
