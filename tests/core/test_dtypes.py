"""One dtype parser (``intermash_core.dtypes``): every component gives the same usage error for a dtype it does
not compute in, naming itself, the value and what it accepts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from intermash_core import create
from intermash_core.dtypes import torch_dtype
from intermash_core.errors import ConfigError


@pytest.mark.parametrize("value", ["float32", "float", torch.float32])
def test_float32_names(value):
    assert torch_dtype(value, "x") is torch.float32


@pytest.mark.parametrize("value", ["float64", "double", torch.float64])
def test_float64_names(value):
    assert torch_dtype(value, "x") is torch.float64


@pytest.mark.parametrize("value", ["float16", "bfloat16", torch.float16, "f32", None, 32])
def test_anything_else_is_a_config_error(value):
    with pytest.raises(ConfigError, match=r"where: dtype must be float32 or float64, got"):
        torch_dtype(value, "where")


@pytest.fixture(scope="module")
def mano_model(tmp_path_factory):
    from tests.mano.test_mano import synthetic_mano

    path = tmp_path_factory.mktemp("mano") / "m.npz"
    np.savez(path, **synthetic_mano(0))
    return str(path)


def _components(mano_model):
    """(what the error names, a call that builds the component with dtype=float16)."""
    from intermash_ik.ik import IKConfig, PatchIK

    return [
        ("hand 'allegro'", lambda: create("hands", "allegro", {"dtype": "float16"})),
        ("hand 'allegro'", lambda: create("hands", "allegro").to(dtype="float16")),
        ("hand 'mano'", lambda: create("hands", "mano", {"model_path": mano_model, "dtype": "float16"})),
        ("representation 'bps'", lambda: create("representations", "bps", {"dtype": "float16"})),
        ("representation 'intermash'", lambda: create("representations", "intermash", {"dtype": "float16"})),
        ("representation 'vae'", lambda: create("representations", "vae", {"dtype": "float16"})),
        (
            "IK solver 'patch'",
            lambda: PatchIK(
                create("hands", "allegro"), create("representations", "bps"), IKConfig(dtype="float16")
            ),
        ),
    ]


def test_every_component_refuses_float16_naming_itself(mano_model):
    for name, make in _components(mano_model):
        with pytest.raises(ConfigError) as e:
            make()
        assert str(e.value) == f"{name}: dtype must be float32 or float64, got 'float16'", str(e.value)
