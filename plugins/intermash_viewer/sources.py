"""What ``intermash view PATH`` opens: a grasp file, a token folder or an evaluation folder.

:func:`open_source` decides which of the three a path is and returns a :class:`ViewSource`: a sequence of
grasps (:class:`GraspRecord`) with their object set, and for evaluation folders each grasp's result, for token
folders each grasp's tokens (loaded shard by shard, on demand). Anything else raises
:class:`~intermash_core.errors.UsageError` / :class:`~intermash_core.errors.DataFormatError` naming the path
and what was expected.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from intermash_core.errors import DataFormatError, UsageError

__all__ = [
    "GraspRecord",
    "ViewSource",
    "open_source",
    "SUCCESS_FILTERS",
    "EXPECTED",
    "PUSH_LABELS",
]

GRASP_SUFFIX = ".grasps.safetensors"
TOKEN_SUFFIX = ".tokens.safetensors"

#: what ``PATH`` may be (used in every error message)
EXPECTED = (
    f"a grasp file (*{GRASP_SUFFIX}), a token folder (written by `intermash encode`: "
    f"*/shard_*{TOKEN_SUFFIX}, index.json) or an evaluation folder (written by `intermash eval`: "
    "eval_config.json, results.jsonl)"
)

#: values of the success filter
SUCCESS_FILTERS = ("all", "success", "failure", "error", "not evaluated")

#: names of the disturbance phases per protocol (docs/evaluation.md), for the per-push display
PUSH_LABELS = {
    "dro": ("+x", "+y", "+z", "-x", "-y", "-z"),
    "dexgraspnet": ("-y", "+y", "-x", "+x", "+z", "-z"),
}


@dataclasses.dataclass
class GraspRecord:
    """One grasp as the viewer shows it.

    Attributes
    ----------
    position : int
        Position in the source (0 .. len - 1).
    index : int
        The grasp's index in its grasp file (token shards and results refer to it).
    hand : str
    joint_names : tuple of str
    object_id : str
    object_scale : float
    root_pose : ndarray or None
        (4, 4) base-link pose in the object frame (None for sampled tokens).
    joints : ndarray or None
        (J,) joint vector in ``joint_names`` order (None for sampled tokens).
    result : dict or None
        The evaluation row (``results.jsonl``) for evaluation folders.
    tokens : Tensor or None
        (n, D) tokens for token folders.
    objects_ref : dict or None
        The object set reference the grasp's object resolves through.
    """

    position: int
    index: int
    hand: str
    joint_names: tuple[str, ...]
    object_id: str
    object_scale: float
    root_pose: Any
    joints: Any
    result: dict | None = None
    tokens: Any = None
    objects_ref: dict | None = None


class ViewSource:
    """A sequence of grasps to view. Subclasses fill the per-kind parts."""

    kind: str = ""
    path: Path
    #: (N,) object id of each grasp
    object_ids: list[str]
    #: (N,) hand name of each grasp
    hands: list[str]
    #: per grasp, the evaluation row (evaluation folders) or None
    results: list[dict | None]
    #: the evaluation protocol (evaluation folders)
    protocol: str | None = None
    #: ``(name, config)`` of the representation the tokens were fitted with (token folders)
    representation: tuple[str, dict] | None = None

    def __init__(self, objects_spec: str | None = None):
        self._objects_spec = objects_spec
        self._object_sets: dict[str, Mapping] = {}

    def __len__(self) -> int:
        return len(self.object_ids)

    def record(self, position: int) -> GraspRecord:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- objects ------------------------------------------------------------------------------------------
    def object_set(self, ref: dict | None) -> Mapping:
        """The object set of a reference (``{"set", "options"}``), opened once."""
        from intermash_core.interfaces import resolve_object_set

        key = json.dumps(ref, sort_keys=True, default=str) + "|" + str(self._objects_spec)
        if key not in self._object_sets:
            meta = {"objects": ref} if isinstance(ref, Mapping) else {}
            self._object_sets[key] = resolve_object_set(self._objects_spec, meta)
        return self._object_sets[key]

    def object_mesh(self, rec: GraspRecord):
        """The grasp's object (an ``ObjectMesh``) at its scale."""
        objects = self.object_set(rec.objects_ref)
        try:
            obj = objects[rec.object_id]
        except Exception as exc:
            raise DataFormatError(
                f"{self.path}: grasp {rec.index} refers to object {rec.object_id!r}, which the object set "
                f"{getattr(objects, 'name', '?')!r} cannot open ({exc}); pass the right set with --objects"
            ) from exc
        return obj.scaled(rec.object_scale)

    # -- filters ------------------------------------------------------------------------------------------
    def status(self, position: int) -> str:
        """``success`` / ``failure`` / ``error`` / ``not evaluated`` of one grasp."""
        r = self.results[position] if self.results else None
        if r is None:
            return "not evaluated"
        if r.get("error"):
            return "error"
        return "success" if r.get("success") else "failure"

    def select(self, object_id: str | None = None, success: str | None = None) -> list[int]:
        """Positions of the grasps on ``object_id`` (None or ``"all"``: any) with status ``success``.

        ``success`` is one of :data:`SUCCESS_FILTERS` (None or ``"all"``: any).
        """
        if success not in (None, "all") and success not in SUCCESS_FILTERS:
            raise UsageError(f"success filter {success!r} is not one of {', '.join(SUCCESS_FILTERS)}")
        if object_id not in (None, "all") and object_id not in set(self.object_ids):
            known = sorted(set(self.object_ids))
            raise UsageError(
                f"{self.path}: no grasp on object {object_id!r}; objects: {', '.join(known[:20])}"
                + (" ..." if len(known) > 20 else "")
            )
        out = []
        for i, oid in enumerate(self.object_ids):
            if object_id not in (None, "all") and oid != object_id:
                continue
            if success not in (None, "all") and self.status(i) != success:
                continue
            out.append(i)
        return out

    def describe(self) -> str:
        n_obj = len(set(self.object_ids))
        hands = ", ".join(sorted(set(self.hands)))
        return f"{self.kind}: {self.path} ({len(self)} grasps, {n_obj} objects, hand {hands})"


class GraspFileSource(ViewSource):
    kind = "grasps"

    def __init__(self, path: Path, objects_spec: str | None = None, grasps=None):
        from intermash_core import load_grasps

        super().__init__(objects_spec)
        self.path = Path(path)
        self.grasps = grasps if grasps is not None else load_grasps(self.path)
        g = self.grasps
        self.object_ids = list(g.object_ids)
        self.hands = [g.hand] * len(g)
        self.results = []
        self._ref = g.meta.get("objects") if isinstance(g.meta.get("objects"), Mapping) else None

    def record(self, position: int) -> GraspRecord:
        g = self.grasps
        res = self.results[position] if self.results else None
        return GraspRecord(
            position,
            position,
            g.hand,
            tuple(g.joint_names),
            g.object_ids[position],
            float(g.object_scales[position]),
            g.root_pose[position],
            g.joints[position],
            result=res,
            objects_ref=self._ref,
        )


class EvalFolderSource(GraspFileSource):
    kind = "eval"

    def __init__(self, folder: Path, objects_spec: str | None = None, grasps_file: str | Path | None = None):
        from intermash_core import load_grasps
        from intermash_core.files import read_jsonl
        from intermash_core.grasp_file import grasps_hash

        folder = Path(folder)
        cfg_path = folder / "eval_config.json"
        if (
            grasps_file is not None
        ):  # results written by the evaluator inside another job (no eval_config.json)
            grasps_path = Path(grasps_file)
            if not grasps_path.is_file():
                raise UsageError(
                    f"--grasps {str(grasps_file)!r} does not exist; expected the evaluated grasp file"
                )
            cfg = json.loads(cfg_path.read_text()) if cfg_path.is_file() else {"grasps": str(grasps_path)}
        else:
            if not cfg_path.is_file():
                raise DataFormatError(
                    f"{folder}: an evaluation folder needs eval_config.json (written by `intermash eval GRASPS "
                    f"--out {folder}`), naming the grasp file the results belong to; for results without it "
                    "name the grasp file with --grasps FILE"
                )
            try:
                cfg = json.loads(cfg_path.read_text())
            except json.JSONDecodeError as exc:
                raise DataFormatError(f"{cfg_path}: not valid JSON ({exc})") from exc
            if not isinstance(cfg, Mapping) or not cfg.get("grasps"):
                raise DataFormatError(f"{cfg_path}: field 'grasps' (the evaluated grasp file) is missing")
            grasps_path = _find_grasps(folder, str(cfg["grasps"]))
        grasps = load_grasps(grasps_path)
        objects = cfg.get("objects")
        if isinstance(objects, Mapping):
            grasps.meta = {**grasps.meta, "objects": dict(objects)}
            spec = objects_spec
        else:  # a set name or mesh folder given to `intermash eval --objects`
            spec = objects_spec or (str(objects) if objects else None)
        super().__init__(grasps_path, spec, grasps)
        self.path = folder
        self.grasps_path = grasps_path
        self.eval_config = dict(cfg)
        run_path = folder / "run.json"
        run = json.loads(run_path.read_text()) if run_path.is_file() else {}
        self.protocol = str(run.get("protocol") or cfg.get("protocol") or "") or None
        n = len(grasps)
        named = "--grasps names" if grasps_file is not None else "eval_config.json names"
        if run.get("n") not in (None, n):
            raise DataFormatError(
                f"{run_path}: the results are for {run['n']} grasps, but {grasps_path} holds {n}; "
                f"{named} another grasp file than the one evaluated"
            )
        if run.get("grasps_hash") and grasps_hash(grasps) != run["grasps_hash"]:
            fix = (
                "name the grasp file the evaluation ran on with --grasps FILE"
                if grasps_file is not None
                else "the file was overwritten after the evaluation (e.g. resampled); view it alone, or "
                "evaluate it again into another folder"
            )
            raise DataFormatError(
                f"{grasps_path} holds other grasps than the ones evaluated in {folder} (grasps_hash "
                f"{grasps_hash(grasps)}, {run_path} has {run['grasps_hash']}), so the results would be shown on "
                f"the wrong grasps; {fix}"
            )
        self.results = [None] * n
        for row in read_jsonl(folder / "results.jsonl"):  # a rerun appends: the last row of an index wins
            i = row.get("index")
            if isinstance(i, int) and 0 <= i < n:
                self.results[i] = row
        summary_path = folder / "summary.json"
        self.summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None

    def describe(self) -> str:
        done = sum(r is not None for r in self.results)
        ok = sum(self.status(i) == "success" for i in range(len(self)))
        return (
            f"eval: {self.path} ({self.protocol or '?'}; {done}/{len(self)} evaluated, {ok} successful; "
            f"grasps {self.grasps_path})"
        )


class TokenFolderSource(ViewSource):
    kind = "tokens"

    def __init__(self, path: Path, shards: list[Path], objects_spec: str | None = None):
        super().__init__(objects_spec)
        self.path = Path(path)
        self.shards = shards
        self._shard_meta = [_token_meta(p) for p in shards]
        self._loaded: dict[int, Any] = {}
        self.object_ids, self.hands, self._where = [], [], []
        for k, m in enumerate(self._shard_meta):
            for j, oid in enumerate(m["object_ids"]):
                self.object_ids.append(str(oid))
                self.hands.append(m["hand"])
                self._where.append((k, j))
        self.results = []
        reps = {
            (m["representation"], json.dumps(m["representation_config"], sort_keys=True))
            for m in self._shard_meta
        }
        if len(reps) > 1:
            raise DataFormatError(
                f"{path}: the shards were fitted with different representations or options "
                f"({sorted(r for r, _ in reps)}); view one encode folder at a time"
            )
        if self._shard_meta:
            m = self._shard_meta[0]
            self.representation = (m["representation"], dict(m["representation_config"]))

    def _shard(self, k: int):
        from intermash_core.token_file import load_tokens

        if k not in self._loaded:
            if len(self._loaded) >= 2:
                self._loaded.pop(next(iter(self._loaded)))
            self._loaded[k] = load_tokens(self.shards[k])
        return self._loaded[k]

    def record(self, position: int) -> GraspRecord:
        k, j = self._where[position]
        s = self._shard(k)
        return GraspRecord(
            position,
            int(s.grasp_index[j]),
            s.hand,
            tuple(s.joint_names),
            s.object_ids[j],
            float(s.object_scales[j]),
            None if s.root_pose is None else s.root_pose[j],
            None if s.joints is None else s.joints[j],
            tokens=s.tokens[j],
            objects_ref=s.objects,
        )

    def describe(self) -> str:
        rep = self.representation[0] if self.representation else "?"
        return (
            f"tokens: {self.path} ({len(self)} grasps in {len(self.shards)} shards, representation {rep}, "
            f"hand {', '.join(sorted(set(self.hands)))})"
        )


def _token_meta(path: Path) -> dict:
    """A token shard's metadata, its schema checked by the core's reader, without reading its tensors."""
    from intermash_core.grasp_file import read_schema_file
    from intermash_core.token_file import SCHEMA, SCHEMA_VERSION

    meta, _ = read_schema_file(
        path, SCHEMA, SCHEMA_VERSION, framework="pt", kind="token file", suffix=TOKEN_SUFFIX, tensors=False
    )
    try:
        return {
            "hand": meta["hand"],
            "object_ids": json.loads(meta["object_ids"]),
            "representation": meta["representation"],
            "representation_config": json.loads(meta.get("representation_config", "{}")),
        }
    except (KeyError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"{path}: metadata field {exc} is missing or not valid JSON") from exc


def _find_grasps(folder: Path, stored: str) -> Path:
    """The grasp file ``eval_config.json`` names (stored as given on the command line: maybe relative)."""
    p = Path(stored).expanduser()
    candidates = [p] if p.is_absolute() else [Path.cwd() / p, folder / p, folder.parent / p, folder / p.name]
    for c in candidates:
        if c.is_file():
            return c
    raise DataFormatError(
        f"{folder / 'eval_config.json'}: the evaluated grasp file {stored!r} was not found (looked at "
        f"{', '.join(str(c) for c in candidates)}); run the viewer from the folder `intermash eval` ran in"
    )


def _token_shards(folder: Path) -> list[Path]:
    """The shards ``index.json`` lists (checked by the core's reader when it has a schema), else every
    ``*.tokens.safetensors`` below ``folder`` (an unfinished encode, or a folder of sampled shards)."""
    index = folder / "index.json"
    if index.is_file():
        try:
            data = json.loads(index.read_text())
        except json.JSONDecodeError as exc:
            raise DataFormatError(f"{index}: not valid JSON ({exc})") from exc
        if isinstance(data, Mapping) and "schema" in data:
            from intermash_core.token_data import open_token_folder

            data = open_token_folder(folder).index
        shards = [folder / s for s in data.get("shards", [])] if isinstance(data, Mapping) else []
        missing = [s for s in shards if not s.is_file()]
        if missing:
            raise DataFormatError(f"{index}: lists shards that do not exist: {[str(m) for m in missing[:3]]}")
        if shards:
            return shards
    return sorted(folder.rglob(f"*{TOKEN_SUFFIX}"))


def open_source(path: str | Path, objects: str | None = None, grasps: str | Path | None = None) -> ViewSource:
    """Open ``path`` as a grasp file, a token folder (or one token shard) or an evaluation folder.

    Parameters
    ----------
    path : str or Path
    objects : str, optional
        Object set name or mesh folder overriding the one the files refer to.
    grasps : str or Path, optional
        For an evaluation folder without ``eval_config.json``: the grasp file its results belong to.

    Raises
    ------
    UsageError
        ``path`` does not exist, or is a folder of none of the three kinds.
    DataFormatError
        A file does not have the layout its kind requires (the message names the file and field).
    """
    p = Path(path).expanduser()
    if grasps is not None and p.is_file():
        raise UsageError(f"--grasps is for evaluation folders; {str(p)!r} is a file")
    if not p.exists():
        raise UsageError(f"view: {str(path)!r} does not exist; expected {EXPECTED}")
    if p.is_file():
        if p.name.endswith(TOKEN_SUFFIX):
            return TokenFolderSource(p, [p], objects)
        if p.name.endswith(GRASP_SUFFIX):
            return GraspFileSource(p, objects)
        raise DataFormatError(
            f"view: {str(p)!r} is neither a grasp file nor a token file; expected {EXPECTED}"
        )
    if (p / "eval_config.json").is_file() or (p / "results.jsonl").is_file():
        return EvalFolderSource(p, objects, grasps)
    if grasps is not None:
        raise UsageError(f"--grasps is for evaluation folders; {str(p)!r} has no results.jsonl")
    shards = _token_shards(p)
    if shards:
        return TokenFolderSource(p, shards, objects)
    grasp_files = sorted(p.rglob(f"*{GRASP_SUFFIX}"))
    hint = ""
    if grasp_files:
        hint = f"; it holds grasp files: view one of them, e.g. `intermash view {grasp_files[0]}`"
    raise UsageError(f"view: the folder {str(p)!r} is none of the three kinds: expected {EXPECTED}{hint}")
