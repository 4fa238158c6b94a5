"""Convex decomposition of object meshes (CoACD), cached by content hash in the project's cache folder."""

from __future__ import annotations

import hashlib
import json

import numpy as np

__all__ = ["convex_parts", "DECOMPOSITION_VERSION"]

#: bump when the decomposition rules change (invalidates the cache)
DECOMPOSITION_VERSION = 1


def _is_convex(mesh, tol: float = 1e-3) -> bool:
    if not mesh.is_watertight or mesh.volume <= 0:
        return False
    hull = mesh.convex_hull
    return bool(abs(hull.volume - mesh.volume) <= tol * hull.volume)


def convex_parts(
    vertices: np.ndarray, faces: np.ndarray, threshold: float = 0.05, max_parts: int = 32, seed: int = 0
) -> tuple[list[np.ndarray], dict]:
    """Convex parts of a mesh (each as an (n, 3) vertex array of its hull).

    A convex mesh is one part; a mesh made of separate convex pieces (e.g. an existing decomposition) is split
    into them; anything else goes through CoACD (``threshold`` is its concavity threshold). Results are cached
    under ``cache_dir("coacd")`` by a hash of the mesh and the parameters.

    Returns
    -------
    parts : list of ndarray
        Hull vertices per part (float64).
    info : dict
        ``method`` ("convex", "components" or "coacd"), ``parts``, ``cached`` (bool), ``seconds``.
    """
    import time

    import trimesh

    from ..files import atomic_write_bytes, cache_dir

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = hashlib.sha256(
        v.tobytes() + f.tobytes() + json.dumps([threshold, max_parts, seed, DECOMPOSITION_VERSION]).encode()
    ).hexdigest()[:32]
    path = cache_dir("coacd") / f"{key}.npz"
    if path.is_file():
        with np.load(path) as z:
            n = int(z["n"])
            parts = [z[f"p{i}"] for i in range(n)]
            method = str(z["method"])
        return parts, {"method": method, "parts": len(parts), "cached": True, "seconds": 0.0}
    t = time.perf_counter()
    mesh = trimesh.Trimesh(v, f, process=True)
    if _is_convex(mesh):
        parts, method = [np.asarray(mesh.convex_hull.vertices)], "convex"
    else:
        comps = [c for c in mesh.split(only_watertight=False) if len(c.faces) >= 4]
        if len(comps) > 1 and all(_is_convex(c) for c in comps):
            parts, method = [np.asarray(c.convex_hull.vertices) for c in comps], "components"
        else:
            import coacd

            coacd.set_log_level("error")
            res = coacd.run_coacd(
                coacd.Mesh(mesh.vertices, mesh.faces),
                threshold=threshold,
                max_convex_hull=max_parts,
                seed=seed,
            )
            parts = [np.asarray(trimesh.Trimesh(pv, pf).convex_hull.vertices) for pv, pf in res]
            method = "coacd"
    import io

    buf = io.BytesIO()
    np.savez(buf, n=len(parts), method=method, **{f"p{i}": p for i, p in enumerate(parts)})
    atomic_write_bytes(path, buf.getvalue())
    return parts, {"method": method, "parts": len(parts), "cached": False, "seconds": time.perf_counter() - t}
