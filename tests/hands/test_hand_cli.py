"""`intermash hand add | check | show` on the real hands in ../shared/assets, with no code."""

from __future__ import annotations

import json

from intermash_core.cli import main


def test_hand_show_json(capsys):
    assert main(["hand", "show", "barrett", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["dof"] == 4 and info["num_joints"] == 8 and len(info["fingertips"]) == 3
    assert set(info["mimic"]) == {"bh_j33_joint", "bh_j13_joint", "bh_j21_joint", "bh_j23_joint"}
    assert info["files"]["model"].endswith("barrett.urdf")


def test_hand_add_check_show_real_hands(shared_assets, tmp_path, capsys, fresh_registry):
    out = tmp_path / "myhands"
    for name, rel in [
        ("cli_allegro", "hands/allegro/allegro_hand_right.urdf"),
        ("cli_mjcf", "hands/shadowhand_dexgraspnet_mjcf/mjcf/shadow_hand_wrist_free.xml"),
    ]:
        assert (
            main(["hand", "add", str(shared_assets / rel), "--name", name, "--out", str(out), "--json"]) == 0
        )
        added = json.loads(capsys.readouterr().out)
        assert (out / name / "hand.yaml").is_file() and added["num_joints"] in (16, 22)
        assert main(["hand", "check", name]) == 0
        assert "OK" in capsys.readouterr().out
        assert main(["hand", "show", name]) == 0
        assert "fingertips" in capsys.readouterr().out
    # registering the same name again is refused without --force
    assert (
        main(
            [
                "hand",
                "add",
                str(shared_assets / "hands/barrett/model.urdf"),
                "--name",
                "cli_allegro",
                "--out",
                str(out),
            ]
        )
        == 2
    )
