"""`Hand`: links, joints and meshes collected in code, written as meshes + a URDF by the hands plugin's writer."""

from __future__ import annotations

import shutil
from pathlib import Path

import trimesh

from intermash_hands.urdf_write import UrdfJointSpec, UrdfLinkSpec, write_urdf


class Hand:
    """Links (name, convex meshes) and joints of one hand, in file order; :meth:`write` makes the folder."""

    def __init__(self, name, robot_name, default_effort=10.0, effort=None):
        self.name, self.robot_name = name, robot_name
        #: joint torque limits (N m), the published values of the reference models
        self.default_effort, self.effort = default_effort, dict(effort or {})
        self.links: list[tuple[str, list[trimesh.Trimesh]]] = []
        self.joints: list[UrdfJointSpec] = []

    def link(self, name, *meshes):
        self.links.append((name, list(meshes)))

    def joint(
        self, name, jtype, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None, limit=None, mimic=None
    ):
        """``limit``: (lower, upper); ``mimic``: (source joint, multiplier), offset 0."""
        effort = float(self.effort.get(name, self.default_effort)) if limit is not None else None
        self.joints.append(
            UrdfJointSpec(
                name,
                jtype,
                parent,
                child,
                xyz=xyz,
                rpy=rpy,
                axis=axis,
                limit=limit,
                effort=effort,
                mimic=(mimic[0], float(mimic[1]), 0.0) if mimic is not None else None,
            )
        )

    def _export_meshes(self, folder: Path) -> list[UrdfLinkSpec]:
        """Write each link's meshes as ``meshes/<link>[_k].obj``; returns the links as written."""
        specs = []
        for lname, meshes in self.links:
            files = []
            for k, m in enumerate(meshes):
                fn = f"meshes/{lname}{'' if len(meshes) == 1 else f'_{k}'}.obj"
                m.export(folder / fn)
                files.append(fn)
            specs.append(UrdfLinkSpec(lname, tuple(files)))
        return specs

    def write(self, folder: Path, header: str) -> Path:
        """Replace ``folder`` with the hand's meshes and ``<name>.urdf``; returns the URDF path."""
        if folder.exists():
            shutil.rmtree(folder)
        (folder / "meshes").mkdir(parents=True)
        links = self._export_meshes(folder)
        return write_urdf(
            folder / f"{self.name}.urdf", self.robot_name, links, self.joints, header, velocity=3
        )


# ------------------------------------------------------------------------------------------------
# Allegro (right)
# ------------------------------------------------------------------------------------------------
#: the three non-thumb fingers: first joint index, base position and rotation on the palm
