"""Every built-in hand and every real hand in ../shared/assets passes the embodiment contract."""

from __future__ import annotations

import pytest

from intermash_core.testing import EmbodimentContract


class TestShadow(EmbodimentContract):
    hand_name = "shadow"


class TestAllegro(EmbodimentContract):
    hand_name = "allegro"


class TestAllegroLeft(EmbodimentContract):
    hand_name = "allegro_left"


class TestBarrett(EmbodimentContract):
    hand_name = "barrett"


class TestHuman(EmbodimentContract):
    hand_name = "human"


class _AssetHand(EmbodimentContract):
    """A real hand added with `intermash hand add` (manifest derived, no code)."""

    @pytest.fixture(scope="class")
    @classmethod
    def hand(cls, asset_hands):
        from intermash_hands.embodiment import load_embodiment

        return load_embodiment(asset_hands[cls.hand_name], dtype="float64")


class TestRefShadow(_AssetHand):
    hand_name = "ref_shadow"


class TestRefAllegro(_AssetHand):
    hand_name = "ref_allegro"


class TestRefBarrett(_AssetHand):
    hand_name = "ref_barrett"


class TestRefShadowSrGrasp(_AssetHand):
    hand_name = "ref_shadow_sr_grasp"


class TestRefShadowMjcf(_AssetHand):
    hand_name = "ref_shadow_mjcf"
