"""Typed configs: YAML files + overrides, errors that name the key and the file, component sections."""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

import pytest

from intermash_core.config import load_config, save_resolved, to_yaml
from intermash_core.errors import ConfigError


@dataclasses.dataclass
class RunCfg:
    out: str = "runs/x"
    steps: int = 10
    lr: float = 1e-3
    hand: dict[str, Any] = dataclasses.field(default_factory=lambda: {"name": "allegro"})


def _yaml(tmp_path, text, name="run.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_files_then_overrides(tmp_path):
    f = _yaml(tmp_path, "steps: 20\nlr: 0.01\n")
    cfg, resolved = load_config(RunCfg, [f], ["steps=30"])
    assert cfg.steps == 30 and cfg.lr == 0.01
    out = save_resolved(resolved, tmp_path / "o")
    assert "steps: 30" in out.read_text()


def test_unknown_key_names_key_and_file(tmp_path):
    f = _yaml(tmp_path, "stepz: 20\n")
    with pytest.raises(ConfigError) as e:
        load_config(RunCfg, [f])
    assert "stepz" in str(e.value) and str(f) in str(e.value) and "steps" in str(e.value)


def test_wrong_type_names_key_and_file(tmp_path):
    f = _yaml(tmp_path, "steps: many\n")
    with pytest.raises(ConfigError) as e:
        load_config(RunCfg, [f])
    assert "steps" in str(e.value) and str(f) in str(e.value)


def test_unknown_override_key_names_command_line():
    with pytest.raises(ConfigError) as e:
        load_config(RunCfg, [], ["nope=1"])
    assert "nope" in str(e.value) and "command line" in str(e.value)


def test_misspelled_component_lists_valid_names(tmp_path):
    f = _yaml(tmp_path, "hand:\n  name: alegro\n")
    with pytest.raises(ConfigError) as e:
        load_config(RunCfg, [f], sections={"hand": "hands"})
    msg = str(e.value)
    assert "alegro" in msg and "allegro" in msg and "barrett" in msg and str(f) in msg


def test_component_options_are_typed(tmp_path):
    f = _yaml(tmp_path, "hand:\n  name: barrett\n  dtype: float64\n")
    cfg, resolved = load_config(RunCfg, [f], sections={"hand": "hands"})
    assert cfg.hand.name == "barrett" and cfg.hand.config.dtype == "float64"
    assert resolved.hand.dtype == "float64"
    g = _yaml(tmp_path, "hand:\n  name: barrett\n  dtyp: float64\n", "bad.yaml")
    with pytest.raises(ConfigError) as e:
        load_config(RunCfg, [g], sections={"hand": "hands"})
    assert "dtyp" in str(e.value) and str(g) in str(e.value) and "dtype" in str(e.value)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(RunCfg, [tmp_path / "nope.yaml"])
    f = _yaml(tmp_path, "steps: [1,\n")
    with pytest.raises(ConfigError, match="YAML"):
        load_config(RunCfg, [f])


def test_to_yaml_of_a_dataclass_type():
    assert "steps: 10" in to_yaml(RunCfg)


@dataclasses.dataclass
class _Inner:
    kind: Literal["box", "sphere"] = "box"


@dataclasses.dataclass
class _Choices:
    mode: Literal["fast", "exact"] = "fast"
    extra: Literal["x", "y"] | None = None
    inner: _Inner = dataclasses.field(default_factory=_Inner)


def test_literal_options_are_checked_when_the_config_is_built(tmp_path):
    """``Literal[...]`` fields: one check (``check_choices``) on every config :func:`load_config` and
    ``component_config`` build, a dataclass built in code included, naming the field, the value and the
    allowed values; nested configs are checked too, and ``Optional`` allows ``None``."""
    from intermash_core.config import check_choices

    assert check_choices(_Choices(extra="y")).extra == "y"
    with pytest.raises(ConfigError) as e:
        check_choices(_Choices(mode="quick"), "here")
    assert str(e.value) == "here: _Choices.mode = 'quick' is not one of 'fast', 'exact'"
    with pytest.raises(ConfigError) as e:
        check_choices(_Choices(inner=_Inner(kind="cone")))
    assert "_Choices.inner.kind = 'cone' is not one of 'box', 'sphere'" in str(e.value)
    with pytest.raises(ConfigError, match="_Choices.extra = 'z' is not one of 'x', 'y', None"):
        check_choices(_Choices(extra="z"))
    f = _yaml(tmp_path, "inner:\n  kind: cone\n")
    with pytest.raises(ConfigError) as e:
        load_config(_Choices, [f])
    msg = str(e.value)
    assert str(f) in msg and "kind" in msg and "cone" in msg and "box" in msg and "sphere" in msg, msg
    cfg, _ = load_config(_Choices, [], ["mode=exact", "inner.kind=sphere"])
    assert (cfg.mode, cfg.inner.kind) == ("exact", "sphere")


def test_a_misspelt_ik_method_or_sampler_is_refused_not_run_as_the_other():
    """``method`` of the patch IK and ``sampler`` of the DiT sampling are ``Literal``s: ``"Patch"`` used to run
    the global solve (anything but ``"patch"`` did), and a dataclass built in code was never checked."""
    from intermash_core import create
    from intermash_dit.generator import SamplingConfig
    from intermash_ik.ik import IKConfig

    for options in ({"method": "Patch"}, IKConfig(method="Patch")):
        with pytest.raises(ConfigError) as e:
            create("ik_solvers", "patch", options)
        msg = str(e.value)
        assert "method" in msg and "'Patch'" in msg and "patch" in msg and "global" in msg, msg
    assert create("ik_solvers", "patch", IKConfig(method="global")).cfg.method == "global"
    with pytest.raises(ConfigError) as e:
        SamplingConfig().replace({"sampler": "ddpn"}, where="--sampling")
    # typed by omegaconf since 2026-12-24 (the Literal refused there, before check_choices sees it)
    assert str(e.value) == "--sampling.sampler: Invalid value 'ddpn', expected one of ['ddim', 'ddpm']"


def test_the_train_and_synth_choices_are_the_literals():
    """The run configs of ``intermash train`` and ``intermash data synth`` check their choices (``preset``,
    ``normalization``, the nested ``sampling.sampler``; ``split``) through the same check."""
    from intermash_dit.generator import SamplingConfig
    from intermash_dit.lit import TrainConfig
    from intermash_synth.job import SynthJobConfig

    cases = [
        (
            TrainConfig(preset="huge"),
            "train: TrainConfig.preset = 'huge' is not one of 'tiny', 'cpu', 'base'",
        ),
        (TrainConfig(normalization="global"), "TrainConfig.normalization = 'global' is not one of 'channel'"),
        (
            TrainConfig(sampling=SamplingConfig(sampler="ddpn")),
            "TrainConfig.sampling.sampler = 'ddpn' is not",
        ),
        (
            SynthJobConfig(split="val"),
            "data synth: SynthJobConfig.split = 'val' is not one of 'train', 'test'",
        ),
    ]
    for cfg, message in cases:
        with pytest.raises(ConfigError) as e:
            cfg.validate()
        assert message in str(e.value), str(e.value)
