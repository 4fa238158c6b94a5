"""Building a hand: the factories load and derive; the constructor only takes derived data."""

from __future__ import annotations

import copy

import pytest
import torch

from intermash_core.errors import HandAssetError, UsageError
from intermash_hands.derive import fill_manifest
from intermash_hands.description import load_description, mirror_description
from intermash_hands.embodiment import Embodiment, load_embodiment
from intermash_hands.manifest import load_manifest
from intermash_hands.registry import builtin_hands_dir


def test_from_manifest_derives_on_a_copy():
    m = load_manifest(builtin_hands_dir() / "allegro_left")  # mirror only: everything else is derived
    before = copy.deepcopy(m)
    h = Embodiment.from_manifest(m, dtype="float64")
    assert m == before and h.manifest is not m
    assert (
        h.manifest.fingers
        and h.manifest.palm_normal is not None
        and h.description.notes[-1].startswith("mirror")
    )


def test_constructor_takes_loaded_and_derived_data():
    m = load_manifest(builtin_hands_dir() / "allegro_left")
    desc = mirror_description(load_description(m.model_path), m.mirror)
    with pytest.raises(HandAssetError, match="allegro_left/hand.yaml: base_link is not set.*from_manifest"):
        Embodiment(m, desc)
    fill_manifest(m, desc)
    h = Embodiment(m, desc, dtype="float64")
    ref = load_embodiment(builtin_hands_dir() / "allegro_left", dtype="float64")
    q = ref.random_q(4, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(h.link_poses(q), ref.link_poses(q), rtol=0, atol=0)
    with pytest.raises(UsageError, match="needs the loaded RobotDescription, got str"):
        Embodiment(m, "cpu")


def test_load_embodiment_is_cached_per_device_and_dtype():
    p = builtin_hands_dir() / "barrett"
    a, b = load_embodiment(p, dtype="float64"), load_embodiment(p / "hand.yaml", dtype="float64")
    assert a is b and load_embodiment(p, dtype="float32").dtype == torch.float32
