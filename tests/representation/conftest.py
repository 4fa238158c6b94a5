from __future__ import annotations

import numpy as np
import pytest


def grasp_like(hand_name: str, n: int = 4, seed: int = 0):
    """Template-pose hands facing built-in objects from a few directions, palms 2-3 cm off the surface."""
    import torch

    from intermash_core import GraspBatch, create
    from intermash_core.geometry.rotations import align_vectors

    hand = create("hands", hand_name, {"dtype": "float64"})
    objects = create("object_sets", "primitives")
    ids = ["cylinder_00", "sphere_01", "box_02", "mug_00"][:n]
    rng = np.random.default_rng(seed)
    q = hand.template_q.numpy()
    with torch.no_grad():
        centre = hand.contact_candidates(hand.template_q[None])[0].mean(0)
    poses = []
    for _i, oid in enumerate(ids):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        ext = float(np.linalg.norm(objects[oid].to_trimesh().extents)) / 2
        R = align_vectors(
            hand.palm_normal.float(),
            torch.tensor(-d[None], dtype=torch.float32),
            torch.tensor([rng.uniform(0, 6.28)], dtype=torch.float32),
        )[0].double()
        T = np.eye(4)
        T[:3, :3] = R.numpy()
        T[:3, 3] = d * (ext + 0.03) - R.numpy() @ centre.numpy()
        poses.append(T)
    return (
        hand,
        GraspBatch(
            hand_name, hand.joint_names, ids, np.ones(len(ids)), np.stack(poses), np.tile(q, (len(ids), 1))
        ),
        objects,
    )


@pytest.fixture(scope="session")
def trained_vae(tmp_path_factory):
    """A patch VAE trained briefly (with Lightning) on the patches of grasp-like poses of two hands.

    Half the default width (hidden 64), batches of 128 and a higher learning rate: 12 s of training instead of 53 s
    for the default network at 300 steps; the contract's round trip measured 13-15 mm (tolerance 30 mm) against
    8-9 mm for the default network.
    """
    from intermash_vae.representation import VAEConfig, VAERepresentation, collect_patches, train_vae

    rep = VAERepresentation(VAEConfig(hidden=64, batch_size=128))
    data, objects = [], None
    for name in ("allegro", "barrett"):
        hand, g, objects = grasp_like(name, 4)
        data.append((hand, g))
    patches = collect_patches(rep, data, objects)
    return train_vae(
        patches,
        tmp_path_factory.mktemp("vae") / "vae.safetensors",
        rep.cfg,
        max_steps=300,
        lr=2e-3,
        accelerator="cpu",
    )
