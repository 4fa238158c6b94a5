"""Shared fixtures. Caches and the user's intermash home go to temporary folders, never ../shared."""

from __future__ import annotations

import os
import signal
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_ASSETS = REPO.parent / "shared" / "assets"

# Before anything imports intermash: a private home (user hands, user config) and caches for the test run.
_TMP = Path(tempfile.mkdtemp(prefix="intermash-tests-"))
os.environ["INTERMASH_HOME"] = str(_TMP / "home")
os.environ.pop("INTERMASH_CONFIG", None)
os.environ.pop("INTERMASH_HAND_DIRS", None)
os.environ.setdefault("INTERMASH_CACHE_DIR", str(REPO / ".cache" / "intermash"))
os.environ.setdefault("MPLCONFIGDIR", str(REPO / ".cache" / "matplotlib"))
os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(REPO / ".cache" / "torchinductor"))
os.environ.setdefault("XDG_CACHE_HOME", str(REPO / ".cache" / "xdg"))
# the reference assets are named, never derived from the code's location (intermash_core.locations)
os.environ.setdefault("INTERMASH_SHARED_ASSETS", str(SHARED_ASSETS))
# A test run started in the background of a non-interactive shell (`nohup make test &`, some CI runners) inherits
# SIGINT ignored, and so would every process a test starts: the Ctrl-C tests would see no interrupt. A Python
# handler is reset to the default on exec, so installing one here gives the test's children a working Ctrl-C.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
if os.environ.get("PYTEST_XDIST_WORKER"):
    # `make test` runs two test processes on two cores: one torch/OpenMP thread each (their subprocesses inherit it)
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")


def project_plugins() -> list[str]:
    """The entry-point names of this project's own plugins (``[project.entry-points.intermash]``)."""
    import tomllib

    with open(REPO / "pyproject.toml", "rb") as f:
        return sorted(tomllib.load(f)["project"]["entry-points"]["intermash"])


# The test session loads exactly the project's plugins, whatever else is installed in the environment; a test
# that installs the example plugin adds it for that test (tests/core/test_example_plugin.py).
os.environ["INTERMASH_LOAD_PLUGINS"] = ",".join(project_plugins())


@pytest.fixture(scope="session")
def shared_assets() -> Path:
    """``../shared/assets``; tests that need it skip (naming the path) when it is absent."""
    if not SHARED_ASSETS.is_dir():
        pytest.skip(f"reference assets not found at {SHARED_ASSETS}")
    return SHARED_ASSETS


@pytest.fixture
def fresh_registry():
    """Forget collected components before and after a test that changes plugins or hand folders."""
    from intermash_core.plugins import reset_plugin_manager

    reset_plugin_manager()
    yield
    reset_plugin_manager()


@pytest.fixture(scope="session")
def asset_hands(shared_assets, tmp_path_factory):
    """The real hands in ../shared/assets, added with ``intermash hand add`` (no code), by name."""
    from intermash_core.plugins import reset_plugin_manager
    from intermash_hands.cli import add_hand

    out = tmp_path_factory.mktemp("asset-hands")
    specs = {
        "ref_allegro": "hands/allegro/allegro_hand_right.urdf",
        "ref_shadow": "hands/shadowhand/shadow_hand_right.urdf",
        "ref_barrett": "hands/barrett/model.urdf",
        "ref_shadow_sr_grasp": "hands/shadowhand_sr_grasp/urdf/shadowhand.urdf",
        "ref_shadow_mjcf": "hands/shadowhand_dexgraspnet_mjcf/mjcf/shadow_hand_wrist_free.xml",
    }
    paths = {}
    for name, rel in specs.items():
        mp, _ = add_hand(shared_assets / rel, name, out=out, force=True)
        paths[name] = mp
    reset_plugin_manager()
    return paths


# The longest test files, longest first (seconds per file summed from `pytest -n 2 --dist loadfile --durations=0`
# on the idle 2-core machine, 2026-12-17). `make test` hands whole files to its two processes in collection order
# (`--no-loadscope-reorder`: pytest-xdist would otherwise order files by their number of tests, which sends the
# long files with few tests last); starting with the long ones keeps one process from running the last long file
# alone at the end (longest-first scheduling). Only the order of files changes; the tests inside a file keep theirs.
LONG_FILES_FIRST = (
    "tests/reliability/test_kill_resume.py",  # 98 s
    "tests/evaluation/test_sapien.py",  # 84 s
    "tests/data/test_synthesis.py",  # 61 s
    "tests/generator/test_dit.py",  # 54 s
    "tests/representation/test_contracts.py",  # 42 s
    "tests/ik/test_ik.py",  # 35 s
    "tests/representation/test_intermash.py",  # 30 s
    "tests/pipeline/test_quickstart.py",  # 30 s
    "tests/data/test_tokens.py",  # 26 s
    "tests/evaluation/test_scale_out.py",  # 26 s
    "tests/data/test_refine.py",  # 25 s
    "tests/data/test_dataset.py",  # 20 s
    "tests/hands/test_imports.py",  # 17 s
    "tests/viewer/test_viewer.py",  # 17 s
    "tests/data/test_formats.py",  # 15 s
    "tests/core/test_example_plugin.py",  # 13 s
    "tests/hands/test_contract.py",  # 12 s
    "tests/core/test_cli.py",  # 12 s
    "tests/reliability/test_findings.py",  # 11 s
)


def pytest_collection_modifyitems(config, items):
    rank = {f: i for i, f in enumerate(LONG_FILES_FIRST)}

    def key(item):
        rel = Path(str(item.fspath)).resolve().relative_to(REPO).as_posix()
        return rank.get(rel, len(rank))

    items.sort(key=key)  # stable: the order within a file, and of the other files, is kept
