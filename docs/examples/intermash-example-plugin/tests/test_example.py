"""The example plugin's components pass intermash's shared contract tests.

Run in this folder after ``pip install -e .``: ``pytest``.
"""

from __future__ import annotations

import numpy as np
import torch

from intermash_core import GraspBatch, create
from intermash_core.interfaces import TokenLayout
from intermash_core.testing import ObjectSetContract, RepresentationContract


def grasp_inputs(n: int = 3):
    """``(hand, grasps, objects)``: the allegro template hand 8-10 cm from a cube's centre, palm toward it."""
    hand = create("hands", "allegro", {"dtype": "float64"})
    objects = create("object_sets", "example_cubes")
    ids = objects.ids()[:n]
    pose = np.tile(np.eye(4), (n, 1, 1))  # (n, 4, 4) base link in the object frame
    pose[:, :3, 3] = [[-0.08, 0.0, -0.06], [-0.09, 0.01, -0.06], [-0.10, 0.0, -0.05]][:n]
    q = np.tile(hand.template_q.numpy(), (n, 1))  # (n, J)
    return hand, GraspBatch("allegro", hand.joint_names, ids, np.ones(n), pose, q), objects


class TestCubes(ObjectSetContract):
    def make_object_set(self):
        return create("object_sets", "example_cubes")


class TestCentroids(RepresentationContract):
    round_trip_tol_m = 0.05  # one decoded point per anchor: coarse by construction (about 0.022 m here)

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        return create("representations", "example_centroids", {"device": device, "dtype": dtype})

    @classmethod
    def make_inputs(cls):
        return grasp_inputs()


def test_template_and_condition_tokens_follow_the_layout():
    rep = create("representations", "example_centroids")
    hand, grasps, objects = grasp_inputs()
    lay = rep.layout
    assert TokenLayout.from_json(lay.to_json()) == lay
    tpl = rep.template_tokens(hand)  # the generator's hand condition
    assert tpl.shape == (lay.n_tokens, sum(g.size for g in lay.template_groups()))
    enc = rep.encode(hand, grasps, objects)
    cond = rep.condition_tokens(objects[grasps.object_ids[0]])  # what a generator is conditioned on
    torch.testing.assert_close(enc.tokens[0][:, lay.indices("condition")], cond)
