"""The CLI: plugins listing, config show, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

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


def test_console_script_ignores_a_ctrl_c_after_the_command_returned():
    # the interpreter's shutdown takes a second with SAPIEN and torch loaded; a Ctrl-C in it must not turn a
    # finished run into "killed by SIGINT" (exit -2), which a CI kill-and-resume test once caught
    code = (
        "import signal, sys\n"
        "from intermash_core.cli import main\n"
        "sys.argv = ['intermash', 'plugins', '--json']\n"
        "before = signal.getsignal(signal.SIGINT)\n"
        "rc = main()\n"
        "print(rc, before is signal.default_int_handler, signal.getsignal(signal.SIGINT) is signal.SIG_IGN)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "0 True True"
    # called in-process with arguments (tests, pipelines), main leaves the caller's handler alone
    import signal

    assert main(["plugins", "--json"]) == 0
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_key_values_reads_yaml_values_and_names_the_flag_on_a_bad_item():
    from intermash_core.cli import key_values
    from intermash_core.errors import UsageError

    assert key_values(["penetration=0", "contact=1.5", "method=global", "x=[1, 2]"], "--ik") == {
        "penetration": 0,
        "contact": 1.5,
        "method": "global",
        "x": [1, 2],
    }
    assert key_values([], "--ik") == {}
    for bad in ("penetration", "=3"):
        with pytest.raises(UsageError, match=rf"--ik '{bad}': give KEY=VALUE"):
            key_values([bad], "--ik")


def test_key_value_overrides_after_an_option_are_taken_in_order():
    """Before: ``intermash train tiny --identity max_steps=5`` and ``adapt HAND --out D lr=1e-4`` were
    "unrecognized arguments" (argparse fills ``[overrides ...]`` once); ``data synth --out D k=v`` worked."""
    from intermash_core.cli import build_parser, parse_arguments

    p = build_parser()
    a = parse_arguments(p, ["train", "tiny", "lr=1", "--identity", "max_steps=5", "lr=2"])
    assert (
        a.identity and a.config == "tiny" and a.overrides == ["lr=1", "max_steps=5", "lr=2"]
    )  # last wins later
    a = parse_arguments(p, ["adapt", "allegro_left", "--out", "d", "robust_copies=1"])
    assert a.hand == "allegro_left" and a.overrides == ["robust_copies=1"]
    a = parse_arguments(p, ["encode", "--data", "g", "--out", "t", "n_anchors=8"])
    assert a.options == ["n_anchors=8"]
    for argv in (["train", "tiny", "--identity", "bogus"], ["hand", "show", "allegro", "x=1"]):
        with pytest.raises(SystemExit) as e:  # not key=value, or a command without overrides: a usage error
            parse_arguments(p, argv)
        assert e.value.code == 2, argv
