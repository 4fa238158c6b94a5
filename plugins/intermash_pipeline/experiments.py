"""``intermash experiment NAME --preset tiny|cpu|paper``: the paper's experiment designs as commands.

Every experiment is a list of *arms* (a training run and the hands it is evaluated on). An arm trains the DiT
(``intermash train``) on token folders encoded from the shipped dataset (``intermash encode``), then for each
evaluation hand samples grasps on the object set's test objects, solves IK and simulates them under ``dro``
(``intermash sample --eval dro``). Everything is composed from the public commands, resumes (finished steps are
skipped: each writes its outputs atomically) and writes ``OUT/table.md``, ``OUT/table.json`` and the configs it
ran (``OUT/arms/<arm>/train/config.yaml``).

Presets: ``tiny`` runs in CI time (a few grasps, a handful of steps, two test objects); ``cpu`` is sized to about
an hour on 2 cores per experiment; ``paper`` is the paper's scale for GPUs.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path

import numpy as np

from intermash_core.cli import run_command
from intermash_core.errors import UnknownComponentError, UsageError
from intermash_core.files import atomic_write_json, atomic_write_text, replace_folder

__all__ = [
    "Preset",
    "Arm",
    "PRESETS",
    "EXPERIMENTS",
    "IDENTITY_FILE",
    "run_experiment",
    "experiment_identity",
    "check_experiment_folder",
    "PAPER",
    "CLAIMS",
    "CONTROLS",
    "Claim",
]


@dataclasses.dataclass(frozen=True)
class Preset:
    """Sizes of an experiment run."""

    model: str  # DiT preset
    steps: int  # training steps per arm (before the per-experiment factor)
    batch_size: int
    grasps_per_hand: int  # token data per hand (0: every accepted grasp of the dataset)
    samples: int  # samples per test object and hand
    test_objects: int  # test objects (0: the whole test split)
    sample_steps: int  # DDIM steps
    eval_workers: int
    vae_steps: int


PRESETS = {
    "tiny": Preset("tiny", 20, 8, 24, 2, 2, 4, 0, 30),
    # cpu: 400 grasps per hand (an encode is ~5 min, not 15) and 32 samples per test object (352 grasps per hand,
    # ~4.5 min of dro): the designs run on 2026-12-17 (human-prior, zero-shot) used every grasp and 64 samples
    # (their table.json records the sizes) and took 85 and 114 minutes
    "cpu": Preset("cpu", 1500, 64, 400, 32, 0, 25, 2, 1500),
    "paper": Preset("base", 200_000, 256, 0, 64, 0, 50, 8, 20_000),  # the `base` train preset (DiT-S width)
}


@dataclasses.dataclass(frozen=True)
class Arm:
    """One trained model of an experiment and what it is evaluated on."""

    name: str
    hands: tuple[str, ...]  # training hands (token folders)
    eval_hands: tuple[str, ...]
    ratios: tuple[float, ...] = ()
    representation: str = "intermash"
    train: tuple[tuple[str, str], ...] = ()  # extra `intermash train` overrides (key, value)
    guidance: bool = False  # physics-guided sampling at evaluation
    init_from: str = ""  # another arm whose checkpoint this one fine-tunes
    steps_factor: float = 1.0


ROBOTS = ("allegro", "barrett", "shadow")
EXPERIMENTS: dict[str, tuple[str, list[Arm], float]] = {
    "single-hand": (
        "per hand, one model trained on that hand alone (paper Table 1 layout)",
        [Arm(h, (h,), (h,)) for h in ("allegro", "barrett", "shadow", "human")],
        0.2,  # four arms: 300 steps each at the cpu preset (10 minutes)
    ),
    "cross-embodiment": (
        "Shadow alone vs Shadow + Barrett (+ Allegro) joint training, evaluated on Shadow (and Barrett)",
        [
            Arm("shadow", ("shadow",), ("shadow",)),
            Arm("shadow+barrett", ("shadow", "barrett"), ("shadow", "barrett"), steps_factor=2.0),
            Arm(
                "shadow+barrett+allegro",
                ("shadow", "barrett", "allegro"),
                ("shadow", "barrett"),
                steps_factor=3.0,
            ),
            # equal compute: Shadow alone for the joint arms' steps, so that "more steps" and "more hands"
            # can be told apart (CONTROLS); last, so a folder made before they existed resumes and adds them
            Arm("shadow, 2x steps", ("shadow",), ("shadow",), steps_factor=2.0),
            Arm("shadow, 3x steps", ("shadow",), ("shadow",), steps_factor=3.0),
        ],  # fmt: skip
        # equal exposure: a joint arm mixes its hands 1:1, so it trains 2x / 3x the steps to see as many Shadow
        # grasps as Shadow alone (300, 600 and 900 steps at the cpu preset)
        0.2,
    ),
    "human-prior": (
        "robot only vs robot + human data 1:1 fine-tuning (from the robot model), evaluated on the robot; the "
        "control fine-tunes the robot model for the same steps on robot data alone",
        [
            Arm("shadow", ("shadow",), ("shadow",)),
            Arm(
                "shadow+human 1:1 fine-tune",
                ("shadow", "human"),
                ("shadow",),
                (1.0, 1.0),
                init_from="shadow",
                steps_factor=1.0,  # equal exposure: at 1:1 it sees as many Shadow grasps as the control's 0.5
            ),
            Arm("shadow fine-tune (control)", ("shadow",), ("shadow",), init_from="shadow", steps_factor=0.5),
            # equal compute: the robot-only fine-tune as long as the 1:1 arm (CONTROLS); last, so a folder made
            # before it existed resumes and adds it
            Arm("shadow fine-tune, 2x steps", ("shadow",), ("shadow",), init_from="shadow", steps_factor=1.0),
        ],  # fmt: skip
        # 300 steps, then fine-tunes of that model: 300 steps at 1:1, the 150-step control (equal exposure) and
        # the 300-step control (equal compute) at the cpu preset
        0.2,
    ),
    "representation": (
        "InterMASH vs BPS vs VAE tokens at 128 anchors, same model and budget (no physics, no NEA)",
        [
            Arm(f"{r}", ROBOTS, ROBOTS, representation=r, train=(("model.nea", "false"),))
            for r in ("intermash", "bps", "vae")
        ],
        0.2,  # three arms of 300 steps at the cpu preset (each evaluated on three hands; BPS/VAE encodes too)
    ),
    "components": (
        "physics-guided training, physics-guided sampling, NEA switched on one at a time",
        [
            Arm("none", ("barrett", "shadow"), ("barrett", "shadow"), train=(("model.nea", "false"),)),
            Arm(
                "+phys-train",
                ("barrett", "shadow"),
                ("barrett", "shadow"),
                train=(("model.nea", "false"), ("physics_train", "true")),
            ),
            Arm(
                "+phys-sample",
                ("barrett", "shadow"),
                ("barrett", "shadow"),
                train=(("model.nea", "false"),),
                guidance=True,
                init_from="none",
                steps_factor=0.0,
            ),
            Arm("+NEA", ("barrett", "shadow"), ("barrett", "shadow"), train=(("model.nea", "true"),)),
        ],  # fmt: skip
        0.2,  # three trained arms of 300 steps at the cpu preset
    ),
    "zero-shot": (
        "train without hand X, sample X from its template tokens alone (X: a mirrored hand, a hand with a "
        "finger removed, a real hand that is not built in)",
        [Arm("robots", ROBOTS, ("allegro_left", "allegro_3f", "asset_shadow_sr"))],
        0.2,  # one model of 300 steps at the cpu preset, evaluated on three hands
    ),
}

#: the paper's figures of each design (method notes section 5), for the results page
PAPER = {
    "single-hand": "Shadow (DexGraspNet): InterMASH Suc.6 53.5 / Suc.1 91.9 / Pen 16.2 mm / Div 0.14",
    "cross-embodiment": "Shadow alone 57.62 %; Shadow+Barrett: Barrett 90.30 %, Shadow 64.15 %",
    "human-prior": "Suc.6 25.8 -> 29.0, Suc.1 64.2 -> 65.9, Pen 14.9 -> 18.6 mm, Div 0.450 -> 0.500",
    "representation": "success Barrett / Allegro / Shadow: BPS 4.5/3.9/5.4, VAE 24.8/11.1/10.4, InterMASH 52.7/15.9/20.0",
    "components": "Barrett / Shadow: none 80.17/51.06, +phys-train 86.10/59.50, +phys-sample 85.20/61.20, +NEA 90.30/64.15",
    "zero-shot": "not in the paper; D(R,O) 53 % and T(R,O) 20 % reported on finger-removed hands (unverified)",
}


@dataclasses.dataclass(frozen=True)
class Claim:
    """A difference the paper reports: on ``hand``, ``arm`` against ``baseline`` (success rates)."""

    hand: str
    arm: str
    baseline: str
    difference: float | None  # the paper's difference (a fraction; None: the direction only)
    note: str = ""

    @property
    def sign(self) -> int:
        return 1 if self.difference is None or self.difference > 0 else -1


def _rep_claims() -> tuple[Claim, ...]:
    paper = {"bps": (4.5, 3.9, 5.4), "vae": (24.8, 11.1, 10.4), "intermash": (52.7, 15.9, 20.0)}
    hands = ("barrett", "allegro", "shadow")
    return tuple(
        Claim(
            h, r, "intermash", round((paper[r][i] - paper["intermash"][i]) / 100, 4), "the in-house VAE row"
        )
        for r in ("bps", "vae")
        for i, h in enumerate(hands)
    )


#: each design's claimed differences (method notes section 5), judged by :func:`differences`
CLAIMS: dict[str, tuple[Claim, ...]] = {
    "single-hand": (),  # absolute figures only (paper Table 1), compared in docs/results.md
    "cross-embodiment": (
        Claim("shadow", "shadow+barrett", "shadow", 0.0653, "Shadow 64.15 % joint vs 57.62 % alone"),
    ),
    "human-prior": (
        Claim(
            "shadow",
            "shadow+human 1:1 fine-tune",
            "shadow fine-tune (control)",
            0.032,
            "Suc.6 25.8 -> 29.0 (the paper has no fine-tune control: its baseline is the robot model)",
        ),
    ),  # fmt: skip
    "representation": _rep_claims(),
    "components": tuple(
        Claim(h, arm, "none", round(d / 100, 4), "the paper's rows are cumulative; ours switch one on")
        for arm, ds in (
            ("+phys-train", (5.93, 8.44)),
            ("+phys-sample", (5.03, 10.14)),
            ("+NEA", (10.13, 13.09)),
        )
        for h, d in zip(("barrett", "shadow"), ds)
    ),
    "zero-shot": (),
}

#: each design's equal-compute controls: (hand, arm, control) pairs reported beside the claims (an arm that
#: trains longer than the baseline, against the baseline's hands trained as long)
CONTROLS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "cross-embodiment": (
        ("shadow", "shadow+barrett", "shadow, 2x steps"),
        ("shadow", "shadow+barrett+allegro", "shadow, 3x steps"),
    ),
    "human-prior": (("shadow", "shadow+human 1:1 fine-tune", "shadow fine-tune, 2x steps"),),
}


def _data_subset(dataset, hand: str, n: int, out: Path) -> Path:
    """The hand's accepted grasps (``n`` spread round-robin over objects; 0: all) as one grasp file (all: the
    dataset's own file, already checksummed by :func:`open_dataset`)."""
    from intermash_core import save_grasps

    if not n:
        return dataset.grasp_file(hand)
    path = out / "data" / f"{hand}.grasps.safetensors"
    if path.is_file():
        return path
    g = dataset.load(hand)
    if n and n < len(g):
        g = g.select(g.spread_over_objects(n))
    save_grasps(path, g)
    return path


def _token_key(data: Path, rep: str, rep_opts: list[str]) -> str:
    """What a token folder is made from: the grasp file's bytes, the representation and its options (a weights
    file by its bytes, not its path), so that experiments can share one folder of encoded hands."""
    from intermash_core.files import sha256_bytes, sha256_file

    parts = [sha256_file(data), rep]
    for o in rep_opts:
        k, _, v = o.partition("=")
        parts.append(f"{k}={sha256_file(v)}" if k == "weights" else o)
    return sha256_bytes("\n".join(parts).encode())[:12]


def _tokens(
    dataset, hand: str, rep: str, preset: Preset, out: Path, rep_opts: list[str], tokens: Path | None = None
) -> Path:
    """The hand's token folder: ``out/tokens/REP/HAND``, or with a shared ``tokens`` folder
    ``tokens/REP/HAND-KEY`` (KEY from :func:`_token_key`), encoded once and reused by every experiment."""
    data = _data_subset(dataset, hand, preset.grasps_per_hand, out)
    if tokens is None:
        folder = out / "tokens" / rep / hand
    else:
        folder = Path(tokens) / rep / f"{hand}-{_token_key(data, rep, rep_opts)}"
    # a shared folder may have been written by another experiment: encode checks that it was made from the same
    # grasps and settings (refusing a mismatch) and says it is already done; a private one is ours
    if tokens is not None or not (folder / "index.json").is_file():
        run_command(["encode", "--representation", rep, "--data", str(data), "--out", str(folder), *rep_opts])
    return folder


def _vae_weights(dataset, preset: Preset, out: Path) -> Path:
    w = out / "vae" / "vae.safetensors"
    if not w.is_file():
        files = [str(_data_subset(dataset, h, preset.grasps_per_hand, out)) for h in ROBOTS]
        run_command(
            ["vae", "train", *files, "--out", str(w), "--steps", str(preset.vae_steps), "--max-grasps", "256"]
        )
    return w


def _extra_hands(out: Path) -> None:
    """The zero-shot hands made as data: ``allegro_3f`` (the built-in Allegro without its ring finger) and
    ``asset_shadow_sr`` (the sr_grasp Shadow URDF of ../shared/assets, not built in); ``allegro_left`` is built in."""
    import xml.etree.ElementTree as ET

    from intermash_core import create
    from intermash_core.registry import get_registry

    names = get_registry().names("hands")
    hands_dir = out / "hands"
    if "allegro_3f" not in names:
        src = Path(create("hands", "allegro").require("manifest", "the zero-shot experiment").model_path)
        tree = ET.parse(src)
        root = tree.getroot()
        ring_links = {"link_8.0", "link_9.0", "link_10.0", "link_11.0", "link_11.0_tip"}
        for el in list(root):
            if el.tag == "link" and el.get("name") in ring_links:
                root.remove(el)
            elif (
                el.tag == "joint"
                and el.find("child") is not None
                and el.find("child").get("link") in ring_links
            ):
                root.remove(el)
        for mesh in root.iter("mesh"):  # meshes stay in the built-in folder
            fn = mesh.get("filename")
            if fn and not fn.startswith(("/", "package://")):
                mesh.set("filename", str((src.parent / fn).resolve()))
        (hands_dir / "src").mkdir(parents=True, exist_ok=True)
        urdf = hands_dir / "src" / "allegro_3f.urdf"
        tree.write(urdf)
        run_command(["hand", "add", str(urdf), "--name", "allegro_3f", "--force"])
    if "asset_shadow_sr" not in names:
        from intermash_core.locations import location

        assets = location("assets", "the zero-shot experiment (its real Shadow hand)")
        urdf = assets / "hands" / "shadowhand_sr_grasp" / "urdf" / "shadowhand_relpath.urdf"
        if not urdf.is_file():
            raise UsageError(
                f"zero-shot: the asset hand {urdf} is not there; INTERMASH_SHARED_ASSETS names the reference "
                "assets folder"
            )
        run_command(["hand", "add", str(urdf), "--name", "asset_shadow_sr", "--force"])
    from intermash_core.plugins import reset_plugin_manager

    reset_plugin_manager()


def _arm_dir(out: Path, arm: Arm, seed: int) -> Path:
    """An arm's folder for one seed: ``OUT/arms/<arm>`` for seed 0 (the layout of one-seed runs), and
    ``OUT/arms/<arm>/seed<k>`` for seed k."""
    d = out / "arms" / _slug(arm.name)
    return d if seed == 0 else d / f"seed{seed}"


def _arm_steps(preset: Preset, factor: float, arm: Arm) -> int:
    return max(1, int(round(preset.steps * factor * arm.steps_factor))) if arm.steps_factor > 0 else 0


def _train(
    arm: Arm, preset: Preset, steps: int, folders: list[Path], out: Path, init: Path | None, seed: int = 0,
    reuse: tuple[Path, ...] = (),
) -> Path:  # fmt: skip
    """Train (or resume) one arm for one seed; with ``reuse``, copy a finished run of another experiment folder
    whose result identity is this run's instead (:func:`_reusable_run`; ``done.json`` records ``reused_from``)."""
    run = _arm_dir(out, arm, seed) / "train"
    ck = run / "model.ckpt"
    if ck.is_file() and (run / "done.json").is_file():
        return ck
    argv = _train_argv(arm, preset, steps, folders, run, init, seed)
    src = _reusable_run(argv, steps, reuse) if reuse else None
    if src is not None:
        run.mkdir(parents=True, exist_ok=True)
        # model.ckpt last, done.json after it: a copy cut short is made again
        for name in ("config.yaml", "run.json", "best.json", "model_best.ckpt", "model.ckpt"):
            if (src / name).is_file():
                shutil.copy2(src / name, run / name)
        done = json.loads((src / "done.json").read_text())
        atomic_write_json(run / "done.json", {**done, "steps": steps, "reused_from": str(src)})
        return ck
    t = time.perf_counter()
    printed = run_command(argv)
    res = json.loads(printed[printed.index("{") :])
    atomic_write_json(
        run / "done.json", {"seconds": time.perf_counter() - t, "steps": steps, "steps_reached": res["steps"]}
    )
    return ck


def _train_argv(
    arm: Arm, preset: Preset, steps: int, folders: list[Path], run: Path, init: Path | None, seed: int
) -> list[str]:
    """The ``intermash train`` command line of one arm and seed, written to ``run``."""
    ov = [
        f"data=[{','.join(str(f) for f in folders)}]",
        f"out={run}",
        f"max_steps={steps}",
        f"batch_size={preset.batch_size}",
        f"checkpoint_every={max(1, steps // 4)}",
        f"val_every={max(1, steps // 4)}",
        f"sampling.steps={preset.sample_steps}",
        "progress=false",
    ]
    if seed:
        ov.append(f"seed={seed}")  # seed 0 is train's default: one-seed folders keep their identity
    if arm.ratios:
        ov.append(f"ratios=[{','.join(str(r) for r in arm.ratios)}]")
    if init is not None:
        ov.append(f"init_from={init}")
    ov += [f"{k}={v}" for k, v in arm.train]
    return ["train", preset.model, *ov]


def _reusable_run(argv: list[str], steps: int, reuse: tuple[Path, ...]) -> Path | None:
    """A finished arm training in the experiment folders ``reuse`` that is the run ``argv`` would make: the same
    result identity (``intermash train --identity``: every setting that can change the weights, the data and the
    ``init_from`` checkpoint by content), trained uninterrupted to its last step. ``None`` when there is none.

    Training is deterministic on one machine, so such a run's weights are the ones training would produce. A run
    that was ever resumed (``logs/metrics.part*.csv``) is not taken: before 2026-12-21 a resumed run did not end
    where the uninterrupted one does (docs/generator.md)."""
    from intermash_core.errors import IntermashError

    mine = json.loads(run_command([*argv, "--identity"]))["identity"]
    for d in reuse:
        for cfg in sorted(Path(d).glob("arms/**/train/config.yaml")):
            src = cfg.parent
            if not ((src / "done.json").is_file() and (src / "model.ckpt").is_file()):
                continue
            done = json.loads((src / "done.json").read_text())
            if done.get("reused_from") or done.get("steps_reached", steps) != steps:
                continue  # a copy (take its source) or a run stopped before its last step
            if any((src / "logs").glob("metrics.part*.csv")):
                continue
            try:
                theirs = json.loads(run_command(["train", str(cfg), "--identity"]))["identity"]
            except IntermashError:
                continue  # its data or init_from checkpoint is gone, or its config no longer loads
            if theirs == mine:
                return src
    return None


def _evaluate(
    arm: Arm, hand: str, ck: Path, preset: Preset, out: Path, test_ids_arg: list[str], ik: dict, seed: int = 0,
    sources: tuple[Path, ...] = (),
) -> dict:  # fmt: skip
    """``intermash sample ... --eval dro`` of the arm's checkpoint on ``hand`` (resumes; returns its report)."""
    return _sample_and_evaluate(
        _arm_dir(out, arm, seed) / "eval", hand, ck, preset, test_ids_arg, ik, seed, arm.guidance,
        sources=sources,
    )  # fmt: skip


def _evaluation_files(res_dir: Path, hand: str) -> list[Path]:
    """An evaluation's files in ``res_dir``: the samples, their ``dro`` results and (single-hand) ``dga`` ones."""
    return [res_dir / f"{hand}.grasps.safetensors", res_dir / f"{hand}.eval_dro", res_dir / f"{hand}.dga"]


def _seed_evaluation(src: Path, res_dir: Path, hand: str) -> bool:
    """Copy another folder's finished evaluation of ``hand`` (samples and simulation results) into ``res_dir``;
    ``intermash sample`` then accepts it only for the same request and the same samples (below)."""
    if not ((src / f"{hand}.json").is_file() and (src / f"{hand}.eval_dro" / "summary.json").is_file()):
        return False
    res_dir.mkdir(parents=True, exist_ok=True)
    for a, b in zip(_evaluation_files(src, hand), _evaluation_files(res_dir, hand)):
        if not a.exists():
            continue
        # copied beside its place, then moved over whatever is there (a copy cut short, or this folder's own
        # unfinished evaluation), so a kill mid-copy leaves no half-copied file to be taken for a whole one
        tmp = b.with_name(f".{b.name}.copying")
        shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink(missing_ok=True)
        if a.is_dir():
            shutil.copytree(a, tmp)
            replace_folder(b, tmp)
        else:
            shutil.copy2(a, tmp)
            tmp.replace(b)
    return True


def _sample_and_evaluate(
    res_dir: Path, hand: str, ck: Path, preset: Preset, test_ids_arg: list[str], ik: dict, seed: int,
    guidance: bool, sampling: tuple[str, ...] = (), sources: tuple[Path, ...] = (),
) -> dict:  # fmt: skip
    """Sample ``hand`` from ``ck`` into ``res_dir/HAND.grasps.safetensors`` and simulate them under ``dro``;
    the report is ``res_dir/HAND.json`` (a finished one is reused when its IK options are the requested).

    ``sources``: folders of other experiments' evaluations of the same checkpoint bytes. The first with a
    finished evaluation of ``hand`` is copied in before sampling: ``intermash sample`` keeps its simulation
    results only when its grasps were sampled with this very request (checkpoint hash, hand, objects, counts,
    seed, sampling and IK options) and the samples drawn now are the same to the bit; else the copy is removed
    and the hand is simulated afresh. The report then records ``reused_from``."""
    grasps = res_dir / f"{hand}.grasps.safetensors"
    report = res_dir / f"{hand}.json"
    if report.is_file():
        res = json.loads(report.read_text())
        if "ik_requested" in res and res["ik_requested"] != ik:
            raise UsageError(
                f"{report}: these samples were solved with --ik {res['ik_requested']} (effective {res.get('ik')}), "
                f"not the requested {ik}; use another --out folder (or the same --ik as before)"
            )
        return res
    argv = [
        "sample", "--ckpt", str(ck), "--hand", hand, "--num", str(preset.samples), "--out", str(grasps),
        "--eval", "dro", "--workers", str(preset.eval_workers), "--guidance", "on" if guidance else "off",
        "--steps", str(preset.sample_steps), "--seed", str(seed), *test_ids_arg,
        *(f"--sampling={s}" for s in sampling), *(f"--ik={k}={v}" for k, v in ik.items()),
    ]  # fmt: skip
    t = time.perf_counter()
    printed, reused = None, None
    for src in sources:
        if not _seed_evaluation(src, res_dir, hand):
            continue
        try:
            printed, reused = run_command(argv), src
            break
        except UsageError:  # other settings or other samples: not this evaluation
            for f in _evaluation_files(res_dir, hand):
                shutil.rmtree(f) if f.is_dir() else f.unlink(missing_ok=True)
    if printed is None:
        printed = run_command(argv)
    res = json.loads(printed[printed.index("{") :])
    res["wall_s"] = time.perf_counter() - t
    res["ik_requested"] = ik  # what --ik asked for (merged by `intermash sample` over its defaults)
    if reused is not None:
        res["reused_from"] = str(reused)
    atomic_write_json(report, res)
    return res


def _floor_dir(out: Path, folder: Path, rep: str, seed: int) -> Path:
    """Where the bank floor of one token folder and seed lives: ``OUT/floors/REP/<folder name>/seed<k>``."""
    return out / "floors" / rep / folder.name / f"seed{seed}"


def _evaluate_floor(
    arm: Arm, hand: str, folder: Path, ck: Path, preset: Preset, out: Path, test_ids_arg: list[str], ik: dict,
    seed: int, reuse: tuple[Path, ...] = (),
) -> dict:  # fmt: skip
    """The bank floor of ``hand`` at ``seed``: the training grasps retrieval-seeded sampling starts from, not
    denoised (``intermash sample --sampling init=bank``), solved by the same IK and simulated under ``dro`` on the
    same test objects. It depends on the hand's training grasps (``folder``) and the seed, not on the weights,
    so arms trained on the same folder share one (computed with the first such arm's checkpoint)."""
    return _sample_and_evaluate(
        _floor_dir(out, folder, arm.representation, seed), hand, ck, preset, test_ids_arg, ik, seed, False,
        ("init=bank",), tuple(_floor_dir(Path(d), folder, arm.representation, seed) for d in reuse),
    )  # fmt: skip


#: the file of an experiment folder that records its run identity (:func:`experiment_identity`)
IDENTITY_FILE = "experiment.json"


def experiment_identity(name: str, preset_name: str, dataset, ik: dict) -> dict:
    """Everything that changes an experiment folder's results: the design (its name, arms and step factor), the
    preset (name and sizes), the sampling IK options and the data (the dataset's name, version and a hash of its
    files' checksums). ``OUT/experiment.json`` holds it; :func:`check_experiment_folder` compares it."""
    from intermash_core.files import sha256_bytes

    what, arms, factor = EXPERIMENTS[name]
    files = dataset.manifest.get("files", {})
    ident = {
        "experiment": name,
        "arms": [dataclasses.asdict(a) for a in arms],
        "steps_factor": factor,
        "preset": preset_name,
        "preset_sizes": dataclasses.asdict(PRESETS[preset_name]),
        "ik": dict(ik),
        "dataset": {
            "name": dataset.manifest.get("name"),
            "version": dataset.manifest.get("version"),
            "files_sha256": sha256_bytes(json.dumps(files, sort_keys=True).encode())[:16],
        },
    }
    return json.loads(json.dumps(ident))  # as experiment.json reads back (tuples become lists)


def check_experiment_folder(out: Path, ident: dict) -> bool:
    """Refuse an experiment folder that holds another run (reads only).

    The folder's ``experiment.json`` must equal ``ident``, except that the design may have gained arms after the
    folder's (its arms a prefix of ``ident``'s: the run resumes, keeps the finished arms and adds the new ones).
    A folder written before identities were recorded is compared by its ``table.json`` (design and preset); one
    with results but neither file cannot be attributed and is refused too.

    Returns
    -------
    bool
        True when the folder's identity is to be rewritten as ``ident`` (the design gained arms).

    Raises
    ------
    UsageError
        The folder holds another experiment run; the message names the keys that differ and the fix.
    """
    out = Path(out)
    fix = f"use another --out folder for this run, or rerun with the folder's own settings (or delete {out})"
    path = out / IDENTITY_FILE
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"{path}: not readable JSON ({exc}); {fix}") from None
        where = path
    elif (out / "table.json").is_file():  # written before experiment.json existed
        try:
            table = json.loads((out / "table.json").read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"{out / 'table.json'}: not readable JSON ({exc}); {fix}") from None
        old = {k: table.get(k) for k in ("experiment", "preset", "preset_sizes")}
        ident = {k: ident[k] for k in old}
        where = out / "table.json"
    elif (out / "arms").is_dir():
        raise UsageError(
            f"{out} holds experiment results (arms/) but no {IDENTITY_FILE}: they cannot be attributed to this "
            f"run; {fix}"
        )
    else:
        return False
    diff = [k for k in sorted(set(old) | set(ident)) if old.get(k) != ident.get(k)]
    grown = (
        diff == ["arms"]
        and isinstance(old.get("arms"), list)
        and len(old["arms"]) < len(ident["arms"])
        and ident["arms"][: len(old["arms"])] == old["arms"]
    )
    if diff and not grown:

        def show(k):
            a, b = old.get(k), ident.get(k)
            if isinstance(a, (dict, list)) or isinstance(b, (dict, list)):
                return k
            return f"{k} (folder: {a!r}, this run: {b!r})"

        raise UsageError(
            f"experiment: {out} holds another run ({where}): {', '.join(show(k) for k in diff)} differ; {fix}"
        )
    return grown


#: designs whose table also reports the DexGrasp-Anything push test (``dga``: Suc.6 / Suc.1 on the same samples),
#: the figure the paper's single-hand table quotes, beside ``dro``'s
DGA_COLUMNS = ("single-hand",)


def _evaluate_dga(arm: Arm, hand: str, preset: Preset, out: Path, seed: int = 0) -> dict:
    """``intermash eval --protocol dga`` on the arm's samples of ``hand`` (resumes; returns its summary)."""
    res_dir = _arm_dir(out, arm, seed) / "eval"
    folder = res_dir / f"{hand}.dga"
    if not (folder / "summary.json").is_file():
        run_command(
            ["eval", str(res_dir / f"{hand}.grasps.safetensors"), "--protocol", "dga",
             "--workers", str(preset.eval_workers), "--out", str(folder)]
        )  # fmt: skip
    return json.loads((folder / "summary.json").read_text())


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def run_experiment(
    name: str,
    preset_name: str,
    out: Path,
    progress=None,
    tokens: Path | None = None,
    ik: dict | None = None,
    seeds: int = 1,
    floor: bool = False,
    reuse: tuple[Path, ...] | list[Path] = (),
    first_seed: int = 0,
) -> list[dict]:
    """Run (or resume) an experiment; returns its table rows (also ``out/table.json`` and ``out/table.md``).

    ``seeds``: each arm is trained and sampled with seeds 0..seeds-1 (seed 0 in ``arms/<arm>``, seed k in
    ``arms/<arm>/seed<k>``); finished seeds are kept, so a rerun with more seeds adds only the new ones, and the
    table gives per arm the mean, the per-seed values, a 95 % interval and each arm's difference from the baseline.
    ``first_seed``: run only seeds first_seed..seeds-1 (their folders as in a full run), so the seeds of one design
    can run in several processes or on several machines at once; a run of all seeds with ``reuse`` naming those
    folders then copies their finished seeds and writes the whole table.

    ``tokens``: a token folder shared between experiments (each hand and representation encoded once, keyed by
    what it is made from); default ``out/tokens``. ``ik``: patch-IK options for sampling, passed to
    ``intermash sample --ik`` (merged there over its defaults; ``{"penetration": 0}``: the plain fit, as the
    designs run before 2026-12-18 used). ``floor``: each row also gets ``floor_success``, the bank floor of its
    hand and seed (:func:`_evaluate_floor`: the training grasps retrieval-seeded sampling starts from, not
    denoised; for an arm that samples from noise, the memoriser it must beat), or None for a zero-shot hand.
    ``reuse``: other experiment folders whose finished arms, evaluations and floors are copied where they are this
    run's own (the same result identity of the training, the same checkpoint bytes and sampling request of an
    evaluation; :func:`_reusable_run`, :func:`_sample_and_evaluate`); designs share arms (single-hand's Shadow
    arm is cross-embodiment's). ``progress(message)`` hears a line per arm and step (``intermash experiment``
    prints them); default: silent.
    """
    from intermash_core.dataset import default_dataset, open_dataset

    if progress is None:  # library code does not print; the CLI passes a callback that does
        progress = lambda message: None  # noqa: E731

    if name not in EXPERIMENTS:
        raise UnknownComponentError("experiment", name, list(EXPERIMENTS))
    if preset_name not in PRESETS:
        raise UnknownComponentError("experiment preset", preset_name, list(PRESETS))
    preset = PRESETS[preset_name]
    if int(seeds) < 1:
        raise UsageError(f"experiment: --seeds must be >= 1, got {seeds}")
    seeds = int(seeds)
    if not 0 <= int(first_seed) < seeds:
        raise UsageError(
            f"experiment: --first-seed must be in 0..{seeds - 1} (below --seeds {seeds}), got {first_seed}"
        )
    first_seed = int(first_seed)
    what, arms, factor = EXPERIMENTS[name]
    from intermash_core.files import check_output_folder

    out = check_output_folder(Path(out), "--out")  # a file or an unwritable place: before any work
    reuse = tuple(Path(d) for d in reuse)
    for d in reuse:
        if not (d / IDENTITY_FILE).is_file():
            raise UsageError(
                f"--reuse {d}: not an experiment folder (it has no {IDENTITY_FILE}); name a folder that "
                "`intermash experiment` wrote"
            )
        if d.resolve() == out.resolve():
            raise UsageError(f"--reuse {d} is the --out folder itself; name another experiment's folder")
    if tokens is not None:
        tokens = check_output_folder(Path(tokens), "--tokens")
    if ik:  # the IK options' names, types and ranges, before any arm trains (`intermash sample` uses them)
        from intermash_core import create
        from intermash_core.config import component_config
        from intermash_core.registry import get_registry

        options = component_config(
            get_registry().get("ik_solvers", "patch"), dict(ik), where=lambda k: "--ik"
        )
        create("ik_solvers", "patch", options)  # the solver's range checks
    dataset = open_dataset(default_dataset())
    ident = experiment_identity(name, preset_name, dataset, dict(ik or {}))
    grown = check_experiment_folder(out, ident)  # before anything is written: another run's folder is refused
    out.mkdir(parents=True, exist_ok=True)
    if grown or not (out / IDENTITY_FILE).is_file():
        atomic_write_json(out / IDENTITY_FILE, ident)
    if name == "zero-shot":
        _extra_hands(out)
    test_ids_arg = []
    if preset.test_objects:
        test_ids_arg = ["--max-objects", str(preset.test_objects)]
    rows, ckpts = [], {}
    for seed in range(first_seed, seeds):
        for arm in arms:
            rows += _run_arm(
                name,
                arm,
                seed,
                preset,
                factor,
                dataset,
                out,
                tokens,
                ckpts,
                test_ids_arg,
                ik,
                progress,
                floor,
                reuse,
            )
    doc = experiment_table(name, preset_name, rows, seeds, first_seed)
    atomic_write_json(out / "table.json", doc)
    atomic_write_text(out / "table.md", table_markdown(doc))
    return rows


def _run_arm(
    name, arm, seed, preset, factor, dataset, out, tokens, ckpts, test_ids_arg, ik, progress, floor=False,
    reuse: tuple[Path, ...] = (),
) -> list[dict]:  # fmt: skip
    """Train (or resume) one arm for one seed and evaluate it on its hands; returns its table rows. ``ckpts``
    maps ``(arm name, seed)`` to the checkpoints made so far (a fine-tuning arm starts from its seed's)."""
    rep_opts = []
    if arm.representation == "vae":
        rep_opts = [f"weights={_vae_weights(dataset, preset, out)}"]
    folders = [_tokens(dataset, h, arm.representation, preset, out, rep_opts, tokens) for h in arm.hands]
    steps = _arm_steps(preset, factor, arm)
    init = ckpts.get((arm.init_from, seed))
    tag = f"[{name}] arm {arm.name}" + (f" seed {seed}" if seed else "")
    progress(f"{tag}: {steps} steps on {', '.join(arm.hands)}")
    ck = _train(arm, preset, steps, folders, out, init, seed, reuse) if steps else init
    ckpts[(arm.name, seed)] = ck
    src = json.loads((ck.parent / "done.json").read_text()).get("reused_from") if steps else None
    if src:
        progress(f"{tag}: reused {src}")
    sources = (Path(src).parent / "eval",) if src else ()  # the source arm's evaluations of the same bytes
    rows = []
    for h in arm.eval_hands:
        progress(f"{tag}: evaluating {h}")
        r = _evaluate(arm, h, ck, preset, out, test_ids_arg, dict(ik or {}), seed, sources)
        rows.append(arm_row(arm.name, h, seed, r, steps))
        if name in DGA_COLUMNS:
            d = _evaluate_dga(arm, h, preset, out, seed)
            rows[-1].update({"dga_suc6": d["suc6"], "dga_suc1": d["suc1"]})
        if floor:
            rows[-1]["floor_success"] = None  # a zero-shot hand: no training grasps of it in the bank
            if not r["zero_shot"] and h in arm.hands:
                progress(f"{tag}: the bank floor of {h}")
                f = _evaluate_floor(
                    arm, h, folders[arm.hands.index(h)], ck, preset, out, test_ids_arg, dict(ik or {}), seed,
                    reuse,
                )  # fmt: skip
                if f.get("init") == "bank":
                    rows[-1]["floor_success"] = f["eval"]["success_rate"]
    return rows


def arm_row(arm: str, hand: str, seed: int, report: dict, steps: int) -> dict:
    """One row of a design's table: arm ``arm``'s seed ``seed`` on ``hand``, from its evaluation report (the JSON
    ``intermash sample --eval`` writes beside the grasp file) and its training steps."""
    e = report["eval"]
    return {
        "arm": arm,
        "hand": hand,
        "seed": seed,
        "zero_shot": report["zero_shot"],
        "grasps": report["grasps"],
        "success": e["success_rate"],
        "suc6": e["suc6"],
        "suc1": e["suc1"],
        "penetration_mm": e["penetration_mm_mean"],
        "diversity": e["diversity"],
        "seconds_per_grasp": report["seconds"]["per_grasp"],
        "train_steps": steps,
        "ik": report.get("ik"),  # None: a report written before the options were recorded
    }


def experiment_table(name: str, preset_name: str, rows: list[dict], seeds: int, first_seed: int = 0) -> dict:
    """The ``table.json`` document of design ``name`` from its rows: per-seed rows, the summary per arm and hand,
    and the differences (every arm against the first on its hand, the paper's claims, the controls)."""
    return {
        "experiment": name, "preset": preset_name, "what": EXPERIMENTS[name][0], "paper": PAPER[name],
        "preset_sizes": dataclasses.asdict(PRESETS[preset_name]), "seeds": seeds - first_seed,
        "first_seed": first_seed, "rows": rows, "summary": summarize_rows(rows),
        "differences": differences(rows, CLAIMS[name], CONTROLS.get(name, ())),
    }  # fmt: skip


def _groups(rows: list[dict]) -> dict[tuple[str, str], list[dict]]:
    g: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        g.setdefault((r["arm"], r["hand"]), []).append(r)
    return g


def summarize_rows(rows: list[dict]) -> list[dict]:
    """Per arm and hand over its seeds: the mean success, the per-seed values and a 95 % interval (a t-interval
    over the seeds with two or more; the Wilson interval of the pooled grasps with one), and the pooled counts.
    Rows with a bank floor (``floor_success``, every seed) add ``floor_mean``, ``floor_per_seed`` and
    ``vs_floor`` (mean success minus the floor's, with its 95 % Welch interval over seeds)."""
    from intermash_core.stats import mean_interval, welch_interval, wilson

    out = []
    for (arm, hand), rs in _groups(rows).items():
        vals = [float(r["success"]) for r in rs]
        k = sum(float(r["success"]) * int(r["grasps"]) for r in rs)
        n = sum(int(r["grasps"]) for r in rs)
        m, lo, hi = mean_interval(vals)
        if np.isfinite(lo):  # a rate's interval, cut to [0, 1]
            lo, hi = max(0.0, lo), min(1.0, hi)
        method = "t over seeds"
        if len(rs) < 2:
            (lo, hi), method = wilson(k, n), "Wilson, pooled grasps"
        out.append(
            {
                "arm": arm,
                "hand": hand,
                "seeds": len(rs),
                "success_mean": m,
                "ci95": [lo, hi],
                "ci_method": method,
                "per_seed": vals,
                "successes": round(k),
                "grasps": n,
                "suc6_mean": float(np.mean([r["suc6"] for r in rs])),
                "suc1_mean": float(np.mean([r["suc1"] for r in rs])),
            }
        )
        floors = [r.get("floor_success") for r in rs]
        if all(f is not None for f in floors):
            d, lo, hi = welch_interval(vals, floors)
            out[-1].update(
                {"floor_mean": float(np.mean(floors)), "floor_per_seed": floors, "vs_floor": d,
                 "vs_floor_ci95": [lo, hi]}
            )  # fmt: skip
    return out


def differences(
    rows: list[dict], claims: tuple[Claim, ...] = (), controls: tuple[tuple[str, str, str], ...] = ()
) -> list[dict]:
    """Per hand, each arm against the first arm evaluated on that hand (the design's baseline), plus every pair of
    ``claims`` (the paper's differences) and of ``controls`` (``(hand, arm, control)``: an arm against its
    equal-compute control, marked ``"control": True``): the difference of mean success with its 95 % Welch interval over seeds
    (two or more per arm), the pooled two-proportion test's p-value, and the smallest difference that test
    detects with 80 % power at these counts (``detectable``).

    A difference is decided when its interval (or, with one seed, the test at 5 %) excludes 0. Its ``verdict`` is
    ``reproduced`` / ``opposite`` (decided, in / against the claim's direction) or ``inconclusive`` for a claimed
    pair, ``higher`` / ``lower`` / ``inconclusive`` for the others. Every pair also gets the sizes at which the
    observed difference (and, for a claim, the paper's) would be detected: ``grasps_needed`` per arm for the
    pooled test, ``seeds_needed`` per arm from the seed-to-seed spread.
    """
    from intermash_core.stats import (
        detectable,
        grasps_to_detect,
        seeds_to_detect,
        two_proportion_p,
        welch_interval,
    )

    groups = _groups(rows)
    pairs: list[tuple[str, str, str]] = []
    for hand in dict.fromkeys(r["hand"] for r in rows):
        arms = [a for (a, h) in groups if h == hand]
        pairs += [(hand, arm, arms[0]) for arm in arms[1:]]
    claim_of = {(c.hand, c.arm, c.baseline): c for c in claims}
    for k in [*claim_of, *controls]:
        if k not in pairs and (k[1], k[0]) in groups and (k[2], k[0]) in groups:
            pairs.append(k)
    out = []
    for hand, arm, base in pairs:
        A, B = groups[(arm, hand)], groups[(base, hand)]
        a, b = [r["success"] for r in A], [r["success"] for r in B]
        ka, kb = sum(r["success"] * r["grasps"] for r in A), sum(r["success"] * r["grasps"] for r in B)
        na, nb = sum(r["grasps"] for r in A), sum(r["grasps"] for r in B)
        d, lo, hi = welch_interval(a, b)
        p = two_proportion_p(ka, na, kb, nb) if na and nb else float("nan")
        decided = (lo > 0 or hi < 0) if np.isfinite(lo) else (p < 0.05)
        pa, pb = ka / max(na, 1), kb / max(nb, 1)
        x = {
            "hand": hand,
            "arm": arm,
            "baseline": base,
            "difference": d,
            "ci95": [lo, hi],
            "p_two_proportion": p,
            "detectable": detectable((ka + kb) / max(na + nb, 1), max(na, 1), max(nb, 1)),
            "grasps_needed": grasps_to_detect(pa, pb),
            "seeds_needed": seeds_to_detect(a, b, d),
            "verdict": ("higher" if d > 0 else "lower") if decided else "inconclusive",
        }
        if (hand, arm, base) in controls:
            x["control"] = True
        c = claim_of.get((hand, arm, base))
        if c is not None:
            x["paper_difference"] = c.difference
            x["paper_note"] = c.note
            if decided:
                x["verdict"] = "reproduced" if (d > 0) == (c.sign > 0) else "opposite"
            if c.difference is not None:  # the paper's effect around our baseline rate
                x["grasps_needed_paper"] = grasps_to_detect(min(max(pb + c.difference, 0.0), 1.0), pb)
                x["seeds_needed_paper"] = seeds_to_detect(a, b, c.difference)
        out.append(x)
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if not np.isfinite(v) else f"{v:.3g}"
    return str(v)


def _pct(v) -> str:
    return "nan" if v is None or not np.isfinite(v) else f"{100 * v:.1f}"


def _interval(ci) -> str:
    """A 95 % interval in points, or ``- (1 seed)`` where it is undefined (a Welch interval over one seed)."""
    lo, hi = ci
    if lo is None or hi is None or not (np.isfinite(lo) and np.isfinite(hi)):
        return "- (1 seed)"
    return f"{_pct(lo)} to {_pct(hi)}"


def _md_table(caption: str, header: list[str], rows: list[list]) -> list[str]:
    """A markdown table (lines) after a blank line and its caption."""
    out = ["", caption, "", "| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    return out + ["| " + " | ".join(str(v) for v in r) + " |" for r in rows]


def table_markdown(doc: dict) -> str:
    cols = ["arm", "hand", "success", "suc6", "suc1", "penetration_mm", "diversity", "grasps", "train_steps"]
    if any("dga_suc6" in r for r in doc["rows"]):  # the dga push test beside dro (DGA_COLUMNS)
        cols[5:5] = ["dga_suc6", "dga_suc1"]
    seeds = int(doc.get("seeds", 1))
    if seeds > 1:
        cols.insert(2, "seed")
    lines = [
        f"# {doc['experiment']} ({doc['preset']} preset{f', {seeds} seeds' if seeds > 1 else ''})",
        "",
        doc["what"] + ".",
        "",
        "| " + " | ".join(cols) + " |",
        "| " + " | ".join("---" for _ in cols) + " |",
    ]
    for r in doc["rows"]:
        hand = r["hand"] + (" (zero-shot)" if r.get("zero_shot") else "")
        lines.append("| " + " | ".join(_fmt(hand if c == "hand" else r.get(c)) for c in cols) + " |")
    if doc.get("summary"):
        lines += _md_table(
            "Per arm over its seeds (success in %; 95 % interval: a t-interval over seeds, or Wilson over the "
            "pooled grasps for one seed):",
            ["arm", "hand", "seeds", "mean", "95 % interval", "per seed", "successes / grasps"],
            [
                [x["arm"], x["hand"], x["seeds"], _pct(x["success_mean"]),
                 f"{_pct(x['ci95'][0])}-{_pct(x['ci95'][1])}", ", ".join(_pct(v) for v in x["per_seed"]),
                 f"{x['successes']} / {x['grasps']}"]
                for x in doc["summary"]
            ],
        )  # fmt: skip
    floors = [x for x in doc.get("summary", []) if "floor_mean" in x]
    if floors:
        lines += _md_table(
            "Against the bank floor (the training grasps the sampler starts from, not denoised: `intermash sample "
            "--sampling init=bank`, same seeds, IK and `dro`; success in %, difference in points with its Welch "
            "interval over seeds):",
            ["arm", "hand", "mean", "bank floor", "per seed (floor)", "arm - floor", "95 % interval"],
            [
                [x["arm"], x["hand"], _pct(x["success_mean"]), _pct(x["floor_mean"]),
                 ", ".join(_pct(v) for v in x["floor_per_seed"]), _pct(x["vs_floor"]),
                 _interval(x["vs_floor_ci95"])]
                for x in floors
            ],
        )  # fmt: skip
    if doc.get("differences"):

        def size(v) -> str:
            return "-" if v is None or not np.isfinite(v) else f"{int(np.ceil(v))}"

        def paper(x) -> str:
            v = x.get("paper_difference", "-")
            return v if isinstance(v, str) else ("+" if v is None else _pct(v))

        lines += _md_table(
            "Each arm against the first arm on that hand, and each difference the paper reports (points; Welch "
            "interval over seeds, the pooled two-proportion test, the smallest difference it detects with 80 % "
            "power, and the grasps or seeds per arm at which the observed difference would be detected):",
            ["hand", "arm - baseline", "difference", "95 % interval", "p", "detectable", "paper",
             "grasps needed", "seeds needed", "verdict"],
            [
                [x["hand"], f"{x['arm']} - {x['baseline']}", _pct(x["difference"]),
                 _interval(x["ci95"]), _fmt(x["p_two_proportion"]),
                 _pct(x["detectable"]), paper(x), size(x.get("grasps_needed")), size(x.get("seeds_needed")),
                 x["verdict"]]
                for x in doc["differences"]
            ],
        )  # fmt: skip
    lines += ["", f"Paper: {doc['paper']}.", ""]
    return "\n".join(lines)
