"""``intermash adapt HAND --ckpt CKPT``: a new hand from its URDF to good grasps, with no dataset and no GPU.

A closed loop of public commands (each a stage that a rerun skips once its output exists; docs/adapt.md)::

    round r:  sample     HAND on the train objects (``intermash sample --split train``): zero-shot from its
                         template in round 0, from the previous round's model and its retrieval bank after that
              refine     the candidates with the synthesis energy (``intermash data refine``)
              filter     simulate them (``intermash eval --protocol dro``); the accepted ones join HAND's dataset
                         (``OUT/dataset``, the shipped dataset format: ``intermash data info OUT/dataset``)
              tokens     encode the accepted grasps with the checkpoint's representation (``intermash encode``)
              finetune   the previous model on every accepted grasp so far, replaying the checkpoint's own hands
                         (``intermash train PRESET init_from=... bank_keep=[own hands]``)
              measure    the raw generator (sample + IK, no refinement) on the test objects (``sample --eval``)

Before round 0 the starting checkpoint is measured the same way (``zero_shot`` in the report: the zero-shot
baseline) and, once, ``replay`` grasps of each of its hands are encoded from the replay dataset. The loop stops
after ``rounds`` rounds or when the next round would end after ``minutes`` (the time of the last round is the
estimate), whichever comes first. ``OUT/model.ckpt`` is replaced (atomically) only when a round has finished,
so an interrupted run leaves the last finished round's model; a rerun continues from the first unfinished stage.

Files: ``OUT/adapt.json`` (the run's identity: a rerun with other settings is refused, naming them),
``OUT/report.json``, ``OUT/report.md`` (the table and pictures of the best and worst test grasps),
``OUT/model.ckpt``, ``OUT/dataset/``, ``OUT/rounds/rNN/`` (each stage's output), ``OUT/replay/``.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path

import numpy as np

from intermash_core.cli import run_command
from intermash_core.config import check_fields
from intermash_core.errors import UsageError
from intermash_core.files import atomic_write_json, atomic_write_text

__all__ = ["AdaptConfig", "run_adapt"]


@dataclasses.dataclass
class AdaptConfig:
    """``intermash adapt HAND --ckpt CKPT [key=value ...]`` (every field can be given as ``key=value``)."""

    hand: str = ""  # any registered hand (e.g. one added a minute earlier with `intermash hand add`)
    ckpt: str = ""  # a DiT checkpoint of `intermash train` (default of the CLI: the shipped one)
    objects: str = "primitives"  # an object set with train and test objects
    out: str = ""  # default: runs/adapt/<hand>
    minutes: float = 60.0  # stop before a round that would end after this (> 0)
    rounds: int = 10  # at most this many rounds
    candidates: int = 8  # samples per train object and round
    train_objects: int = 0  # at most this many train objects, spread over the split (0: all)
    refine_iterations: int = 200  # synthesis-energy steps per candidate (`data refine iterations=`)
    finetune_steps: int = 150  # training steps per round
    replay: int = 64  # grasps of each of the checkpoint's own hands replayed in fine-tuning (0: none)
    replay_dataset: str = ""  # where the replayed grasps come from (default: the shipped dataset)
    # where their token folders are kept (default OUT/replay); runs that adapt the same checkpoint can share one
    replay_dir: str = ""
    new_hand_ratio: float = 0.5  # share of each training batch drawn from HAND's grasps
    lr: float = 3e-4
    muon_lr: float = 0.005
    batch_size: int = 64
    train_config: str = ""  # `intermash train` config or preset (default: the checkpoint's preset)
    test_samples: int = 16  # raw samples per test object (the measurement)
    test_objects: int = 0  # at most this many test objects (0: all)
    protocol: str = "dro"  # the filter's and the measurement's protocol
    # robust filter (0: off): a candidate that passes joins the dataset only when `robust_copies` perturbed copies
    # of it (root moved ~robust_root_mm and turned ~robust_root_deg, joints ~robust_joint_rad; Gaussian, seeded)
    # pass too: marginal grasps, whose verdict a small error flips, are left out (docs/adapt.md, "Robust filter").
    # On by default since 2026-12-21: with it three new hands reach >= 70 % raw success within the hour.
    robust_copies: int = 2
    robust_root_mm: float = 2.0
    robust_root_deg: float = 1.0
    robust_joint_rad: float = 0.02
    workers: int = 2  # simulation workers
    seed: int = 0

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid field."""
        checks = [
            ("hand", bool(self.hand), "is required (a registered hand; `intermash hand list`)"),
            ("ckpt", bool(self.ckpt), "is required (a model.ckpt of `intermash train`)"),
            ("minutes", self.minutes > 0, "must be > 0 (the time budget of the loop)"),
            ("rounds", self.rounds >= 1, "must be >= 1"),
            ("candidates", self.candidates >= 1, "must be >= 1"),
            ("train_objects", self.train_objects >= 0, "must be >= 0 (0: all)"),
            ("refine_iterations", self.refine_iterations >= 0, "must be >= 0 (0: no refinement)"),
            ("finetune_steps", self.finetune_steps >= 1, "must be >= 1"),
            ("replay", self.replay >= 0, "must be >= 0 (0: no replay)"),
            ("new_hand_ratio", 0 < self.new_hand_ratio <= 1, "must be in (0, 1]"),
            ("batch_size", self.batch_size >= 1, "must be >= 1"),
            ("test_samples", self.test_samples >= 1, "must be >= 1"),
            ("test_objects", self.test_objects >= 0, "must be >= 0 (0: all)"),
            ("workers", self.workers >= 0, "must be >= 0 (0: simulate in this process)"),
            ("robust_copies", self.robust_copies >= 0, "must be >= 0 (0: no robust filter)"),
            ("robust_root_mm", self.robust_root_mm >= 0, "must be >= 0"),
            ("robust_root_deg", self.robust_root_deg >= 0, "must be >= 0"),
            ("robust_joint_rad", self.robust_joint_rad >= 0, "must be >= 0"),
        ]
        check_fields(self, "adapt", checks)


#: settings a rerun may change: the budget and the resources (everything else is the run's identity)
RESUMABLE = ("minutes", "rounds", "workers", "out", "replay_dir")


# -- preparation ---------------------------------------------------------------------------------------------
@dataclasses.dataclass
class _Plan:
    """What the checks before any work found out."""

    out: Path
    hand: str
    own_hands: list[str]  # the checkpoint's hands (replayed)
    bank_hands: list[str]  # those its retrieval bank holds (kept whole in fine-tuning)
    representation: str
    representation_options: list[str]  # key=value
    train_config: str
    sampling: list[str]  # the checkpoint's sampling defaults, key=value, for the fine-tuned checkpoints
    train_ids: list[str]
    test_ids: list[str]


def _plan(cfg: AdaptConfig) -> _Plan:
    from intermash_core import create
    from intermash_core.files import check_output_folder
    from intermash_core.interfaces import resolve_object_set

    cfg.validate()
    out = check_output_folder(Path(cfg.out or f"runs/adapt/{cfg.hand}"), "--out")
    create("hands", cfg.hand)  # an unknown hand fails here, listing the registered ones
    if not Path(cfg.ckpt).is_file():
        raise UsageError(f"adapt: --ckpt {cfg.ckpt} does not exist (a model.ckpt of `intermash train`)")
    gen = create("generators", "dit", {"checkpoint": str(cfg.ckpt)})  # a foreign file: DataFormatError
    if not gen.representation_name:
        raise UsageError(
            f"adapt: {cfg.ckpt} does not record its representation; retrain it with this version"
        )
    from intermash_core.registry import get_registry

    reps = get_registry().names("representations")
    if gen.representation_name not in reps:
        raise UsageError(
            f"adapt: {cfg.ckpt} generates {gen.representation_name!r} tokens, a representation that is not "
            f"registered here ({', '.join(sorted(reps))}); install its plugin"
        )
    preset = cfg.train_config or gen.training_preset
    if not preset:
        raise UsageError(f"adapt: {cfg.ckpt} records no training preset; give train_config=PRESET or a YAML")
    objects = resolve_object_set(cfg.objects)
    train_ids, test_ids = objects.ids("train"), objects.ids("test")
    if not train_ids or not test_ids:
        raise UsageError(
            f"adapt: the object set {cfg.objects!r} has {len(train_ids)} train and {len(test_ids)} test objects; "
            "the loop samples and fine-tunes on train objects and measures on test objects, so it needs both "
            "(a mesh folder: give its options a split, or use a named set such as primitives)"
        )
    train_ids = _spread(train_ids, cfg.train_objects)
    test_ids = _spread(test_ids, cfg.test_objects)
    opts = [f"{k}={_yaml_value(v)}" for k, v in sorted(gen.representation_config.items())]
    sampling = [
        f"sampling.{k}={_yaml_value(v)}"
        for k, v in sorted(gen.sampling_defaults.items())
        if not isinstance(v, (dict, list))
    ]
    own = [h for h in gen.hands if h != cfg.hand]
    return _Plan(
        out, cfg.hand, own, [h for h in gen.retrieval_hands if h != cfg.hand], gen.representation_name, opts,
        str(preset), sampling, train_ids, test_ids,
    )  # fmt: skip


def _spread(ids: list[str], n: int) -> list[str]:
    if n and n < len(ids):
        return [ids[i] for i in np.linspace(0, len(ids) - 1, n).round().astype(int)]
    return list(ids)


def _yaml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    return str(v)


def _identity(cfg: AdaptConfig) -> dict:
    from intermash_core.files import sha256_file

    d = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in RESUMABLE}
    d["ckpt"] = sha256_file(cfg.ckpt)
    # off (robust_copies=0): the identity of the runs made before the robust filter existed
    if not cfg.robust_copies:
        d = {k: v for k, v in d.items() if not k.startswith("robust_")}
    return d


def _check_identity(cfg: AdaptConfig, out: Path) -> None:
    """A run folder belongs to one run: refuse another's settings before anything is written."""
    ident = _identity(cfg)
    path = out / "adapt.json"
    if path.is_file():
        try:
            old = json.loads(path.read_text()).get("identity", {})
        except ValueError as exc:
            raise UsageError(
                f"adapt: {path} is not readable ({exc}); delete {out} or choose another --out"
            ) from None
        diff = sorted(k for k in set(old) | set(ident) if old.get(k) != ident.get(k))
        if diff:
            shown = "; ".join(f"{k}: {old.get(k)!r} -> {ident.get(k)!r}" for k in diff[:4])
            raise UsageError(
                f"adapt: {out} holds another adapt run ({', '.join(diff)} differ: {shown}); rerun it with its "
                f"own settings to resume ({path}; minutes, rounds and workers may change) or choose another --out"
            )
    atomic_write_json(path, {"identity": ident, "config": dataclasses.asdict(cfg)})


# -- stages --------------------------------------------------------------------------------------------------
def _sample(ckpt: Path, plan: _Plan, split: str, num: int, seed: int, out: Path, cfg, evaluate: bool):
    """``intermash sample`` of the ``split`` objects (``plan.train_ids`` / ``test_ids``) into ``out``; returns
    its printed JSON."""
    limit = cfg.train_objects if split == "train" else cfg.test_objects
    argv = [
        "sample", "--ckpt", str(ckpt), "--hand", plan.hand, "--objects", cfg.objects, "--split", split,
        "--max-objects", str(limit), "--num", str(num), "--out", str(out), "--seed", str(seed),
    ]  # fmt: skip
    if evaluate:
        argv += ["--eval", cfg.protocol, "--workers", str(cfg.workers)]
    printed = run_command(argv)
    return json.loads(printed[printed.index("{") :])


def _measure(ckpt: Path, plan: _Plan, cfg: AdaptConfig, folder: Path) -> dict:
    """The raw generator on the test objects (the same seed every round: the draws differ only by the model)."""
    path = folder / "measure.json"
    if path.is_file():
        return json.loads(path.read_text())
    folder.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    r = _sample(ckpt, plan, "test", cfg.test_samples, cfg.seed + 1000, folder / "test.grasps.safetensors",
                cfg, evaluate=True)  # fmt: skip
    res = {
        "success_rate": r["eval"]["success_rate"],
        "penetration_mm_mean": r["eval"]["penetration_mm_mean"],
        "suc1": r["eval"]["suc1"],
        "diversity": r["eval"]["diversity"],
        "grasps": r["grasps"],
        "init": r["init"],
        "zero_shot": r["zero_shot"],
        "seconds": round(time.perf_counter() - t, 1),
    }
    atomic_write_json(path, res)
    return res


def _results(folder: Path) -> dict[int, dict]:
    from intermash_core.files import read_jsonl

    return {int(r["index"]): r for r in read_jsonl(folder / "results.jsonl")}


def _encode(grasps: Path, plan: _Plan, out: Path) -> Path:
    if not (out / "index.json").is_file():
        run_command(
            ["encode", "--representation", plan.representation, "--data", str(grasps), "--out", str(out),
             *plan.representation_options]
        )  # fmt: skip
    return out


def _replay(cfg: AdaptConfig, plan: _Plan, progress) -> dict[str, Path]:
    """Token folders of ``cfg.replay`` grasps of each of the checkpoint's own hands (encoded once)."""
    if not cfg.replay or not plan.own_hands:
        return {}
    from intermash_core import save_grasps
    from intermash_core.dataset import default_dataset, open_dataset

    root = Path(cfg.replay_dataset) if cfg.replay_dataset else default_dataset()
    ds = open_dataset(root)
    missing = [h for h in plan.own_hands if h not in ds.hands]
    if missing:
        raise UsageError(
            f"adapt: the replay dataset {root} has no grasps of the checkpoint's hands {missing} (it has "
            f"{ds.hands}); give replay_dataset=FOLDER with them, or replay=0 to fine-tune without replay"
        )
    folders = {}
    where = Path(cfg.replay_dir) if cfg.replay_dir else plan.out / "replay"
    for h in plan.own_hands:
        folder = where / f"{h}-{cfg.replay}"
        if not (folder / "index.json").is_file():
            progress(f"[replay] encoding {cfg.replay} grasps of {h} from {ds.name}")
            g = ds.load(h)
            idx = np.unique(np.linspace(0, len(g) - 1, min(cfg.replay, len(g))).round().astype(int))
            f = where / f"{h}-{cfg.replay}.grasps.safetensors"
            if not f.is_file():
                save_grasps(f, g.select(idx))
            _encode(f, plan, folder)
        folders[h] = folder
    return folders


def _accepted_dataset(cfg: AdaptConfig, plan: _Plan, rounds: list[int]) -> dict:
    """Rewrite ``OUT/dataset`` from the finished filters of ``rounds`` (the shipped dataset's format)."""
    from intermash_core import GraspBatch, load_grasps
    from intermash_core.dataset import HandGrasps, write_evaluated_dataset

    cands = []
    for r in rounds:
        rd = plan.out / "rounds" / f"r{r:02d}"
        g = load_grasps(rd / "refined.grasps.safetensors")
        rows = _results(rd / "filter")
        passed = np.array([bool(rows[i]["success"]) for i in range(len(g))])
        ok = passed.copy()
        if cfg.robust_copies:  # accepted = passed and every perturbed copy passed (the round's accepted file)
            ok[:] = False
            ok[_robust_survivors(list(np.flatnonzero(passed)), cfg.robust_copies, rd / "robust")] = True
            g.extras["passed_filter"] = passed.astype(np.uint8)
        g.extras["success"] = ok.astype(np.uint8)
        g.extras["penetration_mm"] = np.array([float(rows[i]["penetration_mm"]) for i in range(len(g))])
        g.extras["round"] = np.full(len(g), r, dtype=np.int64)
        cands.append(g)
    config = "# intermash adapt (the loop's settings; OUT/adapt.json)\n" + "".join(
        f"{k}: {json.dumps(v)}\n" for k, v in dataclasses.asdict(cfg).items()
    )
    entries = write_evaluated_dataset(
        plan.out / "dataset",
        f"adapt-{plan.hand}",
        1,
        {plan.hand: HandGrasps(GraspBatch.concatenate(cands), config, {"rounds": list(rounds)})},
        cfg.protocol,
        f"intermash adapt {plan.hand} (sample, data refine, eval {cfg.protocol}: the accepted grasps)",
    )
    return {"hand": plan.hand, "protocol": cfg.protocol, **entries[plan.hand]}


def _finetune(cfg: AdaptConfig, plan: _Plan, init: Path, r: int, hand_folders: list[tuple[Path, int]],
              replay: dict[str, Path]) -> Path:  # fmt: skip
    """Fine-tune ``init`` on HAND's token folders (with their grasp counts) and the replay folders."""
    run = plan.out / "rounds" / f"r{r:02d}" / "train"
    if (run / "model.ckpt").is_file() and (run / "done.json").is_file():
        return run / "model.ckpt"
    folders = [f for f, _ in hand_folders] + list(replay.values())
    total = sum(n for _, n in hand_folders)
    share = cfg.new_hand_ratio if replay else 1.0
    ratios = [share * n / total for _, n in hand_folders]
    ratios += [(1 - share) / len(replay) for _ in replay]
    steps = cfg.finetune_steps
    run_command(
        [
            "train", plan.train_config, f"data=[{','.join(str(f) for f in folders)}]",
            f"ratios=[{','.join(f'{x:.6g}' for x in ratios)}]", f"out={run}", f"init_from={init}",
            f"max_steps={steps}", "warmup_steps=10", f"lr={cfg.lr}", f"muon_lr={cfg.muon_lr}",
            f"batch_size={cfg.batch_size}", f"checkpoint_every={steps}", f"val_every={steps}",
            "val_geometry=false", "val_sample_steps=0", "select=''", "progress=false", f"seed={cfg.seed + r}",
            f"bank_keep=[{','.join(plan.bank_hands)}]", *plan.sampling,
        ]
    )  # fmt: skip
    atomic_write_json(
        run / "done.json", {"steps": steps, "data": [str(f) for f in folders], "ratios": ratios}
    )
    return run / "model.ckpt"


def _install(src: Path, dst: Path) -> None:
    """Copy ``src`` over ``dst`` atomically (a reader never sees half a checkpoint)."""
    tmp = dst.with_name(f".{dst.name}.partial")
    shutil.copyfile(src, tmp)
    tmp.replace(dst)


def _robust_filter(cfg: AdaptConfig, plan: _Plan, refined: Path, ok: list[int], r: int, rd: Path) -> None:
    """Simulate ``cfg.robust_copies`` perturbed copies of the candidates that passed (rows ``ok`` of ``refined``)
    into ``rd/robust`` (``intermash eval``; copy-major, :func:`intermash_core.perturb.perturb_grasps`)."""
    from intermash_core import create, load_grasps, save_grasps
    from intermash_core.perturb import Perturbation, perturb_grasps

    scale = Perturbation(cfg.robust_root_mm / 1000, np.radians(cfg.robust_root_deg), cfg.robust_joint_rad)
    hand = create("hands", plan.hand, {"dtype": "float64"})
    copies = perturb_grasps(load_grasps(refined).select(np.asarray(ok)), hand, cfg.robust_copies, scale,
                            seed=cfg.seed + 7919 * (r + 1))  # fmt: skip
    path = rd / "robust.grasps.safetensors"
    if not path.is_file():
        save_grasps(path, copies)
    run_command(["eval", str(path), "--protocol", cfg.protocol, "--out", str(rd / "robust"), "--workers",
                 str(cfg.workers), "--seed", str(cfg.seed)])  # fmt: skip


def _robust_survivors(ok: list[int], copies: int, folder: Path) -> list[int]:
    """The rows of ``ok`` whose every perturbed copy passed (the copies' results in ``folder``; none when ``ok``
    is empty, since no copies were made)."""
    if not ok:
        return []
    rows = _results(folder)
    n = len(ok)
    return [i for j, i in enumerate(ok) if all(rows[c * n + j]["success"] for c in range(copies))]


def _round(cfg: AdaptConfig, plan: _Plan, r: int, ckpt: Path, replay: dict, progress) -> dict:
    """Run (or finish) round ``r`` from checkpoint ``ckpt``; returns its record."""
    rd = plan.out / "rounds" / f"r{r:02d}"
    rec_path = rd / "round.json"
    if rec_path.is_file():
        return json.loads(rec_path.read_text())
    rd.mkdir(parents=True, exist_ok=True)
    times = json.loads((rd / "times.json").read_text()) if (rd / "times.json").is_file() else {}

    def stage(name: str, fn):
        if name in times:
            return
        progress(f"[round {r}] {name}")
        t = time.perf_counter()
        fn()
        times[name] = round(time.perf_counter() - t, 1)
        atomic_write_json(rd / "times.json", times)

    cand, refined = rd / "candidates.grasps.safetensors", rd / "refined.grasps.safetensors"
    stage(
        "sample",
        lambda: atomic_write_json(
            rd / "sample.json", _sample(ckpt, plan, "train", cfg.candidates, cfg.seed + r, cand, cfg, False)
        ),
    )  # the command's own report (its seconds per stage: condition, sample, ik)
    stage(
        "refine",
        lambda: run_command(
            ["data", "refine", str(cand), f"iterations={cfg.refine_iterations}", f"seed={cfg.seed + r}",
             "--out", str(refined)]
        ),
    )  # fmt: skip
    stage(
        "filter",
        lambda: run_command(
            ["eval", str(refined), "--protocol", cfg.protocol, "--out", str(rd / "filter"), "--workers",
             str(cfg.workers), "--seed", str(cfg.seed)]
        ),
    )  # fmt: skip
    from intermash_core import load_grasps, save_grasps

    rows = _results(rd / "filter")
    n_cand = len(rows)
    ok = [i for i in sorted(rows) if rows[i]["success"]]
    passed = len(ok)
    if cfg.robust_copies and ok:
        stage("robust", lambda: _robust_filter(cfg, plan, refined, ok, r, rd))
        ok = _robust_survivors(ok, cfg.robust_copies, rd / "robust")
    accepted = rd / "accepted.grasps.safetensors"

    def write_accepted():
        if ok:
            save_grasps(accepted, load_grasps(refined).select(np.asarray(ok)))

    stage("accept", write_accepted)
    done = [int(p.parent.name[1:]) for p in sorted((plan.out / "rounds").glob("r*/round.json"))]
    dataset = _accepted_dataset(cfg, plan, done + [r])
    stage("tokens", lambda: _encode(accepted, plan, rd / "tokens") if ok else None)
    hand_folders = []
    for k in done + [r]:
        f = plan.out / "rounds" / f"r{k:02d}" / "tokens"
        if (f / "index.json").is_file():
            hand_folders.append((f, json.loads((f / "index.json").read_text())["tokens"]))
    model = ckpt
    trained = bool(hand_folders)
    if trained:
        stage("finetune", lambda: _finetune(cfg, plan, ckpt, r, hand_folders, replay))
        model = rd / "train" / "model.ckpt"
    stage("measure", lambda: _measure(model, plan, cfg, rd / "measure"))
    m = json.loads((rd / "measure" / "measure.json").read_text())
    rec = {
        "round": r,
        "success_rate": m["success_rate"],
        "penetration_mm_mean": m["penetration_mm_mean"],
        "accepted": len(ok),
        "passed": passed,  # candidates that passed the filter (more than `accepted` with the robust filter)
        "candidates": n_cand,
        "seconds": round(sum(times.values()), 1),
        "accepted_total": dataset["accepted"],
        "trained": trained,
        "init": m["init"],
        "stage_seconds": times,
        "checkpoint": str(model.relative_to(plan.out)) if model != ckpt else str(ckpt),
    }
    _install(model, plan.out / "model.ckpt")
    atomic_write_json(rec_path, rec)
    return rec


# -- the loop ------------------------------------------------------------------------------------------------
def run_adapt(cfg: AdaptConfig, progress=None) -> dict:
    """Run (or resume) the loop; returns the report (also ``OUT/report.json`` and ``OUT/report.md``).

    ``progress(message)`` hears a line per stage (the CLI prints them); default: silent.

    Raises
    ------
    ConfigError, UsageError, DataFormatError
        Before any work: a bad option, an unknown hand, a foreign checkpoint, an object set without a train or
        test split, a run folder of another run.
    """
    if progress is None:
        progress = lambda message: None  # noqa: E731
    plan = _plan(cfg)
    plan.out.mkdir(parents=True, exist_ok=True)
    _check_identity(cfg, plan.out)
    report_path = plan.out / "report.json"
    report = json.loads(report_path.read_text()) if report_path.is_file() else {}
    report.update({"hand": plan.hand, "checkpoint": str(cfg.ckpt), "objects": cfg.objects})
    report.setdefault("setup_seconds", 0.0)

    def save():
        atomic_write_json(report_path, report)
        _report_md(cfg, plan, report)

    if "zero_shot" not in report:
        progress("[zero-shot] measuring the starting checkpoint on the test objects")
        report["zero_shot"] = _measure(Path(cfg.ckpt), plan, cfg, plan.out / "zero_shot")
        report["setup_seconds"] += report["zero_shot"]["seconds"]
        save()
    t = time.perf_counter()
    replay = _replay(cfg, plan, progress)
    report["setup_seconds"] = round(report["setup_seconds"] + time.perf_counter() - t, 1)
    report["replay"] = {h: str(f) for h, f in replay.items()}
    report["rounds"] = [
        json.loads(p.read_text()) for p in sorted((plan.out / "rounds").glob("r*/round.json"))
    ]
    save()
    budget = cfg.minutes * 60
    while len(report["rounds"]) < cfg.rounds:
        used = report["setup_seconds"] + sum(x["seconds"] for x in report["rounds"])
        last = report["rounds"][-1]["seconds"] if report["rounds"] else 0.0
        if report["rounds"] and used + last > budget:
            progress(
                f"[stop] {used / 60:.1f} of {cfg.minutes:g} minutes used; another round would pass the budget"
            )
            report["stopped"] = "minutes"
            break
        r = len(report["rounds"])
        ckpt = plan.out / "model.ckpt" if r else Path(cfg.ckpt)
        rec = _round(cfg, plan, r, ckpt, replay, progress)
        report["rounds"].append(rec)
        progress(
            f"[round {r}] raw {cfg.protocol} success {rec['success_rate']:.1%}, penetration "
            f"{rec['penetration_mm_mean']:.1f} mm; accepted {rec['accepted']} of {rec['candidates']}; "
            f"{rec['seconds'] / 60:.1f} min"
        )
        save()
    else:
        report["stopped"] = "rounds"
    report["minutes"] = round((report["setup_seconds"] + sum(x["seconds"] for x in report["rounds"])) / 60, 2)
    _pictures(plan, report)
    save()
    return report


def _pictures(plan: _Plan, report: dict) -> None:
    """The best and the worst test grasps of the last measurement (three views each)."""
    from intermash_core import create, load_grasps
    from intermash_core.interfaces import resolve_object_set

    from .render import render_evaluated

    if not report.get("rounds"):
        return
    folder = plan.out / "rounds" / f"r{report['rounds'][-1]['round']:02d}" / "measure"
    if not (folder / "test.grasps.safetensors").is_file():  # a round that reused the previous model
        return
    g = load_grasps(folder / "test.grasps.safetensors")
    evals = sorted(folder.glob("test.eval_*"))
    if not evals:
        return
    rows = _results(evals[0])
    hand = create("hands", plan.hand, {"dtype": "float64"})
    objects = resolve_object_set(None, g.meta)

    def moved(i):
        d = rows[i].get("displacement_m") or []
        return sum(d) if d else 1e9

    ok = sorted((i for i in rows if rows[i]["success"]), key=moved)
    bad = sorted((i for i in rows if not rows[i]["success"]), key=lambda i: -rows[i]["penetration_mm"])
    pics = {}
    for kind, idx in (("best", ok[:3]), ("worst", bad[:3])):
        if not idx:
            continue
        path = plan.out / "pictures" / f"{kind}.png"
        render_evaluated(hand, g, rows, idx, objects, path)
        pics[kind] = str(path.relative_to(plan.out))
    report["pictures"] = pics


def _report_md(cfg: AdaptConfig, plan: _Plan, report: dict) -> None:
    lines = [
        f"# intermash adapt {plan.hand}",
        "",
        f"From `{cfg.ckpt}`; raw generator (sample + IK, no refinement) on {len(plan.test_ids)} test objects x "
        f"{cfg.test_samples} samples under `{cfg.protocol}`; candidates: {cfg.candidates} per train object "
        f"({len(plan.train_ids)} objects), refined {cfg.refine_iterations} steps, filtered under `{cfg.protocol}`.",
        "",
        "| round | raw success | penetration (mm) | accepted / candidates | accepted per minute | minutes |",
        "|---|---|---|---|---|---|",
    ]
    if cfg.robust_copies:
        lines[2] += (
            f" Robust filter: {cfg.robust_copies} perturbed copies of each passing candidate must pass too "
            "(`(P passed)`: the candidates that passed before it)."
        )

    def robust(x) -> str:
        return f" ({x['passed']} passed)" if cfg.robust_copies and "passed" in x else ""

    z = report.get("zero_shot")
    if z:
        lines.append(
            f"| zero-shot start | {z['success_rate']:.1%} | {z['penetration_mm_mean']:.1f} | - | - | "
            f"{z['seconds'] / 60:.1f} |"
        )
    for x in report.get("rounds", []):
        m = x["seconds"] / 60
        lines.append(
            f"| {x['round']} | {x['success_rate']:.1%} | {x['penetration_mm_mean']:.1f} | {x['accepted']} / "
            f"{x['candidates']}{robust(x)} | {x['accepted'] / m if m else 0:.1f} | {m:.1f} |"
        )
    if report.get("minutes") is not None:
        lines += ["", f"Total: {report['minutes']:.1f} minutes (stopped by {report.get('stopped', '-')})."]
    for kind, p in report.get("pictures", {}).items():
        lines += ["", f"**{kind} test grasps**", "", f"![{kind}]({p})"]
    atomic_write_text(plan.out / "report.md", "\n".join(lines) + "\n")
