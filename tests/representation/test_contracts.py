"""InterMASH, BPS and VAE pass the shared representation contract."""

from __future__ import annotations

import pytest

from intermash_core import create
from intermash_core.testing import RepresentationContract

from .conftest import grasp_like


class TestInterMASH(RepresentationContract):
    round_trip_tol_m = 0.006  # 4096 ground-truth points vs 64 decoded points per patch

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        return create("representations", "intermash", {"device": device, "dtype": dtype})

    @classmethod
    def make_inputs(cls):
        return grasp_like("allegro", 4)


class TestInterMASHBarrett(TestInterMASH):
    @classmethod
    def make_inputs(cls):
        return grasp_like("barrett", 3)


class TestBPS(RepresentationContract):
    round_trip_tol_m = 0.05  # one point per anchor: BPS is coarse by construction

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        return create("representations", "bps", {"device": device, "dtype": dtype})

    @classmethod
    def make_inputs(cls):
        return grasp_like("allegro", 3)


class TestVAE(RepresentationContract):
    round_trip_tol_m = 0.03  # a small VAE trained for 300 steps in the test (measured 13-15 mm)

    weights = None

    @pytest.fixture(scope="class", autouse=True)
    @classmethod
    def _weights(cls, trained_vae):
        cls.weights = str(trained_vae)

    @classmethod
    def make_representation(cls, device="cpu", dtype="float32"):
        return create("representations", "vae", {"weights": cls.weights, "device": device})

    @classmethod
    def make_inputs(cls):
        return grasp_like("allegro", 3)

    @pytest.fixture(scope="class")
    @classmethod
    def encoded(cls, _weights):
        rep = cls.make_representation()
        hand, grasps, objects = cls.make_inputs()
        return rep, hand, grasps, objects, rep.encode(hand, grasps, objects)
