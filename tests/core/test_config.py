"""Typed configs: YAML files + overrides, errors that name the key and the file, component sections."""

from __future__ import annotations

import dataclasses
from typing import Any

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
