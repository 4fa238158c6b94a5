"""The evaluation protocols, one grasp at a time: ``dro`` (D(R,O)), ``dexgraspnet`` and ``dga`` (the
GenDexGrasp / DexGrasp-Anything push test).

Every constant comes from the spec (``specs/*.yaml``). World frame = object frame: the object starts at the
origin with identity orientation, the hand's root link is fixed at the grasp pose.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from intermash_core.interfaces import require
from intermash_core.interfaces.embodiment import KEYPOINT_NAMES
from intermash_core.types import GraspResult

from .scene import HandPhysics, SceneHandles, build_scene

__all__ = [
    "run_grasp",
    "closing_targets",
    "presqueeze",
    "dga_squeeze",
    "penetration_mm",
    "count_contact_links",
]


def _joint_fingers(hand) -> dict[str, str]:
    """joint name -> finger whose chain it moves (joints outside the fingers are absent)."""
    out = {}
    tree = require(hand, "kinematic_tree", "the SAPIEN evaluator")
    for fname, links in tree.fingers.items():
        for ln in links:
            j = tree.parent_joint(ln)
            if j is not None and j.name in hand.joint_names:
                out[j.name] = fname
    return out


def closing_targets(
    hand, q: np.ndarray, root_pose: np.ndarray, spec: dict
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D(R,O)'s pre-grasp ("outer") and squeeze ("inner") joint vectors, with each joint's closing sign.

    The closing direction of a joint is derived, for any hand, from its axis ``a`` (world, at ``q``), its
    link direction ``l`` (joint -> its finger's tip) and the object centre (the origin): increasing the joint
    closes when ``(a x l) . (-p_joint) >= 0``. Joints outside the fingers (wrist, virtual) and mimic joints keep
    their value (mimic joints then follow their sources), and so do spread joints, by ``grasp.closing_rule``:
    ``motion`` (the built-in spec) keeps a joint whose tip moves nearly tangentially to the object
    (``|cos(a x l, -p_joint)| < motion_alignment``); ``palm_axis`` (the default when the spec names no rule) keeps
    a joint whose axis is within ``spread_alignment`` of the palm normal.

    Returns ``(outer (J,), inner (J,), sign (J,))`` with sign 0 for kept joints.
    """
    g = spec["grasp"]
    dt = hand.dtype
    qt = torch.as_tensor(q, dtype=dt)[None]
    root = torch.as_tensor(root_pose, dtype=dt)[None]
    with torch.no_grad():
        pos, axes = hand.joint_frames(qt, root)  # (1, J, 3)
        kp = hand.keypoints(qt, root)[0]  # (K, 3)
    palm_n = root[0, :3, :3] @ hand.palm_normal.to(dt)
    rule = g.get("closing_rule", "palm_axis")
    fingers = _joint_fingers(hand)
    lo, hi = hand.lower.double().numpy(), hand.upper.double().numpy()
    outer, inner = q.astype(np.float64).copy(), q.astype(np.float64).copy()
    sign = np.zeros(len(q))
    mimic = set(require(hand, "kinematic_tree", "the SAPIEN evaluator").mimic)
    for j, name in enumerate(hand.joint_names):
        if name in mimic or name not in fingers:
            continue
        a = axes[0, j]
        p = pos[0, j]
        tip = kp[KEYPOINT_NAMES.index(f"{fingers[name]}_tip")]
        n = torch.linalg.cross(a, tip - p)  # the tip's motion when the joint angle increases
        o = -p / p.norm().clamp_min(1e-9)  # toward the object centre
        if rule == "palm_axis":
            if abs(float(a @ palm_n)) > float(g["spread_alignment"]):
                continue
        elif abs(float(n @ o)) < float(g["motion_alignment"]) * float(n.norm()):
            continue  # the tip moves (nearly) tangentially to the object: a spread joint at this pose
        s = 1.0 if float(n @ o) >= 0 else -1.0
        sign[j] = s
        close_lim, open_lim = (hi[j], lo[j]) if s > 0 else (lo[j], hi[j])
        outer[j] = q[j] + float(g["open_fraction"]) * (open_lim - q[j])
        inner[j] = q[j] + float(g["squeeze_fraction"]) * (close_lim - q[j])

    # mimic joints follow their sources
    def to(x):
        return (
            hand.expand(hand.reduce(torch.as_tensor(x, dtype=torch.float64)[None].to(dt)))[0].double().numpy()
        )

    return to(outer), to(inner), sign


def _squeeze_inputs(hand, q: np.ndarray, root_pose: np.ndarray, points: int, seed: int):
    """What both squeeze steps start from: the float64 hand, ``points`` seeded surface samples, the (1, 4, 4) root
    pose and the (1, D) reduced joints as a leaf tensor that takes a gradient."""
    dt = torch.float64
    h = hand.to(dtype="float64")
    s = h.surface_samples(points, seed=seed)
    root = torch.as_tensor(root_pose, dtype=dt)[None]
    qd = h.reduce(torch.as_tensor(q, dtype=dt)[None]).clone().requires_grad_(True)
    return h, s, root, qd


def presqueeze(
    hand, q: np.ndarray, root_pose: np.ndarray, query, spec: dict, seed: int = 0
) -> tuple[np.ndarray, int]:
    """DexGraspNet's pre-squeeze: one gradient step that pushes each link's deepest contact into the object.

    Returns ``(q_squeezed (J,), number of contact links)``.
    """
    ps = spec["presqueeze"]
    h, s, root, qd = _squeeze_inputs(hand, q, root_pose, int(ps["links_points"]), seed)
    pts = h.surface_points(h.expand(qd), s, root)[0]  # (P, 3)
    P = pts.detach().numpy()
    # only points inside or within the threshold can be a link's contact: exact signed distances for those,
    # +inf for the rest (a link whose nearest point is farther has no contact whatever that distance is)
    thr = float(ps["contact_threshold"])
    lo, hi = query.mesh.bounds
    margin = thr + 1e-3
    near = np.where(np.all((P >= lo - margin) & (P <= hi + margin), axis=1))[0]
    sd = np.full(len(P), np.inf)
    normal = np.zeros_like(P)
    if len(near):
        inside = query.contains(P[near])
        for ids, bound, sign in ((near[inside], None, -1.0), (near[~inside], thr, 1.0)):
            if len(ids):
                d, _, nrm = query.closest(P[ids], max_distance=bound)  # (n,), _, (n, 3)
                sd[ids] = sign * d
                normal[ids] = nrm
    link = s.link_index.numpy()
    sel = []
    for lk in np.unique(link):
        ids = np.where(link == lk)[0]
        i = ids[np.argmin(sd[ids])]
        if sd[i] < float(ps["contact_threshold"]):
            sel.append(i)
    if not sel:
        return q.astype(np.float64), 0
    sel = np.array(sel)
    target = torch.as_tensor(P[sel] + normal[sel] * float(ps["move"]), dtype=torch.float64)
    loss = ((target - pts[sel]) ** 2).sum()
    (grad,) = torch.autograd.grad(loss, qd)
    q_new = h.expand((qd + float(ps["gradient_factor"]) * grad).detach())
    q_new = h.clamp(q_new)
    return q_new[0].numpy(), len(sel)


def dga_squeeze(
    hand, q: np.ndarray, root_pose: np.ndarray, query, spec: dict, seed: int = 0
) -> tuple[np.ndarray, int]:
    """DexGrasp-Anything's squeeze (``_set_normal_force_pose``): one Adam step on the joints toward the contacts.

    Every hand surface point within ``squeeze.contact_threshold`` of the nearest of ``squeeze.object_points``
    object surface samples gets the target ``p + step_size * n`` (``n``: its outward hand normal, i.e. into the
    object); the loss ``sum |p - target|`` gets one Adam step of ``learning_rate`` on the joint angles (the root
    is not moved). Adam's first step moves each joint whose gradient is not zero by ``learning_rate`` against the
    gradient's sign; joints with no contact point below them keep their value. The result is not clamped to the
    joint limits (DGA's is not either: the PD target may lie past a limit, the limit holds the joint).

    Parameters
    ----------
    hand : Embodiment
        The hand (any dtype; float64 is used).
    q : ndarray (J,)
        The grasp's joints.
    root_pose : ndarray (4, 4)
        The grasp's root pose in the object frame.
    query : MeshQuery
        The (scaled) object mesh.
    spec : dict
        The ``dga`` spec (its ``squeeze`` section).
    seed : int
        Seed of the hand and object surface samples.

    Returns
    -------
    tuple
        ``(q_squeezed (J,), number of hand points in contact)``.
    """
    from scipy.spatial import cKDTree

    from intermash_core.geometry.sampling import sample_mesh_points

    sq = spec["squeeze"]
    h, s, root, qd = _squeeze_inputs(hand, q, root_pose, int(sq["hand_points"]), seed)
    T = h.link_poses(h.expand(qd), root)[0]  # (L, 4, 4)
    R = T[s.link_index, :3, :3]
    pts = (R @ s.local[:, :, None])[:, :, 0] + T[s.link_index, :3, 3]  # (P, 3)
    nrm = (R @ s.normal[:, :, None])[:, :, 0].detach()
    m = query.mesh
    obj = sample_mesh_points(
        np.asarray(m.vertices), np.asarray(m.faces), int(sq["object_points"]), seed=seed
    )[0]
    d, _ = cKDTree(obj).query(pts.detach().numpy())
    sel = np.where(d < float(sq["contact_threshold"]))[0]
    if not len(sel):
        return q.astype(np.float64), 0
    target = (pts[sel] + float(sq["step_size"]) * nrm[sel]).detach()
    loss = (pts[sel] - target).norm(dim=1).sum()
    (g,) = torch.autograd.grad(loss, qd)
    # Adam's first step: m = (1 - b1) g, v = (1 - b2) g^2, bias-corrected to g and g^2
    step = float(sq["learning_rate"]) * g / (g.abs() + float(sq["adam_eps"]))
    q_new = h.expand((qd - step).detach())
    return q_new[0].numpy(), int(len(sel))


_HULL_PLANES: dict = {}


def _hull_planes(hp: HandPhysics) -> dict[str, list[np.ndarray]]:
    """Per link, each collision hull's face planes ``(F, 4)``: ``n . p + d <= 0`` inside (cached per hand)."""
    from scipy.spatial import ConvexHull

    key = (hp.name, id(hp))
    if key not in _HULL_PLANES:
        _HULL_PLANES.clear()  # one hand per process at a time
        _HULL_PLANES[key] = {
            ln: [ConvexHull(np.asarray(v, dtype=np.float64)).equations for v in hulls]
            for ln, hulls in hp.hulls.items()
            if hulls
        }
    return _HULL_PLANES[key]


def hand_penetration_energy(
    hand, hp: HandPhysics, q: np.ndarray, root_pose: np.ndarray, query, n_points: int, seed: int = 0
) -> float:
    """DexGraspNet's E_pen: the sum over object surface points of their depth inside the hand (m).

    ``n_points`` object surface samples (seeded, area-weighted; DexGraspNet takes 2000 farthest points of a dense
    sample) are tested against every link's collision hulls posed at ``q``; a point's depth is its largest
    distance to the boundary over the hulls that contain it (for a convex hull, the smallest distance to its
    face planes). DexGraspNet's synthesis keeps grasps with E_pen < 0.001 and its validator accepts only those.

    Parameters
    ----------
    hand : Embodiment
        The hand.
    hp : HandPhysics
        Its collision hulls (link frames).
    q : ndarray (J,)
        Joints.
    root_pose : ndarray (4, 4)
        Root pose in the object frame.
    query : MeshQuery
        The (scaled) object mesh.
    n_points : int
        Object surface samples.
    seed : int
        Seed of the samples.

    Returns
    -------
    float
        E_pen in metres (a sum of depths).
    """
    from intermash_core.geometry.sampling import sample_mesh_points

    m = query.mesh
    pts = sample_mesh_points(np.asarray(m.vertices), np.asarray(m.faces), int(n_points), seed=seed)[0]
    with torch.no_grad():
        T = hand.link_poses(torch.as_tensor(q, dtype=torch.float64)[None], torch.as_tensor(root_pose)[None])
    T = T[0].double().numpy()
    index = {n: i for i, n in enumerate(hand.link_names)}
    depth = np.zeros(len(pts))
    for ln, planes in _hull_planes(hp).items():
        if ln not in index:
            continue
        Ti = T[index[ln]]
        local = (pts - Ti[:3, 3]) @ Ti[:3, :3]  # object points in the link frame
        for eq in planes:
            sd = local @ eq[:, :3].T + eq[:, 3]  # (P, F): <= 0 inside every face
            d = -sd.max(axis=1)  # > 0 inside: the distance to the nearest face plane
            np.maximum(depth, d, out=depth)
    return float(depth.sum())


def penetration_mm(hand, q: np.ndarray, root_pose: np.ndarray, query, n_points: int, seed: int = 0) -> float:
    """Maximum depth (mm) of hand surface points inside the object (exact inside test + distance)."""
    h = hand.to(dtype="float64")
    s = h.surface_samples(int(n_points), seed=seed)
    with torch.no_grad():
        pts = h.surface_points(
            torch.as_tensor(q, dtype=torch.float64)[None], s, torch.as_tensor(root_pose)[None]
        )[0]
    return float(query.penetration_depth(pts.numpy()).max(initial=0.0) * 1000.0)


def count_contact_links(handles: SceneHandles, max_separation: float) -> int:
    """Number of hand links touching the object (contact points within ``max_separation``)."""
    links = {id(c): i for i, c in enumerate(handles.link_bodies)}
    obj = handles.object_body
    touching = set()
    for c in handles.scene.get_contacts():
        b0, b1 = c.bodies
        other = b1 if b0 is obj else (b0 if b1 is obj else None)
        if other is None or id(other) not in links:
            continue
        if any(pt.separation <= max_separation for pt in c.points):
            touching.add(links[id(other)])
    return len(touching)


def _set_hand(handles: SceneHandles, hp: HandPhysics, q_init: np.ndarray, q_target: np.ndarray, drive: dict):
    art = handles.articulation
    names = [j.name for j in art.get_active_joints()]
    idx = {n: i for i, n in enumerate(hp.movable)}
    qpos = np.array([q_init[idx[n]] for n in names], dtype=np.float32)
    art.set_qpos(qpos)
    art.set_qvel(np.zeros_like(qpos))
    fl = drive.get("force_limit", "effort")
    for n in names:
        jt = handles.joint_by_name[n]
        limit = hp.efforts[n] if fl == "effort" else (float("inf") if fl in (None, "none") else float(fl))
        jt.set_drive_property(float(drive["stiffness"]), float(drive["damping"]), min(limit, 3.4e38))
        jt.set_drive_target(float(q_target[idx[n]]))
        if drive.get("max_velocity") is not None:
            jt.max_velocity = float(drive["max_velocity"])


def _root_world(hand, q, root_pose) -> np.ndarray:
    """Pose of the description's root link in the object frame (the base link sits at ``root_pose``)."""
    with torch.no_grad():
        T = hand.link_poses(torch.as_tensor(q, dtype=hand.dtype)[None])[0]  # base-link frame
    root_idx = hand.link_names.index(require(hand, "kinematic_tree", "the SAPIEN evaluator").root)
    return np.asarray(root_pose, dtype=np.float64) @ T[root_idx].double().numpy()


def _pos(body) -> np.ndarray:
    return np.asarray(body.entity_pose.p, dtype=np.float64)


def run_grasp(
    hand,
    hp: HandPhysics,
    index: int,
    q: np.ndarray,
    root_pose: np.ndarray,
    parts: list[np.ndarray],
    query,
    spec: dict,
    seed: int = 0,
) -> GraspResult:
    """Evaluate one grasp under ``spec['protocol']``; returns its :class:`GraspResult`."""
    t0 = time.perf_counter()
    pen = penetration_mm(hand, q, root_pose, query, spec["penetration"]["surface_points"], seed)
    timing = {"geometry": time.perf_counter() - t0, "build": 0.0, "simulate": 0.0}
    if spec["protocol"] == "dro":
        return _run_dro(hand, hp, index, q, root_pose, parts, spec, pen, timing)
    if spec["protocol"] == "dga":
        return _run_dga(hand, hp, index, q, root_pose, parts, query, spec, seed, pen, timing)
    return _run_dexgraspnet(hand, hp, index, q, root_pose, parts, query, spec, seed, pen, timing)


def _run_dro(hand, hp, index, q, root_pose, parts, spec, pen, timing) -> GraspResult:
    """The ``dro`` test of one grasp: close the hand on the object, then push it along each direction in turn;
    it holds when the total displacement stays under the limit and the penetration under its own."""
    sep = float(spec["contacts"]["max_separation"])
    outer, inner, _ = closing_targets(hand, q, root_pose, spec)
    t = time.perf_counter()
    hs = build_scene(hp, _root_world(hand, outer, root_pose), parts, spec)
    _set_hand(hs, hp, outer, inner, spec["drive"])
    timing["build"] = time.perf_counter() - t
    t = time.perf_counter()
    dt = float(spec["physics"]["timestep"])
    for _ in range(int(round(spec["grasp"]["duration"] / dt))):
        hs.scene.step()
    contacts = count_contact_links(hs, sep)
    p0 = _pos(hs.object_body)
    prev, disp = p0, []
    mass = hs.object_body.mass
    f = float(spec["push"]["acceleration"]) * mass
    n_push = int(round(spec["push"]["duration"] / dt))
    for d in spec["push"]["directions"]:
        force = (f * np.asarray(d, dtype=np.float64)).astype(np.float32)
        zero = np.zeros(3, dtype=np.float32)
        for _ in range(n_push):
            hs.object_body.add_force_torque(force, zero)
            hs.scene.step()
        cur = _pos(hs.object_body)
        disp.append(float(np.linalg.norm(cur - prev)))
        prev = cur
    total = float(np.linalg.norm(prev - p0))
    timing["simulate"] = time.perf_counter() - t
    ok_dir = [d <= float(spec["success"]["per_direction_max_displacement"]) for d in disp]
    valid = pen <= float(spec["success"]["max_penetration_mm"])
    success = bool(valid and np.isfinite(total) and total <= float(spec["success"]["max_displacement"]))
    return GraspResult(
        index,
        success,
        disp + [total],
        [bool(valid and o) for o in ok_dir],
        pen,
        contacts,
        None,
        timing,
        {"penetration_valid": float(valid)},
    )


def _run_dexgraspnet(hand, hp, index, q, root_pose, parts, query, spec, seed, pen, timing) -> GraspResult:
    """The ``dexgraspnet`` test of one grasp: pre-squeeze, then one fresh scene per gravity direction; it holds
    when every direction keeps enough contact links and the penetration (and, where set, ``E_pen``) is under
    its limit."""
    sep = float(spec["contacts"]["max_separation"])
    t = time.perf_counter()
    q_sq, n_contact = presqueeze(hand, q, root_pose, query, spec, seed)
    timing["geometry"] += time.perf_counter() - t
    g = spec["gravity"]
    mag = float(spec["physics"]["gravity_magnitude"])
    ok_env, disp, contacts0 = [], [], None
    for d in g["directions"]:
        t = time.perf_counter()
        hs = build_scene(hp, _root_world(hand, q_sq, root_pose), parts, spec)
        _set_hand(hs, hp, q_sq, q_sq, spec["drive"])
        timing["build"] += time.perf_counter() - t
        t = time.perf_counter()
        force = (mag * hs.object_body.mass * np.asarray(d, dtype=np.float64)).astype(np.float32)
        zero = np.zeros(3, dtype=np.float32)
        p0 = _pos(hs.object_body)
        for _ in range(int(g["steps"])):
            hs.object_body.add_force_torque(force, zero)
            hs.scene.step()
        n = count_contact_links(hs, sep)
        contacts0 = n if contacts0 is None else contacts0
        disp.append(float(np.linalg.norm(_pos(hs.object_body) - p0)))
        ok_env.append(n >= int(spec["success"]["min_contacts"]))
        timing["simulate"] += time.perf_counter() - t
    valid = pen <= float(spec["success"]["max_penetration_mm"])
    metrics = {}
    if spec["success"].get("max_e_pen") is not None:  # DexGraspNet's acceptance energy
        t = time.perf_counter()
        e_pen = hand_penetration_energy(hand, hp, q, root_pose, query, spec["success"]["e_pen_points"], seed)
        timing["geometry"] += time.perf_counter() - t
        metrics["e_pen"] = e_pen
        valid = valid and e_pen < float(spec["success"]["max_e_pen"])
    ok_env = [bool(valid and o) for o in ok_env]
    success = all(ok_env)
    res = GraspResult(
        index,
        success,
        disp,
        ok_env,
        pen,
        int(contacts0 or 0),
        None,
        timing,
        {"penetration_valid": float(valid), **metrics},
    )
    res.timing_s["presqueeze_contacts"] = float(n_contact)
    return res


def _run_dga(hand, hp, index, q, root_pose, parts, query, spec, seed, pen, timing) -> GraspResult:
    """The ``dga`` push test of one grasp: squeeze, then six pushes in sequence, each judged from its own start."""
    t = time.perf_counter()
    q_sq, n_contact = dga_squeeze(hand, q, root_pose, query, spec, seed)
    timing["geometry"] += time.perf_counter() - t
    t = time.perf_counter()
    # the hand starts at the grasp's joints, its PD target the squeezed joints (DGA sets the DOF state to the grasp)
    hs = build_scene(hp, _root_world(hand, q, root_pose), parts, spec)
    _set_hand(hs, hp, q, q_sq, spec["drive"])
    hs.object_body.disable_gravity = True
    timing["build"] = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(int(spec["squeeze"]["steps"])):
        hs.scene.step()
    contacts = count_contact_links(hs, float(spec["contacts"]["max_separation"]))
    push = spec["push"]
    if push["volume"] == "mesh":
        if not query.mesh.is_watertight:
            raise ValueError(
                "dga spec 'push.volume: mesh' needs a watertight object mesh; this one is not "
                "(use 'push.volume: parts', the simulated convex parts)"
            )
        volume = abs(float(query.mesh.volume))
    else:
        volume = float(hs.object_body.mass) / float(spec["physics"]["object_density"])
    f = float(push["force_per_volume"]) * volume
    disp = []
    for d in push["directions"]:
        u = np.asarray(d, dtype=np.float64)
        force = (f * u / np.linalg.norm(u)).astype(np.float32)
        start = _pos(hs.object_body)
        for _ in range(int(push["steps"])):
            # at the body's origin, as Isaac's apply_rigid_body_force_at_pos_tensors at the body position
            hs.object_body.add_force_at_point(force, _pos(hs.object_body).astype(np.float32))
            hs.scene.step()
        disp.append(float(np.linalg.norm(_pos(hs.object_body) - start)))
    timing["simulate"] = time.perf_counter() - t
    valid = pen <= float(spec["success"]["max_penetration_mm"])
    lim = float(spec["success"]["max_displacement"])
    ok = [bool(valid and np.isfinite(x) and x < lim) for x in disp]
    res = GraspResult(
        index, all(ok), disp, ok, pen, contacts, None, timing, {"penetration_valid": float(valid)}
    )
    res.timing_s["squeeze_points"] = float(n_contact)
    return res
