"""The CLI: plugins listing, config show, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys

from intermash_core.cli import main


def test_plugins_json_is_keyed_by_kind(capsys):
    assert main(["plugins", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for kind in ("hands", "representations", "generators", "evaluators"):
        assert isinstance(data[kind], list)
        for row in data[kind]:
            assert {"name", "plugin"} <= set(row)
    assert any(r["name"] == "shadow" and r["plugin"] == "hands" for r in data["hands"])


def test_plugins_table(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "hands" in out and "allegro" in out


def test_config_show_prints_defaults(capsys):
    assert main(["config", "show", "hands", "allegro"]) == 0
    out = capsys.readouterr().out
    assert "dtype: float32" in out and "device: cpu" in out


def test_unknown_component_is_a_usage_error(capsys):
    assert main(["config", "show", "hands", "alegro"]) == 2
    err = capsys.readouterr().err
    assert "alegro" in err and "allegro" in err


def test_bad_arguments_exit_2():
    r = subprocess.run(
        [sys.executable, "-m", "intermash_core.cli", "no-such-command"], capture_output=True, text=True
    )
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_console_script_runs():
    from pathlib import Path

    exe = Path(sys.executable).with_name("intermash")
    r = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip()
