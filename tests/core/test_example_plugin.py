"""The example third-party plugin in docs/examples installs into the venv and appears in `intermash plugins`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from intermash_core.testing import ObjectSetContract, RepresentationContract

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "intermash-example-plugin"


def _pip(*args):
    return subprocess.run([sys.executable, "-m", "pip", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def installed_example():
    import os

    r = _pip("install", "--no-deps", "--no-build-isolation", "--no-index", "-q", str(EXAMPLE))
    if r.returncode != 0:
        r = _pip("install", "--no-deps", "-q", str(EXAMPLE))
    assert r.returncode == 0, r.stderr
    from intermash_core.plugins import reset_plugin_manager

    from ..conftest import project_plugins

    before = os.environ["INTERMASH_LOAD_PLUGINS"]
    os.environ["INTERMASH_LOAD_PLUGINS"] = ",".join(project_plugins() + ["example"])
    reset_plugin_manager()
    yield
    os.environ["INTERMASH_LOAD_PLUGINS"] = before
    _pip("uninstall", "-y", "-q", "intermash-example-plugin")
    reset_plugin_manager()


def test_session_loads_only_the_project_plugins():
    """An entry point installed in the environment but not part of the project is not loaded by the tests."""
    from intermash_core.plugins import get_plugin_manager, reset_plugin_manager

    from ..conftest import project_plugins

    reset_plugin_manager()
    names = sorted(n for n, _ in get_plugin_manager().list_name_plugin())
    assert names == project_plugins()


def test_example_plugin_appears_in_intermash_plugins(installed_example):
    exe = Path(sys.executable).with_name("intermash")
    out = subprocess.run([str(exe), "plugins", "--json"], capture_output=True, text=True, check=True).stdout
    rows = json.loads(out)["object_sets"]
    row = next(r for r in rows if r["name"] == "example_cubes")
    assert row["plugin"] == "example" and row["distribution"] == "intermash-example-plugin"
    rep = next(r for r in json.loads(out)["representations"] if r["name"] == "example_centroids")
    assert rep["plugin"] == "example" and rep["distribution"] == "intermash-example-plugin"


class TestExampleCubes(ObjectSetContract):
    @pytest.fixture(autouse=True)
    def _installed(self, installed_example):
        pass

    def make_object_set(self):
        from intermash_core import create

        return create("object_sets", "example_cubes")


def _example_grasps(n=3):
    """(hand, grasps, objects): the allegro template hand 8-10 cm from the example cubes, palm toward them."""
    import numpy as np

    from intermash_core import GraspBatch, create

    hand = create("hands", "allegro", {"dtype": "float64"})
    objects = create("object_sets", "example_cubes")
    pose = np.tile(np.eye(4), (n, 1, 1))
    pose[:, :3, 3] = [[-0.08, 0.0, -0.06], [-0.09, 0.01, -0.06], [-0.10, 0.0, -0.05]][:n]
    q = np.tile(hand.template_q.numpy(), (n, 1))
    return hand, GraspBatch("allegro", hand.joint_names, objects.ids()[:n], np.ones(n), pose, q), objects


class TestExampleCentroids(RepresentationContract):
    """The example's representation passes the same contract as the built-in ones."""

    round_trip_tol_m = 0.05  # one decoded point per anchor (about 0.022 m on these inputs)

    @pytest.fixture(scope="class")
    @classmethod
    def encoded(cls, installed_example):  # the contract's class-scoped fixture, after the install
        rep = cls.make_representation()
        hand, grasps, objects = cls.make_inputs()
        return rep, hand, grasps, objects, rep.encode(hand, grasps, objects)

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        from intermash_core import create

        return create("representations", "example_centroids", {"device": device, "dtype": dtype})

    @classmethod
    def make_inputs(cls):
        return _example_grasps()
