"""The example third-party plugin in docs/examples installs into the venv and appears in `intermash plugins`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from intermash_core.testing import ObjectSetContract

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


class TestExampleCubes(ObjectSetContract):
    @pytest.fixture(autouse=True)
    def _installed(self, installed_example):
        pass

    def make_object_set(self):
        from intermash_core import create

        return create("object_sets", "example_cubes")
