"""Every experiment's ``tiny`` preset runs end to end (train, sample, IK, dro) and writes its table."""

from __future__ import annotations

import json

import pytest

from intermash_core.dataset import default_dataset

pytestmark = pytest.mark.skipif(
    not (default_dataset() / "manifest.json").is_file(),
    reason=f"{default_dataset()} is not built (make data)",
)


# each design trains, samples and simulates two seeds (about 3-6 minutes on 2 cores for the smallest): `slow`, so the default
# suite leaves them out (the quickstart test covers the pipeline once) and `pytest -m slow` or `make test-all`
# runs them
@pytest.mark.slow
@pytest.mark.sapien
@pytest.mark.parametrize(
    "name", ["single-hand", "cross-embodiment", "human-prior", "representation", "components", "zero-shot"]
)
def test_tiny_preset_runs_and_writes_its_table(name, tmp_path):
    """Two seeds (``--seeds 2``) of the design: every row a real evaluation of that seed's samples."""
    from intermash_dit.pipeline import DEFAULT_IK
    from intermash_pipeline.experiments import DGA_COLUMNS, EXPERIMENTS, PRESETS, _arm_dir, run_experiment

    rows = run_experiment(name, "tiny", tmp_path, progress=lambda m: None, seeds=2)
    _, arms, _ = EXPERIMENTS[name]
    assert len(rows) == 2 * sum(len(a.eval_hands) for a in arms)
    doc = json.loads((tmp_path / "table.json").read_text())
    assert doc["experiment"] == name and doc["rows"] == rows and doc["seeds"] == 2
    assert len(doc["summary"]) == sum(len(a.eval_hands) for a in arms)
    md = (tmp_path / "table.md").read_text()
    for a in arms:
        assert a.name in md
        if a.steps_factor > 0:
            for seed in (0, 1):
                assert (_arm_dir(tmp_path, a, seed) / "train" / "config.yaml").is_file()
    arm_of = {a.name: a for a in arms}
    p = PRESETS["tiny"]
    for r in rows:  # every row is a real evaluation of the samples on the test objects
        assert r["grasps"] == p.samples * p.test_objects
        ev_dir = _arm_dir(tmp_path, arm_of[r["arm"]], r["seed"]) / "eval"
        ev = json.loads((ev_dir / f"{r['hand']}.json").read_text())
        assert ev["eval"]["success_rate"] == r["success"] and ev["grasps"] == r["grasps"]
        # the options the samples were solved with, as `intermash sample` reports them
        assert r["ik"] == DEFAULT_IK
        if name in DGA_COLUMNS:  # the dga push test of the same samples, beside dro
            dga = json.loads((ev_dir / f"{r['hand']}.dga" / "summary.json").read_text())
            assert dga["protocol"] == "dga" and dga["n"] == r["grasps"]
            assert (r["dga_suc6"], r["dga_suc1"]) == (dga["suc6"], dga["suc1"])
    assert ("dga_suc6" in md) == (name in DGA_COLUMNS)
    # a rerun resumes: nothing is trained or sampled again, the same table comes back
    again = run_experiment(name, "tiny", tmp_path, progress=lambda m: None, seeds=2)
    assert again == rows


def test_a_resumed_evaluation_refuses_other_ik_options(tmp_path):
    """A finished arm evaluation is reused only for the IK options it was solved with."""
    from intermash_core.errors import UsageError
    from intermash_dit.pipeline import DEFAULT_IK
    from intermash_pipeline.experiments import EXPERIMENTS, PRESETS, _evaluate, _slug

    arm = EXPERIMENTS["single-hand"][1][0]
    report = tmp_path / "arms" / _slug(arm.name) / "eval" / f"{arm.name}.json"
    report.parent.mkdir(parents=True)
    report.write_text(json.dumps({"grasps": 4, "ik_requested": {}, "ik": dict(DEFAULT_IK)}))
    args = (arm, arm.name, tmp_path / "unused.ckpt", PRESETS["tiny"], tmp_path, [])
    assert _evaluate(*args, {})["grasps"] == 4  # the default: the same options, reused
    with pytest.raises(UsageError, match=str(report).replace(".", r"\.")):
        _evaluate(*args, {"penetration": 0})


def test_unknown_design_or_preset_lists_the_known_ones(tmp_path, capsys):
    from intermash_core.cli import main
    from intermash_core.errors import UnknownComponentError
    from intermash_pipeline.experiments import run_experiment

    with pytest.raises(SystemExit) as e:  # argparse: exit code 2 and the choices
        main(["experiment", "no-such-design", "--preset", "tiny", "--out", str(tmp_path / "a")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "no-such-design" in err and "components" in err and "single-hand" in err
    with pytest.raises(UnknownComponentError, match="huge") as e:
        run_experiment("components", "huge", tmp_path / "b")
    assert sorted(e.value.known) == ["cpu", "paper", "tiny"]
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()  # nothing written


def test_reuse_names_experiment_folders_other_than_out(tmp_path):
    """``--reuse DIR`` must be a folder an experiment wrote (its ``experiment.json``), not ``--out`` itself;
    refused before anything is written."""
    from intermash_core.errors import UsageError
    from intermash_pipeline.experiments import IDENTITY_FILE, run_experiment

    (tmp_path / "other").mkdir()
    with pytest.raises(UsageError, match=rf"--reuse {tmp_path / 'other'}: not an experiment folder"):
        run_experiment("single-hand", "tiny", tmp_path / "out", reuse=[tmp_path / "other"])
    (tmp_path / "other" / IDENTITY_FILE).write_text("{}")
    with pytest.raises(UsageError, match="is the --out folder itself"):
        run_experiment("single-hand", "tiny", tmp_path / "other", reuse=[tmp_path / "other"])
    assert not (tmp_path / "out").exists() and sorted(p.name for p in (tmp_path / "other").iterdir()) == [
        IDENTITY_FILE
    ]


def test_a_shared_token_folder_is_keyed_by_what_the_tokens_are_made_from(tmp_path):
    """Experiments share `--tokens DIR`: the same grasps and options map to the same folder, anything that changes
    the tokens (grasp bytes, representation, an option, a VAE weights file's bytes, not its path) to another."""
    from intermash_core import load_grasps, save_grasps
    from intermash_core.dataset import open_dataset
    from intermash_pipeline.experiments import PRESETS, _data_subset, _token_key

    ds = open_dataset(default_dataset())
    tiny = PRESETS["tiny"]
    a = _data_subset(ds, "allegro", tiny.grasps_per_hand, tmp_path / "exp_a")
    b = _data_subset(ds, "allegro", tiny.grasps_per_hand, tmp_path / "exp_b")
    assert a != b and _token_key(a, "intermash", []) == _token_key(b, "intermash", [])
    assert len(load_grasps(a)) == tiny.grasps_per_hand
    other = tmp_path / "fewer.grasps.safetensors"
    save_grasps(other, load_grasps(a).select(list(range(tiny.grasps_per_hand - 1))))
    keys = {
        _token_key(a, "intermash", []),
        _token_key(other, "intermash", []),
        _token_key(a, "bps", []),
        _token_key(a, "intermash", ["n_anchors=64"]),
    }
    assert len(keys) == 4
    w1, w2, w3 = (tmp_path / n for n in ("w1.safetensors", "w2.safetensors", "w3.safetensors"))
    w1.write_bytes(b"weights one")
    w2.write_bytes(b"weights one")
    w3.write_bytes(b"weights two")
    k = [_token_key(a, "vae", [f"weights={w}"]) for w in (w1, w2, w3)]
    assert k[0] == k[1] != k[2]


@pytest.mark.slow  # about 5 minutes: two seeds of a five-arm design (trained, sampled, simulated), then a third
@pytest.mark.sapien
def test_seeds_give_per_seed_rows_intervals_and_differences_and_a_rerun_keeps_finished_seeds(tmp_path):
    from intermash_core.stats import mean_interval
    from intermash_pipeline.experiments import EXPERIMENTS, _arm_dir, run_experiment

    name = "cross-embodiment"
    rows = run_experiment(name, "tiny", tmp_path, progress=lambda m: None, seeds=2)
    _, arms, _ = EXPERIMENTS[name]
    per_seed = sum(len(a.eval_hands) for a in arms)
    assert len(rows) == 2 * per_seed and sorted({r["seed"] for r in rows}) == [0, 1]
    for a in arms:  # seed 1 trains its own model with its own seed
        cfg = (_arm_dir(tmp_path, a, 1) / "train" / "config.yaml").read_text()
        assert "seed: 1" in cfg
        assert (_arm_dir(tmp_path, a, 0) / "train" / "config.yaml").is_file()
    doc = json.loads((tmp_path / "table.json").read_text())
    assert doc["seeds"] == 2
    for x in doc["summary"]:  # the mean and its t-interval, from the rows (computed here from them)
        vals = [r["success"] for r in rows if (r["arm"], r["hand"]) == (x["arm"], x["hand"])]
        assert x["per_seed"] == vals and x["seeds"] == 2
        m, lo, hi = mean_interval(vals)
        assert x["success_mean"] == pytest.approx(sum(vals) / 2)
        assert x["ci95"] == pytest.approx([max(0.0, lo), min(1.0, hi)]) and x["ci_method"] == "t over seeds"
    diffs = {(d["hand"], d["arm"], d["baseline"]): d for d in doc["differences"]}
    sb, sba = "shadow+barrett", "shadow+barrett+allegro"
    controls = {("shadow", sb, "shadow, 2x steps"), ("shadow", sba, "shadow, 3x steps")}  # CONTROLS
    assert set(diffs) == {("shadow", sb, "shadow"), ("shadow", sba, "shadow"), ("barrett", sba, sb),
                          ("shadow", "shadow, 2x steps", "shadow"), ("shadow", "shadow, 3x steps", "shadow"),
                          *controls}  # fmt: skip
    assert {k for k, d in diffs.items() if d.get("control")} == controls
    for d in diffs.values():
        claimed = (d["hand"], d["arm"], d["baseline"]) == ("shadow", sb, "shadow")  # the paper's (CLAIMS)
        verdicts = (
            ("reproduced", "opposite", "inconclusive") if claimed else ("higher", "lower", "inconclusive")
        )
        assert d["verdict"] in verdicts and d["detectable"] > 0 and ("paper_difference" in d) == claimed
    md = (tmp_path / "table.md").read_text()
    assert "2 seeds" in md and "| seed |" in md and "95 % interval" in md
    # a third seed: seeds 0 and 1 are kept (their checkpoints untouched), seed 2 is added
    ck = _arm_dir(tmp_path, arms[0], 1) / "train" / "model.ckpt"
    stamp = ck.stat().st_mtime_ns
    rows3 = run_experiment(name, "tiny", tmp_path, progress=lambda m: None, seeds=3)
    assert rows3[: len(rows)] == rows and len(rows3) == 3 * per_seed
    assert ck.stat().st_mtime_ns == stamp


def test_seeds_below_one_are_refused(tmp_path):
    from intermash_core.errors import UsageError
    from intermash_pipeline.experiments import run_experiment

    with pytest.raises(UsageError, match="--seeds must be >= 1"):
        run_experiment("zero-shot", "tiny", tmp_path / "x", seeds=0)
    assert not (tmp_path / "x").exists()
    for first in (-1, 2, 3):
        with pytest.raises(UsageError, match=r"--first-seed must be in 0..1"):
            run_experiment("zero-shot", "tiny", tmp_path / "x", seeds=2, first_seed=first)
    assert not (tmp_path / "x").exists()


@pytest.mark.slow  # about 4 minutes: seed 1 of the tiny single-hand design alone, then both seeds reusing it
@pytest.mark.sapien
def test_a_seed_run_apart_with_first_seed_is_copied_into_the_full_run_and_gives_its_rows(tmp_path):
    """``first_seed=1`` trains and simulates seed 1 only, in seed 1's folders; the full run (``seeds=2``,
    ``reuse=[that folder]``) copies it instead of training it again, runs seed 0 itself, and its seed-1 rows
    are the apart run's."""
    from intermash_pipeline.experiments import EXPERIMENTS, _slug, run_experiment

    name = "single-hand"
    a, b = tmp_path / "full", tmp_path / "seed1"
    rows_b = run_experiment(name, "tiny", b, progress=lambda m: None, seeds=2, first_seed=1)
    assert rows_b and {r["seed"] for r in rows_b} == {1}
    doc = json.loads((b / "table.json").read_text())
    assert doc["first_seed"] == 1 and doc["seeds"] == 1
    for arm in EXPERIMENTS[name][1]:
        d = b / "arms" / _slug(arm.name)
        assert (d / "seed1" / "train" / "done.json").is_file() and not (d / "train").exists()
    rows_a = run_experiment(name, "tiny", a, progress=lambda m: None, seeds=2, reuse=[b])
    assert {r["seed"] for r in rows_a} == {0, 1}

    def same(x):
        return {k: v for k, v in x.items() if k not in ("seconds_per_grasp", "diversity")}

    assert [same(r) for r in rows_a if r["seed"] == 1] == [same(r) for r in rows_b]
    for arm in EXPERIMENTS[name][1]:
        done = json.loads((a / "arms" / _slug(arm.name) / "seed1" / "train" / "done.json").read_text())
        assert done["reused_from"] == str(b / "arms" / _slug(arm.name) / "seed1" / "train")
        assert "reused_from" not in json.loads(
            (a / "arms" / _slug(arm.name) / "train" / "done.json").read_text()
        )


def test_every_experiment_preset_names_a_train_preset_and_a_model_preset():
    """`experiment --preset P` runs `intermash train P.model`: that must be one of train's presets (its YAML) and
    name a model size (the `paper` preset once named a train preset that does not exist)."""
    import yaml

    from intermash_dit.cli import CONFIG_DIR
    from intermash_dit.model import PRESETS as MODEL_PRESETS
    from intermash_pipeline.experiments import PRESETS

    for name, p in PRESETS.items():
        f = CONFIG_DIR / f"{p.model}.yaml"
        assert f.is_file(), f"experiment preset {name!r}: no train preset {p.model!r}"
        assert yaml.safe_load(f.read_text())["preset"] in MODEL_PRESETS, name


def test_claimed_differences_get_reproduced_opposite_or_inconclusive_and_the_sizes_to_settle_them():
    """Synthetic per-seed rows (no training): a claim whose Welch interval excludes 0 in its direction is
    reproduced, against it opposite, one that includes 0 inconclusive; the sizes needed come with each."""
    from scipy import stats as sps

    from intermash_pipeline.experiments import CLAIMS, Claim, differences

    def rows(arm, rates, n=352):
        return [
            {"arm": arm, "hand": "shadow", "seed": i, "success": r, "grasps": n} for i, r in enumerate(rates)
        ]

    base, up, down, same = [0.20, 0.22, 0.21], [0.30, 0.31, 0.29], [0.10, 0.12, 0.11], [0.19, 0.24, 0.21]
    data = rows("b", base) + rows("up", up) + rows("down", down) + rows("same", same)
    claims = (Claim("shadow", "up", "b", 0.05), Claim("shadow", "down", "b", 0.05), Claim("shadow", "same", "b", 0.05),
              Claim("shadow", "up", "down", None))  # fmt: skip
    got = {(x["arm"], x["baseline"]): x for x in differences(data, claims)}
    assert got[("up", "b")]["verdict"] == "reproduced" and got[("down", "b")]["verdict"] == "opposite"
    assert got[("same", "b")]["verdict"] == "inconclusive"
    assert got[("up", "down")]["verdict"] == "reproduced" and got[("up", "down")]["paper_difference"] is None
    ref = sps.ttest_ind(up, base, equal_var=False).confidence_interval(0.95)
    assert got[("up", "b")]["ci95"] == pytest.approx([ref.low, ref.high], abs=1e-9)
    s = got[("same", "b")]
    assert s["grasps_needed"] > 3 * 352 and s["seeds_needed"] > 3  # the observed 0.01 needs far more of both
    assert s["grasps_needed_paper"] < s["grasps_needed"]  # the paper's 5 points are easier to see
    # an equal-compute control pair is reported beside the claims, judged higher / lower / inconclusive
    ctl = {(x["arm"], x["baseline"]): x for x in differences(data, claims, (("shadow", "down", "same"),))}
    c = ctl[("down", "same")]
    assert c["control"] is True and "paper_difference" not in c and c["verdict"] == "lower"
    assert c["difference"] == pytest.approx(sum(down) / 3 - sum(same) / 3, abs=1e-12)
    assert not any(x.get("control") for k, x in ctl.items() if k != ("down", "same"))
    # every design's claims name its own arms and hands
    from intermash_pipeline.experiments import EXPERIMENTS

    for name, cs in CLAIMS.items():
        _, arms, _ = EXPERIMENTS[name]
        by = {a.name: a for a in arms}
        for c in cs:
            assert c.hand in by[c.arm].eval_hands and c.hand in by[c.baseline].eval_hands, (name, c)
    from intermash_pipeline.experiments import CONTROLS

    for name, pairs in CONTROLS.items():  # each control trains the judged hand as long as its arm
        by = {a.name: a for a in EXPERIMENTS[name][1]}
        for hand, arm, control in pairs:
            assert hand in by[arm].eval_hands and hand in by[control].eval_hands, (name, arm, control)
            assert by[control].steps_factor == by[arm].steps_factor and set(by[control].hands) == {hand}


@pytest.mark.slow  # about 3 minutes: the tiny human-prior design (four arms on Shadow) and one floor
@pytest.mark.sapien
def test_the_bank_floor_is_one_evaluation_per_hand_folder_and_seed_and_every_arm_is_reported_against_it(
    tmp_path,
):
    """``floor=True``: the four human-prior arms train on the same Shadow grasps, so they share one floor, the
    ``dro`` evaluation of ``init=bank`` samples (the bank's grasps, not denoised) of the same seed and objects."""
    from intermash_core import load_grasps
    from intermash_pipeline.experiments import PRESETS, run_experiment

    rows = run_experiment("human-prior", "tiny", tmp_path, progress=lambda m: None, floor=True)
    reports = sorted((tmp_path / "floors").rglob("shadow.json"))
    assert len(reports) == 1 and reports[0].parent.name == "seed0", reports
    floor = json.loads(reports[0].read_text())
    p = PRESETS["tiny"]
    assert floor["init"] == "bank" and floor["grasps"] == p.samples * p.test_objects
    g = load_grasps(reports[0].parent / "shadow.grasps.safetensors")
    assert g.meta["init"] == "bank" and g.meta["sampling"]["init"] == "bank"
    assert len(rows) == 4 and all(r["floor_success"] == floor["eval"]["success_rate"] for r in rows)
    doc = json.loads((tmp_path / "table.json").read_text())
    for x in doc["summary"]:
        succ = [r["success"] for r in rows if r["arm"] == x["arm"]]
        assert x["floor_per_seed"] == [floor["eval"]["success_rate"]]
        assert x["vs_floor"] == pytest.approx(succ[0] - floor["eval"]["success_rate"])
    assert "bank floor" in (tmp_path / "table.md").read_text()


def test_an_arm_is_reused_only_from_a_finished_uninterrupted_run_with_the_same_result_identity(tmp_path):
    """``reuse``: an arm's training is copied from another experiment folder only when that run is the one this
    arm would train (same steps, seed and settings, the same data by content), ran to its last step and was never
    resumed; a copy is not itself a source."""
    from intermash_core.cli import run_command
    from intermash_core.dataset import open_dataset
    from intermash_pipeline.experiments import PRESETS, Arm, _data_subset, _reusable_run, _train, _train_argv

    data = _data_subset(open_dataset(default_dataset()), "allegro", 16, tmp_path / "src")
    tok = tmp_path / "tok"
    run_command(["encode", "--data", str(data), "--out", str(tok)])
    tiny, arm = PRESETS["tiny"], Arm("allegro", ("allegro",), ("allegro",))
    a, b = tmp_path / "A", tmp_path / "B"
    ck = _train(arm, tiny, 2, [tok], a, None)  # trained: 2 steps
    ck_b = _train(arm, tiny, 2, [tok], b, None, reuse=(a,))
    assert json.loads((ck_b.parent / "done.json").read_text())["reused_from"] == str(ck.parent)
    assert ck_b.read_bytes() == ck.read_bytes()

    def found(steps=2, seed=0, arm=arm, reuse=(a,)):
        run = tmp_path / "C" / "arms" / "x" / "train"
        return _reusable_run(_train_argv(arm, tiny, steps, [tok], run, None, seed), steps, reuse)

    assert found() == ck.parent
    assert found(steps=3) is None and found(seed=1) is None
    assert found(arm=Arm("allegro", ("allegro",), ("allegro",), train=(("model.nea", "false"),))) is None
    assert found(reuse=(b,)) is None  # B's arm is a copy: its source is the one to name
    done = ck.parent / "done.json"
    d = json.loads(done.read_text())
    done.write_text(json.dumps({**d, "steps_reached": 1}))  # stopped before its last step
    assert found() is None
    done.write_text(json.dumps(d))
    (ck.parent / "logs" / "metrics.part01.csv").write_text("step\n")  # resumed once
    assert found() is None


def test_an_evaluation_copy_cut_short_is_made_again_whole_when_the_experiment_resumes(tmp_path):
    """A kill while another folder's evaluation is being copied in leaves part of it behind (seen 2026-12-22: the
    resumed single-hand run stopped on the half-copied ``shadow.eval_dro``). The copy made on resume replaces what
    is there, byte for byte, and leaves no temporary file."""
    from intermash_pipeline.experiments import _evaluation_files, _seed_evaluation

    src, dst = tmp_path / "src", tmp_path / "dst"
    (src / "shadow.eval_dro").mkdir(parents=True)
    rows = "".join(json.dumps({"i": i, "success": i % 3 == 0}) + "\n" for i in range(50))
    (src / "shadow.eval_dro" / "results.jsonl").write_text(rows)
    (src / "shadow.eval_dro" / "summary.json").write_text('{"success": 0.34}')
    (src / "shadow.json").write_text("{}")
    (src / "shadow.grasps.safetensors").write_bytes(bytes(range(256)) * 4)
    # the state a kill mid-copy left: the samples and part of the results, no summary
    (dst / "shadow.eval_dro").mkdir(parents=True)
    (dst / "shadow.eval_dro" / "results.jsonl").write_text(rows[:777])
    (dst / "shadow.grasps.safetensors").write_bytes(bytes(range(256)) * 4)
    (dst / ".shadow.eval_dro.copying").mkdir()  # the temporary of a copy killed before its move
    (dst / ".shadow.eval_dro.copying" / "results.jsonl").write_text(rows[:99])
    assert _seed_evaluation(src, dst, "shadow")
    assert _seed_evaluation(src, dst, "shadow")  # and again over a whole copy

    def tree(root):
        return {
            p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
        }

    want = {k: v for k, v in tree(src).items() if k != "shadow.json"}  # the report is written by the caller
    assert tree(dst) == want
    assert [f.name for f in _evaluation_files(dst, "shadow") if f.exists()] == [
        "shadow.grasps.safetensors", "shadow.eval_dro"
    ]  # fmt: skip


@pytest.mark.slow  # about 3.5 minutes: the tiny human-prior design with its floor, then again reusing it
@pytest.mark.sapien
def test_a_design_run_again_with_reuse_copies_every_arm_evaluation_and_floor_and_gives_the_same_table(
    tmp_path,
):
    """A second folder of the same design with ``reuse=[first]`` trains nothing and simulates nothing: every
    arm (fine-tunes too: their init checkpoint is the same bytes) is copied, every evaluation and the floor are
    accepted by ``intermash sample`` (same request, the same samples to the bit), and the table's rows are the
    first's; an arm whose source was resumed is trained again, to the same weights."""
    import numpy as np

    from intermash_core import load_grasps
    from intermash_dit.generator import read_checkpoint
    from intermash_pipeline.experiments import EXPERIMENTS, _slug, run_experiment

    a, b = tmp_path / "A", tmp_path / "B"
    rows_a = run_experiment("human-prior", "tiny", a, progress=lambda m: None, floor=True)
    control = a / "arms" / "shadow_fine-tune__control_" / "train"
    (control / "logs" / "metrics.part01.csv").write_text("step\n")  # as if resumed: not a source
    rows_b = run_experiment("human-prior", "tiny", b, progress=lambda m: None, floor=True, reuse=[a])

    def same(x):
        return {k: v for k, v in x.items() if k not in ("seconds_per_grasp", "diversity")}

    assert [same(r) for r in rows_b] == [same(r) for r in rows_a]
    for arm in EXPERIMENTS["human-prior"][1]:
        src, dst = a / "arms" / _slug(arm.name), b / "arms" / _slug(arm.name)
        done = json.loads((dst / "train" / "done.json").read_text())
        rep = json.loads((dst / "eval" / "shadow.json").read_text())
        if src / "train" == control:  # trained and simulated again ...
            assert "reused_from" not in done and "reused_from" not in rep
        else:
            assert done["reused_from"] == str(src / "train")
            assert rep["reused_from"] == str(src / "eval")
        # ... to the weights and samples of the first folder
        w = [read_checkpoint(x / "train" / "model.ckpt")["weights_sha256"] for x in (src, dst)]
        assert w[0] == w[1], arm.name
        ga, gb = (load_grasps(x / "eval" / "shadow.grasps.safetensors") for x in (src, dst))
        assert np.array_equal(ga.joints, gb.joints) and np.array_equal(ga.root_pose, gb.root_pose)
    floor = json.loads(next((b / "floors").rglob("shadow.json")).read_text())
    assert floor["reused_from"].startswith(str(a / "floors"))
