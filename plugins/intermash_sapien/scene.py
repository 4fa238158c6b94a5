"""Physics-only SAPIEN scenes from a hand embodiment and an object's convex parts (no metrics here).

Nothing renders: scenes use ``PhysxCpuSystem`` only and no visual geometry, so no GPU or Vulkan device is
needed. The hand is an articulation with a fixed root built from the embodiment's kinematic tree (the
``kinematic_tree`` capability; URDF or MJCF alike), each link's collision geometry as convex hulls; the object is one dynamic body made of convex
parts.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from intermash_core.interfaces import require
from intermash_core.interfaces.kinematics import LinkInertial

__all__ = ["HandPhysics", "build_scene", "SceneHandles", "import_sapien"]


def import_sapien():
    """Import SAPIEN without its warning about a missing system Vulkan (physics needs no render device)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*libvulkan.*")
        import sapien
    return sapien


# PhysX collision filtering: shapes A and B collide when (A[0] & B[1]) or (B[0] & A[1]). Hand links do not
# collide with each other (as in the reference validators); both collide with the object.
HAND_GROUPS = [1, 2, 0, 0]
OBJECT_GROUPS = [2, 1, 0, 0]


def _axis_frame(axis) -> np.ndarray:
    """A frame whose x axis is ``axis`` (PhysX joints rotate about / slide along their frame's x axis)."""
    x = np.asarray(axis, dtype=np.float64)
    x = x / np.linalg.norm(x)
    t = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(t, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    return T


@dataclasses.dataclass
class HandPhysics:
    """What a scene needs of a hand, precomputed once per hand (picklable, sent to worker processes)."""

    name: str
    links: list[str]  # description order, root first
    parents: list[int]  # index of the parent link (-1 for the root)
    joint_names: list[str | None]  # joint leading to each link (None for the root)
    joint_types: list[str]  # "fixed", "revolute", "prismatic"
    pose_in_parent: list[np.ndarray]
    pose_in_child: list[np.ndarray]
    limits: list[tuple[float, float] | None]
    hulls: dict[str, list[np.ndarray]]  # link -> convex hull vertex arrays
    movable: list[str]  # manifest joint order (J)
    base_link: str
    efforts: dict[str, float]  # movable joint -> force/torque limit of its drive
    inertials: dict[str, LinkInertial] = dataclasses.field(default_factory=dict)  # link -> the description's

    @staticmethod
    def from_embodiment(hand) -> HandPhysics:
        """What a scene needs of ``hand``, from its kinematic tree (a usage error for a hand without one)."""
        tree = require(hand, "kinematic_tree", "the SAPIEN evaluator")
        order = list(tree.links)
        idx = {n: i for i, n in enumerate(order)}
        movable = set(hand.joint_names)
        parents, jn, jt, pip, pic, lim = [], [], [], [], [], []
        for ln in order:
            j = tree.parent_joint(ln)
            if j is None:
                (
                    parents.append(-1),
                    jn.append(None),
                    jt.append("fixed"),
                    pip.append(np.eye(4)),
                    pic.append(np.eye(4)),
                )
                lim.append(None)
                continue
            parents.append(idx[j.parent])
            jn.append(j.name)
            # joints that are not part of the hand's joint vector (virtual root joints) are welded at 0
            kind = (
                "fixed"
                if (j.type == "fixed" or j.name not in movable)
                else ("prismatic" if j.type == "prismatic" else "revolute")
            )
            F = _axis_frame(j.axis) if kind != "fixed" else np.eye(4)
            jt.append(kind)
            pip.append(j.origin @ F)
            pic.append(F)
            if kind == "fixed":
                lim.append(None)
            elif j.type == "continuous":
                lim.append((-np.pi, np.pi))
            else:
                lim.append((float(j.lower), float(j.upper)))
        hulls = {}
        for ln, meshes in tree.collision_meshes.items():
            hulls[ln] = [
                np.asarray(m.convex_hull.vertices, dtype=np.float32) for m in meshes if len(m.vertices) >= 4
            ]
        # drive limits: the tree's efforts (URDF <limit effort>, MJCF actuator forcerange); joints without
        # one get the median of the others (e.g. tendon-driven MJCF joints), or no limit if none is given
        given = {n: tree.joint(n).effort for n in hand.joint_names if tree.joint(n).effort}
        fallback = float(np.median(list(given.values()))) if given else float("inf")
        efforts = {n: float(given.get(n, fallback)) for n in hand.joint_names}
        return HandPhysics(
            hand.name,
            order,
            parents,
            jn,
            jt,
            pip,
            pic,
            lim,
            hulls,
            list(hand.joint_names),
            hand.base_link,
            efforts,
            dict(tree.inertials),
        )


@dataclasses.dataclass
class SceneHandles:
    scene: object
    articulation: object
    object_body: object
    link_bodies: list  # articulation link components in HandPhysics.links order
    joint_by_name: dict  # movable joint name -> articulation joint


def build_scene(
    hp: HandPhysics,
    root_pose: np.ndarray,
    object_parts: list[np.ndarray],
    spec: dict,
    object_pose: np.ndarray | None = None,
) -> SceneHandles:
    """A fresh scene: the hand with its root link fixed at ``root_pose`` (4 x 4, world frame) and the object.

    ``object_parts`` are convex-hull vertex arrays in the object frame (already scaled); the object starts at
    ``object_pose`` (identity: the world frame is the object frame).
    """
    sapien = import_sapien()
    from sapien import physx

    ph = spec["physics"]
    _configure_physx(physx, ph)
    scene = sapien.Scene([physx.PhysxCpuSystem()])
    scene.set_timestep(float(ph["timestep"]))
    mu = float(ph["friction"])
    mat = physx.PhysxMaterial(mu, mu, 0.0)
    comps = _add_hand(
        sapien, physx, scene, hp, root_pose, mat, float(ph["hand_density"]), ph.get("hand_inertia", "density")
    )
    art = comps[0].articulation
    joints = {j.name: j for j in art.get_active_joints()}
    ob = _add_object(sapien, physx, scene, object_parts, object_pose, mat, ph)
    return SceneHandles(scene, art, ob, comps, joints)


def _configure_physx(physx, ph: dict) -> None:
    """PhysX's global shape, body and scene settings from the spec's ``physics`` (deterministic TGS)."""
    physx.set_shape_config(contact_offset=float(ph["contact_offset"]), rest_offset=float(ph["rest_offset"]))
    physx.set_body_config(
        solver_position_iterations=int(ph["solver_position_iterations"]),
        solver_velocity_iterations=int(ph["solver_velocity_iterations"]),
    )
    physx.set_scene_config(
        gravity=np.asarray(ph.get("gravity", [0, 0, 0]), dtype=np.float32),
        enable_tgs=True,
        enable_enhanced_determinism=True,
    )


def _add_hand(
    sapien,
    physx,
    scene,
    hp: HandPhysics,
    root_pose: np.ndarray,
    mat,
    density: float,
    inertia: str = "density",
) -> list:
    """Add the hand's articulation, its root link fixed at ``root_pose`` (4, 4); returns its link components in
    ``hp.links`` order.

    ``inertia``: ``"density"`` gives every link the mass properties of its collision hulls at ``density``;
    ``"description"`` gives a link the mass, centre of mass and principal inertia its hand description declares
    (as Isaac Gym and MuJoCo load a URDF/MJCF), and ``density`` only to the links that declare none.
    """
    if inertia not in ("density", "description"):
        raise ValueError(f"physics.hand_inertia must be 'density' or 'description', not {inertia!r}")
    ones = np.ones(3, dtype=np.float32)
    comps, entities = [], []
    for i, ln in enumerate(hp.links):
        parent = comps[hp.parents[i]] if hp.parents[i] >= 0 else None
        c = physx.PhysxArticulationLinkComponent(parent)
        hulls = hp.hulls.get(ln, [])
        for v in hulls:
            s = physx.PhysxCollisionShapeConvexMesh(vertices=v, scale=ones, material=mat)
            s.set_density(density)
            s.set_collision_groups(HAND_GROUPS)  # the hand collides with the object, not with itself
            c.attach(s)
        declared = hp.inertials.get(ln) if inertia == "description" else None
        if declared is not None:
            c.mass = float(declared.mass)
            c.inertia = np.maximum(np.asarray(declared.principal, dtype=np.float32), np.float32(1e-9))
            c.cmass_local_pose = sapien.Pose(np.asarray(declared.frame, dtype=np.float64))
        elif not hulls:
            c.mass, c.inertia = 1e-3, np.full(3, 1e-8, dtype=np.float32)
        c.disable_gravity = True
        c.name = ln
        if hp.parents[i] < 0:
            c.joint.type = "fixed"
        else:
            c.joint.type = hp.joint_types[i]
            c.joint.name = hp.joint_names[i]
            c.joint.pose_in_parent = sapien.Pose(hp.pose_in_parent[i])
            c.joint.pose_in_child = sapien.Pose(hp.pose_in_child[i])
            if hp.limits[i] is not None:
                c.joint.limit = np.array([hp.limits[i]], dtype=np.float32)
        e = sapien.Entity()
        e.name = ln
        e.add_component(c)
        comps.append(c)
        entities.append(e)
    entities[0].pose = sapien.Pose(np.asarray(root_pose, dtype=np.float64))
    for e in entities:
        scene.add_entity(e)
    return comps


def _add_object(sapien, physx, scene, object_parts: list[np.ndarray], object_pose, mat, ph: dict):
    """Add the object, one convex shape per part (vertices (V, 3), object frame), at ``object_pose`` (4, 4;
    ``None``: identity); returns its rigid body."""
    ones = np.ones(3, dtype=np.float32)
    ob = physx.PhysxRigidDynamicComponent()
    ob.name = "object"
    for v in object_parts:
        s = physx.PhysxCollisionShapeConvexMesh(
            vertices=np.asarray(v, dtype=np.float32), scale=ones, material=mat
        )
        s.set_density(float(ph["object_density"]))
        s.set_collision_groups(OBJECT_GROUPS)
        ob.attach(s)
    # optional object damping (the dga protocol's 10 / 100); PhysX defaults otherwise
    if "object_linear_damping" in ph:
        ob.linear_damping = float(ph["object_linear_damping"])
        ob.angular_damping = float(ph["object_angular_damping"])
    oe = sapien.Entity()
    oe.name = "object"
    oe.add_component(ob)
    oe.pose = sapien.Pose(np.eye(4) if object_pose is None else np.asarray(object_pose, dtype=np.float64))
    scene.add_entity(oe)
    return ob
