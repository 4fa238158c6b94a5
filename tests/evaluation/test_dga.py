"""The ``dga`` protocol (the GenDexGrasp / DexGrasp-Anything push test) on shipped grasps: held grasps pass all
six pushes, a hand opened on one side fails exactly that push, moved-away hands fail, the spec is strict."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from intermash_core import create, load_grasps
from intermash_core.errors import ConfigError
from intermash_core.interfaces import resolve_object_set

pytestmark = pytest.mark.sapien

DATA = Path(__file__).resolve().parents[2] / "data/intermash-synth-v1"
DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)


def _first_grasps(hand: str, objects: tuple[str, ...]):
    """The first accepted grasp of each object in the shipped dataset (built-in primitives)."""
    g = load_grasps(DATA / hand / "grasps.grasps.safetensors")
    ids = list(g.object_ids)
    g = g.select(np.array([ids.index(o) for o in objects]))
    return create("hands", hand, {"dtype": "float64"}), g, resolve_object_set(None, g.meta)


def _dga():
    return create("evaluators", "sapien", {"protocol": "dga", "workers": 0})


def test_dga_held_grasps_pass_all_six_directions():
    hand, g, objects = _first_grasps("allegro", ("box_00", "sphere_00", "cylinder_00"))
    rep = _dga().evaluate(hand, g, objects)
    assert [r.per_direction_ok for r in rep.results] == [[True] * 6] * 3, [
        r.displacement_m for r in rep.results
    ]
    assert all(max(r.displacement_m) < 0.015 for r in rep.results)
    s = rep.summary
    assert s.protocol == "dga" and s.success_rate == s.suc6 == s.suc1 == 1.0


def test_dga_hand_opened_on_one_side_fails_exactly_that_push():
    """Barrett grasps of a cylinder and a dumbbell: with the thumb (cylinder) or the index finger (dumbbell) at
    its opening limits, the object escapes through that finger's side only: exactly the push toward where that
    fingertip was (-z, the last push, so no later push starts from an escaped object) moves it 2 cm or more."""
    from intermash_sapien.controls import finger_opened
    from intermash_sapien.spec import load_spec

    hand, g, objects = _first_grasps("barrett", ("cylinder_03", "dumbbell_02"))
    ev = _dga()
    base = ev.evaluate(hand, g, objects)
    assert [r.per_direction_ok for r in base.results] == [[True] * 6] * 2
    import torch

    from intermash_core.interfaces.embodiment import KEYPOINT_NAMES

    for k, finger in enumerate(("thumb", "index")):
        one = g.select([k])
        opened = finger_opened(hand, one, finger, load_spec("dro"))
        r = ev.evaluate(hand, opened, objects).results[0]
        with torch.no_grad():
            tip = hand.keypoints(torch.as_tensor(one.joints), torch.as_tensor(one.root_pose))[0]
        tip = tip[KEYPOINT_NAMES.index(f"{finger}_tip")].numpy()
        toward_tip = int(np.argmax(DIRECTIONS @ (tip / np.linalg.norm(tip))))
        expect = [True] * 6
        expect[toward_tip] = False
        assert r.per_direction_ok == expect, (finger, r.displacement_m)
        assert (
            r.displacement_m[toward_tip] > 0.025
        )  # it drifts (2.9-3.4 cm; 3.4 free): nothing holds that side


def test_dga_moved_away_grasps_fail_and_drift_freely():
    """Hands moved 5 cm away fail. A free object's first push moves it exactly as far as the spec's constants say:
    force 500 x volume (0.5 m/s^2) against linear damping 10, 100 steps of 1/120 s, with PhysX's damping
    ``v *= 1 - c dt`` each step: 3.40 cm (3.67 cm in continuous time)."""
    from intermash_sapien.controls import moved_away
    from intermash_sapien.spec import load_spec

    spec = load_spec("dga")
    a = spec["push"]["force_per_volume"] / spec["physics"]["object_density"]
    c, dt = spec["physics"]["object_linear_damping"], spec["physics"]["timestep"]
    v = x = 0.0
    for _ in range(spec["push"]["steps"]):
        v = (v + a * dt) * (1 - c * dt)
        x += v * dt
    hand, g, objects = _first_grasps("allegro", ("box_00", "sphere_00", "cylinder_00"))
    rep = _dga().evaluate(hand, moved_away(hand, g, 0.05, objects), objects)
    assert [r.success for r in rep.results] == [False] * 3
    # the sphere's hand is clear of the whole first push (the box's and the cylinder's objects turn or reach
    # their hands: 3.42 and 2.35 cm)
    assert abs(rep.results[1].displacement_m[0] - x) < 1e-5, (rep.results[1].displacement_m, x)
    assert rep.summary.suc6 == 0


def test_dga_spec_rejects_unknown_keys(tmp_path):
    from intermash_sapien.spec import SPEC_DIR, load_spec

    text = (SPEC_DIR / "dga.yaml").read_text()
    bad = tmp_path / "dga_typo.yaml"
    bad.write_text(text.replace("force_per_volume:", "force_per_volum:"))
    with pytest.raises(ConfigError) as e:
        load_spec(str(bad))
    msg = str(e.value)
    assert str(bad) in msg and "push.force_per_volum" in msg and "did you mean 'push.force_per_volume'" in msg
    missing = tmp_path / "dga_missing.yaml"
    missing.write_text(text.replace("  object_angular_damping: 100.0\n", ""))
    with pytest.raises(ConfigError, match="physics.object_angular_damping' is missing"):
        load_spec(str(missing))
    extra = tmp_path / "dga_extra.yaml"
    extra.write_text(text + "gravity:\n  steps: 3\n")
    with pytest.raises(ConfigError, match="unknown section 'gravity'"):
        load_spec(str(extra))
    wrong = tmp_path / "dga_volume.yaml"
    wrong.write_text(text.replace("volume: parts", "volume: hull"))
    with pytest.raises(ConfigError, match="push.volume' must be one of parts, mesh"):
        load_spec(str(wrong))
    s = load_spec("dga")
    assert s["protocol"] == "dga" and s["push"]["force_per_volume"] == 500.0
    assert s["physics"]["object_linear_damping"] == 10.0 and s["drive"]["stiffness"] == 400.0
