"""The SAPIEN evaluator on DexGraspNet's released grasps: protocols, controls, determinism, resume, crashes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from intermash_core import create
from intermash_core.testing import EvaluatorContract

pytestmark = pytest.mark.sapien


# the dexgraspnet protocol's runs are `slow` (make test-all): the default suite checks dro on real data
# dexgraspnet's floor: this subset passes 35 of 40 with the hand's declared inertials, 28 with the hulls' masses
PROTOCOLS = [("dro", 0.45), pytest.param(("dexgraspnet", 0.8), marks=pytest.mark.slow)]


@pytest.mark.parametrize("proto_floor", PROTOCOLS, ids=["dro", "dexgraspnet"])
def test_dexgraspnet_grasps_mostly_pass_both_protocols(dgn_subset, proto_floor):
    hand, grasps, objects = dgn_subset
    proto, floor = proto_floor  # full set: 55 % and 81 % (docs/evaluation.md)
    rep = create("evaluators", "sapien", {"protocol": proto, "workers": 0}).evaluate(hand, grasps, objects)
    s = rep.summary
    assert s.errors == 0 and s.n == len(grasps)
    assert s.success_rate >= floor, f"{proto}: {s.success_rate:.2f}"
    assert s.suc1 >= s.suc6 and 0 <= s.penetration_mm_mean <= 5.0
    assert s.contacts_mean >= 2


@pytest.mark.parametrize("proto", ["dro", pytest.param("dexgraspnet", marks=pytest.mark.slow)])
def test_controls_fail(dgn_subset, proto):
    from intermash_sapien.controls import moved_away, opened
    from intermash_sapien.spec import load_spec

    hand, grasps, objects = dgn_subset
    sub = grasps.select(np.arange(0, len(grasps), 2))
    ev = create("evaluators", "sapien", {"protocol": proto, "workers": 0})
    moved = moved_away(hand, sub, 0.05, objects, spec=load_spec(proto) if proto == "dro" else None)
    for ctrl in (moved, opened(hand, sub, load_spec("dro"))):
        s = ev.evaluate(hand, ctrl, objects).summary
        # full set: at most 1.8 % survive (enclosing grasps that no 5 cm move frees; docs/evaluation.md)
        assert s.success_rate <= 0.05, (proto, ctrl.meta["control"], s.success_rate)


def test_same_inputs_same_summary_across_worker_counts(dgn_subset, tmp_path):
    hand, grasps, objects = dgn_subset
    sub = grasps.select(np.arange(0, len(grasps), 4))
    a = create("evaluators", "sapien", {"protocol": "dro", "workers": 0}).evaluate(hand, sub, objects).summary
    b = (
        create("evaluators", "sapien", {"protocol": "dro", "workers": 2})
        .evaluate(hand, sub, objects, out_dir=tmp_path)
        .summary
    )
    assert json.dumps(a.results_json(), sort_keys=True) == json.dumps(b.results_json(), sort_keys=True)


def test_the_callers_hand_dtype_does_not_change_a_result(dgn_subset):
    """The evaluator simulates in float64 whatever hand it is given: a float32 hand gives the displacements of the
    float64 one, to the bit (it used to cast float32's rounded limits and FK back up, and PhysX turned the 1e-8
    difference into other displacements for most grasps and other outcomes for marginal ones)."""
    hand, grasps, objects = dgn_subset
    sub = grasps.select(np.arange(0, len(grasps), 8))
    ev = create("evaluators", "sapien", {"protocol": "dro", "workers": 0})
    a = ev.evaluate(hand, sub, objects).summary
    b = ev.evaluate(hand.to(dtype="float32"), sub, objects).summary
    assert json.dumps(a.results_json(), sort_keys=True) == json.dumps(b.results_json(), sort_keys=True)


_CRASHING_WORKER = """
import os

if os.environ.get("TEST_EVAL_CRASH_INDEX"):  # a spawned evaluator worker: die abruptly on that grasp
    from intermash_sapien import evaluator as _ev

    _run = _ev._Evaluation.run

    def _crashing_run(self, index, *args, **kwargs):
        if str(index) == os.environ["TEST_EVAL_CRASH_INDEX"]:
            os._exit(3)
        return _run(self, index, *args, **kwargs)

    _ev._Evaluation.run = _crashing_run
"""


def test_a_crashing_worker_loses_only_that_grasp(dgn_subset, monkeypatch, tmp_path):
    """A worker that dies mid-grasp (os._exit) costs that grasp only. The crash is injected from here, not by a hook
    in the library: a ``sitecustomize`` on the spawned workers' PYTHONPATH wraps their evaluation of grasp 2."""
    import os

    hand, grasps, objects = dgn_subset
    sub = grasps.select(np.arange(0, 6))
    (tmp_path / "sitecustomize.py").write_text(_CRASHING_WORKER)
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")]))
    )
    monkeypatch.setenv("TEST_EVAL_CRASH_INDEX", "2")
    rep = create("evaluators", "sapien", {"protocol": "dro", "workers": 2}).evaluate(hand, sub, objects)
    errs = [r.index for r in rep.results if r.error]
    assert errs == [2] and "worker process died" in rep.results[2].error
    assert rep.summary.errors == 1 and rep.summary.n == 6
    assert all(r.success is not None for r in rep.results if r.index != 2)


_WORKER_DYING_BEFORE_A_GRASP = """
import os

if os.environ.get("TEST_EVAL_DIE_ON_OBJECT"):  # a spawned evaluator worker: die as it takes in an object
    from intermash_sapien import evaluator as _ev

    _add = _ev._Evaluation.add_object

    def _dying_add(self, *args, **kwargs):
        marker = os.environ["TEST_EVAL_DIE_ON_OBJECT"]
        if marker == "always" or not os.path.exists(marker):
            if marker != "always":
                open(marker, "w").close()  # only the first worker dies
            os._exit(4)
        return _add(self, *args, **kwargs)

    _ev._Evaluation.add_object = _dying_add
"""


def _dying_workers(monkeypatch, tmp_path, marker: str):
    import os

    (tmp_path / "sitecustomize.py").write_text(_WORKER_DYING_BEFORE_A_GRASP)
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")]))
    )
    monkeypatch.setenv("TEST_EVAL_DIE_ON_OBJECT", marker)


def test_a_worker_dying_between_grasps_costs_no_grasp(dgn_subset, monkeypatch, tmp_path):
    """A worker that dies before it starts a grasp (here: as it takes in the grasp's object) is replaced and the
    grasp evaluated by the fresh worker, so every grasp gets a result, the one an in-process run gives.
    Injected by a ``sitecustomize`` on the workers' path (the first worker to take in an object dies)."""
    hand, grasps, objects = dgn_subset
    sub = grasps.select(np.arange(0, 4))
    _dying_workers(monkeypatch, tmp_path, str(tmp_path / "died"))
    ref = create("evaluators", "sapien", {"protocol": "dro", "workers": 0}).evaluate(hand, sub, objects)
    rep = create("evaluators", "sapien", {"protocol": "dro", "workers": 1}).evaluate(hand, sub, objects)
    assert (tmp_path / "died").exists(), "the planted death happened"
    assert [r.error for r in rep.results] == [None] * 4 and rep.summary.errors == 0
    assert [r.success for r in rep.results] == [r.success for r in ref.results]


@pytest.mark.slow  # 20-30 s: three worker start-ups
def test_workers_that_always_die_before_a_grasp_are_an_error_not_a_hang(dgn_subset, monkeypatch, tmp_path):
    """Workers that die every time they take in an object: an ``EvaluationError`` naming workers=0."""
    from intermash_core.errors import EvaluationError

    hand, grasps, objects = dgn_subset
    sub = grasps.select(np.arange(0, 4))
    _dying_workers(monkeypatch, tmp_path, "always")
    with pytest.raises(EvaluationError, match="die before they take a grasp.*workers=0"):
        create("evaluators", "sapien", {"protocol": "dro", "workers": 2}).evaluate(hand, sub, objects)


def test_spec_hash_changes_with_constants():
    from intermash_sapien.spec import load_spec, spec_hash

    s = load_spec("dro")
    h = spec_hash(s)
    s2 = json.loads(json.dumps({k: v for k, v in s.items() if not k.startswith("_")}))
    s2["push"]["acceleration"] = 0.6
    assert spec_hash(s2) != h and spec_hash(load_spec("dro")) == h


class TestSapienContract(EvaluatorContract):
    """Structural contract on a built-in hand and a built-in object (no reference assets needed)."""

    def make_evaluator(self):
        return create("evaluators", "sapien", {"protocol": "dro", "workers": 0})

    def make_inputs(self):
        from intermash_core import GraspBatch

        hand = create("hands", "allegro", {"dtype": "float64"})
        objects = create("object_sets", "primitives")
        pose = np.tile(np.eye(4), (3, 1, 1))
        # palm (+x side of the allegro base) facing the object at the origin, 8-10 cm away
        pose[:, :3, 3] = [[-0.08, 0, -0.06], [-0.09, 0.01, -0.06], [-0.1, 0, -0.05]]
        q = np.tile(hand.template_q.numpy(), (3, 1))
        g = GraspBatch("allegro", hand.joint_names, ["sphere_00"] * 3, np.ones(3), pose, q)
        return hand, g, objects

    def make_holding_inputs(self):
        """The first accepted grasp of a box, a sphere and a cylinder in the shipped dataset (allegro, built-in
        primitives): the dataset kept only grasps that passed this protocol (its recheck: success_after 1.0)."""
        from pathlib import Path

        from intermash_core import load_grasps
        from intermash_core.interfaces import resolve_object_set

        src = (
            Path(__file__).resolve().parents[2] / "data/intermash-synth-v1/allegro/grasps.grasps.safetensors"
        )
        g = load_grasps(src)
        ids = list(g.object_ids)
        g = g.select(np.array([ids.index(o) for o in ("box_00", "sphere_00", "cylinder_00")]))
        assert g.meta["objects"]["set"] == "primitives"
        return create("hands", "allegro", {"dtype": "float64"}), g, resolve_object_set(None, g.meta)
