"""Every interface one plugin relies on in another is declared in the core.

Each evaluator, the IK and the VAE run against a hand or representation that has only its declared interface
(``intermash_core.testing.declared``): no manifest, no description, no concrete class. What a component needs
beyond the required interface it asks for through ``require``, so that one lacking it (MANO under ``dro``, BPS
under the VAE) gets a usage error naming what is missing.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from intermash_core import GraspBatch, ObjectMesh, create
from intermash_core.errors import UsageError
from intermash_core.testing.declared import declared_only_hand, declared_only_representation


def _one_grasp(hand):
    """The template hand, palm down, its palm 5 mm above a 6 cm box (the object at the origin)."""
    box = trimesh.creation.box(extents=[0.06, 0.06, 0.06])
    objects = {"box": ObjectMesh("box", box.vertices, box.faces)}
    with torch.no_grad():
        centre = hand.contact_candidates(hand.template_q[None])[0].mean(0).double().numpy()
    n = hand.palm_normal.double().numpy()
    # rotate the palm normal onto -z, then put the palm centre 5 mm above the top face
    from intermash_core.geometry.rotations import align_vectors

    R = align_vectors(
        torch.tensor(n, dtype=torch.float64),
        torch.tensor([[0.0, 0.0, -1.0]], dtype=torch.float64),
        torch.zeros(1, dtype=torch.float64),
    )[0].numpy()
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.array([0.0, 0.0, 0.035]) - R @ centre
    q = hand.template_q.double().numpy()[None]
    return GraspBatch(hand.name, hand.joint_names, ["box"], np.ones(1), T[None], q), objects


@pytest.fixture(scope="module")
def allegro():
    return create("hands", "allegro", {"dtype": "float64"})


def test_sapien_runs_on_the_kinematic_tree_alone(allegro):
    g, objects = _one_grasp(allegro)
    ev = create("evaluators", "sapien", {"protocol": "dro", "workers": 0})
    real = ev.evaluate(allegro, g, objects).results[0]
    bare = ev.evaluate(declared_only_hand(allegro, ["kinematic_tree"]), g, objects).results[0]
    assert real.error is None and bare.error is None, (real.error, bare.error)
    a, b = real.to_json(), bare.to_json()
    a.pop("timing_s"), b.pop("timing_s")
    assert a == b


def test_sapien_names_the_missing_kinematic_tree(allegro):
    g, objects = _one_grasp(allegro)
    ev = create("evaluators", "sapien", {"protocol": "dro", "workers": 0})
    with pytest.raises(UsageError, match="'kinematic_tree'.*the SAPIEN evaluator"):
        ev.evaluate(declared_only_hand(allegro, ["manifest", "description"]), g, objects)


def test_mano_under_dro_is_a_usage_error_naming_the_kinematic_tree(tmp_path):
    from tests.mano.test_mano import synthetic_mano

    np.savez(tmp_path / "m.npz", **synthetic_mano(1))
    mano = create("hands", "mano", {"model_path": str(tmp_path / "m.npz"), "dtype": "float64"})
    g, objects = _one_grasp(mano)
    ev = create("evaluators", "sapien", {"protocol": "dro", "workers": 1})
    with pytest.raises(
        UsageError, match="hand 'mano' does not provide 'kinematic_tree'.*the SAPIEN evaluator"
    ):
        ev.evaluate(mano, g, objects)


def test_geometric_evaluator_needs_no_capability(allegro):
    g, objects = _one_grasp(allegro)
    ev = create("evaluators", "geometric")
    a = ev.evaluate(allegro, g, objects).results[0].to_json()
    b = ev.evaluate(declared_only_hand(allegro), g, objects).results[0].to_json()
    a.pop("timing_s"), b.pop("timing_s")
    assert a == b


@pytest.fixture(scope="module")
def encoded():
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("allegro", 2)
    rep = create("representations", "intermash")
    return hand, g, objects, rep, rep.encode(hand, g, objects).tokens


def test_patch_ik_runs_on_the_declared_interfaces(encoded):
    from intermash_ik.ik import IKConfig, PatchIK

    hand, g, objects, rep, tokens = encoded
    cfg = IKConfig(iterations=10)
    real = PatchIK(hand.to(dtype="float32"), rep, cfg).solve(tokens)
    ik = PatchIK(declared_only_hand(hand).to(dtype="float32"), declared_only_representation(rep), cfg)
    assert not ik.patchless  # the declared PatchRepresentation is what selects the patch fit
    bare = ik.solve(tokens)
    np.testing.assert_array_equal(bare.joints, real.joints)
    np.testing.assert_array_equal(bare.root_pose, real.root_pose)


def test_ik_solves_a_representation_without_patches_point_wise(encoded):
    from intermash_ik.ik import IKConfig, PatchIK

    hand, g, objects, rep, tokens = encoded
    ik = PatchIK(
        declared_only_hand(hand), declared_only_representation(rep, patches=False), IKConfig(iterations=2)
    )
    assert ik.patchless
    assert ik.solve(tokens).joints.shape == (2, hand.num_joints)


@pytest.fixture(scope="module")
def vae_weights(tmp_path_factory):
    """Untrained weights of the default size (what the VAE does with patches is tested, not how well)."""
    from intermash_vae.model import PatchVAENet, save_vae

    torch.manual_seed(0)
    return str(
        save_vae(PatchVAENet(64, 22, 32), tmp_path_factory.mktemp("vae") / "w.safetensors", {"unit": 0.05})
    )


def _patches_through(monkeypatch, wrap):
    """Make the VAE's ``create("representations", "intermash")`` return ``wrap(the real one)``."""
    import intermash_core

    real_create = intermash_core.create

    def create_wrapped(kind, name, config=None):
        out = real_create(kind, name, config)
        return wrap(out) if (kind, name) == ("representations", "intermash") else out

    monkeypatch.setattr(intermash_core, "create", create_wrapped)


def test_vae_uses_only_the_patch_interface(monkeypatch, vae_weights, allegro):
    from tests.representation.conftest import grasp_like

    hand, g, objects = grasp_like("allegro", 2)
    real = create("representations", "vae", {"weights": vae_weights})
    want = (real.template_tokens(hand), real.encode(hand, g, objects).tokens)
    _patches_through(monkeypatch, declared_only_representation)
    bare = create("representations", "vae", {"weights": vae_weights})
    got = (
        bare.template_tokens(declared_only_hand(hand)),
        bare.encode(declared_only_hand(hand), g, objects).tokens,
    )
    torch.testing.assert_close(got[0], want[0], rtol=0, atol=0)
    torch.testing.assert_close(got[1], want[1], rtol=0, atol=0)


def test_vae_names_the_missing_patch_interface(monkeypatch, vae_weights):
    _patches_through(monkeypatch, lambda rep: declared_only_representation(rep, patches=False))
    with pytest.raises(
        UsageError, match="does not implement the PatchRepresentation interface.*representation 'vae'"
    ):
        create("representations", "vae", {"weights": vae_weights})
