"""hookimpls of the ``mano`` plugin: the ``mano`` hand (needs the user's MANO model file)."""

from __future__ import annotations

import dataclasses
import os

from intermash_core import hookimpl


@dataclasses.dataclass
class ManoConfig:
    """Options of the ``mano`` hand."""

    model_path: str = ""  # MANO_RIGHT.pkl or an .npz conversion; default: $INTERMASH_MANO_MODEL
    betas: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 10)
    device: str = "cpu"
    dtype: str = "float32"


def make_mano(cfg: ManoConfig):
    from intermash_core.errors import MissingDependencyError

    from .embodiment import ManoHand

    path = cfg.model_path or os.environ.get("INTERMASH_MANO_MODEL", "")
    if not path:
        raise MissingDependencyError(
            "hand 'mano' needs the MANO model file (licensed, not shipped): download MANO_RIGHT.pkl from "
            "https://mano.is.tue.mpg.de and set INTERMASH_MANO_MODEL=/path/MANO_RIGHT.pkl (or option model_path)"
        )
    return ManoHand.from_model_file(path, betas=cfg.betas, device=cfg.device, dtype=cfg.dtype)


@hookimpl
def register_hands(register):
    register(
        "mano",
        make_mano,
        config=ManoConfig,
        description="MANO linear-blend-skinning hand (needs your MANO_RIGHT.pkl; set INTERMASH_MANO_MODEL)",
    )
