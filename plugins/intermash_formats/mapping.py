"""Joint and base-frame mappings between a dataset's hand model and intermash hands (the tables are data).

A mapping file (``mappings/<format>.yaml``) lists the format's joint names (``source_joints``), the link whose
pose the format stores (``source_base``), and per target hand: ``base_link`` (that link on the target),
``joints`` (target joint -> ``{source, sign, offset}``) and ``fixed`` (target joints held at a value). A hand
whose joint names already contain all source joints (e.g. the MJCF hand added with ``hand add``) needs no
table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import yaml

from intermash_core.errors import DataFormatError, UsageError

__all__ = ["JointMapping", "load_mapping"]

MAPPING_DIR = Path(__file__).parent / "mappings"


def load_mapping(fmt: str) -> dict:
    p = MAPPING_DIR / f"{fmt}.yaml"
    if not p.is_file():
        raise UsageError(f"no joint mapping for format {fmt!r} ({p} missing)")
    return yaml.safe_load(p.read_text())


class JointMapping:
    """Converts joint vectors and root poses between a format's hand and a registered hand."""

    def __init__(self, doc: dict, hand):
        self.hand = hand
        self.source_joints = list(doc["source_joints"])
        names = set(hand.joint_names)
        if set(self.source_joints) <= names:
            self.base_link = doc["source_base"]
            if self.base_link not in hand.link_names:
                raise DataFormatError(
                    f"hand {hand.name!r} has the format's joints but no link {self.base_link!r}"
                )
            self.table = {n: {"source": n, "sign": 1.0, "offset": 0.0} for n in self.source_joints}
            self.fixed = {n: 0.0 for n in hand.joint_names if n not in self.table}
        elif hand.name in doc.get("targets", {}):
            t = doc["targets"][hand.name]
            self.base_link = t["base_link"]
            self.table = {k: {"sign": 1.0, "offset": 0.0, **v} for k, v in t["joints"].items()}
            self.fixed = dict(t.get("fixed", {}))
            missing = [n for n in hand.joint_names if n not in self.table and n not in self.fixed]
            if missing:
                raise DataFormatError(
                    f"mapping {doc['format']!r} -> {hand.name!r} does not set joints {missing}"
                )
        else:
            raise UsageError(
                f"format {doc['format']!r} has no mapping to hand {hand.name!r}; use a hand with joints "
                f"{self.source_joints[:3]}... (e.g. its model added with `intermash hand add`) or one of "
                f"{sorted(doc.get('targets', {}))}"
            )
        self._src_idx = {n: i for i, n in enumerate(self.source_joints)}

    def _base_in_hand(self, q: np.ndarray) -> np.ndarray:
        h = self.hand
        with torch.no_grad():
            T = h.link_poses(torch.as_tensor(q, dtype=h.dtype))  # (N, L, 4, 4), base-link frame
        return T[:, h.link_names.index(self.base_link)].double().numpy()

    def to_hand(self, src_q: np.ndarray, src_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, S) format joints and (N, 4, 4) format base poses -> (N, J) hand joints, (N, 4, 4) root poses."""
        N = len(src_q)
        q = np.zeros((N, len(self.hand.joint_names)))
        for j, n in enumerate(self.hand.joint_names):
            if n in self.table:
                m = self.table[n]
                q[:, j] = m["sign"] * src_q[:, self._src_idx[m["source"]]] + m["offset"]
            else:
                q[:, j] = self.fixed[n]
        root = src_pose @ np.linalg.inv(self._base_in_hand(q))
        return q, root

    def to_source(self, q: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`to_hand`."""
        src = np.zeros((len(q), len(self.source_joints)))
        for j, n in enumerate(self.hand.joint_names):
            if n in self.table:
                m = self.table[n]
                src[:, self._src_idx[m["source"]]] = (q[:, j] - m["offset"]) / m["sign"]
        return src, root @ self._base_in_hand(q)
