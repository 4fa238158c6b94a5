"""The viewer plugin: sources, scene building, filters, errors, export, and the live page in headless Chromium."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from .conftest import RESULTS, TOKEN_OPTIONS, register_viewer


@pytest.fixture(scope="module")
def builder(grasp_file, hand):
    from intermash_viewer.scene import SceneBuilder
    from intermash_viewer.sources import open_source

    return SceneBuilder(open_source(grasp_file), hands={hand.name: hand})


# -- what a path is -------------------------------------------------------------------------------------------
def test_open_source_kinds(grasp_file, eval_folder, token_folder, grasps):
    from intermash_viewer.sources import open_source

    g = open_source(grasp_file)
    assert (g.kind, len(g), g.object_ids) == ("grasps", len(grasps), list(grasps.object_ids))
    e = open_source(eval_folder)
    assert (e.kind, len(e), e.protocol) == ("eval", len(grasps), "dro")
    t = open_source(token_folder)
    assert (t.kind, len(t), t.representation[0]) == ("tokens", 2, "intermash")
    assert t.representation[1]["n_anchors"] == TOKEN_OPTIONS["n_anchors"]
    one = open_source(next(token_folder.rglob("*.tokens.safetensors")))
    assert (one.kind, len(one)) == ("tokens", 2)
    r = t.record(1)
    assert r.tokens.shape[0] == TOKEN_OPTIONS["n_anchors"] and r.object_id == grasps.object_ids[1]
    np.testing.assert_allclose(r.root_pose, grasps.root_pose[1])


def test_bad_inputs_name_the_path(tmp_path, grasp_file):
    from intermash_core.errors import DataFormatError, UsageError
    from intermash_viewer.sources import open_source

    missing = tmp_path / "nothing.grasps.safetensors"
    with pytest.raises(UsageError, match=re.escape(str(missing)) + ".*does not exist.*grasp file"):
        open_source(missing)
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("hello")
    with pytest.raises(
        UsageError, match=re.escape(str(empty)) + ".*none of the three kinds.*token folder.*evaluation folder"
    ):
        open_source(empty)
    junk = tmp_path / "junk.grasps.safetensors"
    junk.write_bytes(b"not a safetensors file")
    with pytest.raises(DataFormatError, match=re.escape(str(junk))):
        open_source(junk)
    other = tmp_path / "mesh.obj"
    other.write_text("v 0 0 0\n")
    with pytest.raises(DataFormatError, match="neither a grasp file nor a token file"):
        open_source(other)
    ev = tmp_path / "eval"
    ev.mkdir()
    (ev / "results.jsonl").write_text("")
    with pytest.raises(DataFormatError, match=re.escape(str(ev)) + ".*eval_config.json"):
        open_source(ev)
    (ev / "eval_config.json").write_text(json.dumps({"grasps": "gone.grasps.safetensors"}))
    with pytest.raises(DataFormatError, match="gone.grasps.safetensors.*was not found"):
        open_source(ev)


def test_cli_errors_exit_codes(cli, tmp_path, capsys):
    assert cli("view", tmp_path / "missing.grasps.safetensors") == 2
    assert "missing.grasps.safetensors" in capsys.readouterr().err
    assert cli("view", "--hand", "no_such_hand") == 2
    err = capsys.readouterr().err
    assert "no_such_hand" in err and "allegro" in err  # names the known hands
    assert cli("view") == 2
    assert "PATH" in capsys.readouterr().err
    assert cli("view", tmp_path) == 2  # an empty folder is none of the three kinds
    assert "none of the three kinds" in capsys.readouterr().err


def test_binds_to_localhost_by_default():
    register_viewer()
    from intermash_core.cli import build_parser

    args = build_parser().parse_args(["view", "x.grasps.safetensors"])
    assert (args.host, args.port) == ("127.0.0.1", 8080)
    args = build_parser().parse_args(["view", "--hand", "allegro", "--host", "0.0.0.0", "--port", "9000"])
    assert (args.host, args.port, args.hand) == ("0.0.0.0", 9000, "allegro")


# -- filters --------------------------------------------------------------------------------------------------
def test_filters_select_the_right_grasps(eval_folder, grasps):
    from intermash_core.errors import UsageError
    from intermash_viewer.sources import open_source

    s = open_source(eval_folder)
    # the last results.jsonl row of an index wins (a rerun appended grasp 1 as a success)
    assert [s.status(i) for i in range(4)] == ["success", "success", "error", "not evaluated"][: len(grasps)]
    assert s.select(success="success") == [0, 1]
    assert s.select(success="error") == [2]
    assert s.select(success="failure") == []
    assert s.select(success="not evaluated") == list(range(3, len(grasps)))
    oid = grasps.object_ids[0]
    want = [i for i, o in enumerate(grasps.object_ids) if o == oid]
    assert s.select(object_id=oid) == want
    assert s.select(object_id=oid, success="success") == [i for i in want if i in (0, 1)]
    assert s.select("all", "all") == list(range(len(grasps)))
    with pytest.raises(UsageError, match="no grasp on object 'nope'"):
        s.select(object_id="nope")
    with pytest.raises(UsageError, match="success filter"):
        s.select(success="maybe")


def test_eval_caption_shows_the_result(eval_folder, hand):
    from intermash_viewer.caption import grasp_caption
    from intermash_viewer.scene import SceneBuilder
    from intermash_viewer.sources import open_source

    s = open_source(eval_folder)
    first = grasp_caption(s, s.record(0))
    assert (
        "**success**" in first and "Suc.6 yes (6/6 pushes held)" in first and "penetration 1.25 mm" in first
    )
    assert "+x ok 1.0 mm" in first and "-z ok 0.0 mm" in first
    s.results[1] = dict(RESULTS[1])  # the failed first run of grasp 1
    second = grasp_caption(s, s.record(1))
    assert "**failure**" in second and "Suc.6 no (4/6 pushes held)" in second and "+y FAIL 50.0 mm" in second
    assert "worker crashed" in grasp_caption(s, s.record(2))
    if len(s) > 3:
        assert "not evaluated" in grasp_caption(s, s.record(3))
    scene = SceneBuilder(s, hands={hand.name: hand}).grasp_scene(0)
    assert scene.caption == first


def test_eval_folder_without_eval_config_takes_grasps(eval_folder, grasp_file, tmp_path):
    """Evaluations inside other jobs write results.jsonl and run.json but no eval_config.json."""
    from intermash_core.errors import DataFormatError
    from intermash_viewer.sources import open_source

    bare = tmp_path / "eval_in_a_job"
    bare.mkdir()
    for name in ("results.jsonl", "run.json"):
        (bare / name).write_text((eval_folder / name).read_text())
    with pytest.raises(DataFormatError, match="--grasps FILE"):
        open_source(bare)
    s = open_source(bare, grasps=grasp_file)
    assert s.kind == "eval" and s.select(success="success") == [0, 1]


def test_token_folders_keep_their_representation(token_folder, hand):
    from intermash_core.errors import UsageError
    from intermash_viewer.scene import SceneBuilder
    from intermash_viewer.sources import open_source

    with pytest.raises(UsageError, match="fitted with representation 'intermash'"):
        SceneBuilder(open_source(token_folder), representation_options={"n_anchors": 8})


def test_viewer_controls_without_a_browser(eval_folder, hand, grasps):
    """The panel's filters, slider and checkboxes drive what is drawn (viser runs the callbacks in-process)."""
    from intermash_viewer.scene import SceneBuilder
    from intermash_viewer.server import GraspViewer, HandViewer
    from intermash_viewer.sources import open_source

    v = GraspViewer(SceneBuilder(open_source(eval_folder), hands={hand.name: hand}), "127.0.0.1", 0)
    try:
        assert v.current() == 0 and "**success**" in v.caption.content
        assert {"object", "hand", "contact", "anchors"} <= set(v._drawn)
        v.success_dd.value = "error"
        assert v.selection == [2] and v.current() == 2 and "worker crashed" in v.caption.content
        v.success_dd.value = "all"
        v.slider.value = 1
        assert v.current() == 1
        oid = grasps.object_ids[1]
        v.object_dd.value = oid
        assert v.selection == [i for i, o in enumerate(grasps.object_ids) if o == oid]
        assert f"`{oid}`" in v.caption.content
        v.success_dd.value = "failure"  # nothing matches: the scene is emptied, the panel says so
        assert v.selection == [] and "no grasp matches" in v.caption.content and not v._drawn
    finally:
        v.stop()
    h = HandViewer(hand, "127.0.0.1", 0)
    try:
        before = h._drawn["hand"][0].vertices.copy()
        s = h.sliders[1]
        s.value = s.max
        assert h.q()[1] == pytest.approx(s.max) and not np.allclose(h._drawn["hand"][0].vertices, before)
        assert {"fingertips", "keypoints", "contact_candidates", "collision_proxies"} <= set(h._drawn)
    finally:
        h.stop()


# -- scenes ---------------------------------------------------------------------------------------------------
def test_posed_hand_mesh_is_fk_of_the_link_meshes(builder, grasps, hand):
    import torch

    k = 1
    scene = builder.grasp_scene(k)
    layer = scene.layer("hand")
    assert layer.kind == "mesh"
    T = hand.link_poses(
        torch.as_tensor(grasps.joints[k : k + 1]), torch.as_tensor(grasps.root_pose[k : k + 1])
    )[0]
    expect, faces, o = [], [], 0
    for link, mesh in hand.surface_meshes.items():
        Tl = T[hand.link_names.index(link)].numpy()
        v = np.asarray(mesh.vertices)
        expect.append(v @ Tl[:3, :3].T + Tl[:3, 3])
        faces.append(np.asarray(mesh.faces) + o)
        o += len(v)
    np.testing.assert_allclose(layer.positions, np.concatenate(expect), atol=1e-9)
    np.testing.assert_array_equal(layer.faces, np.concatenate(faces))
    obj = scene.layer("object")
    o = builder.source.object_mesh(builder.source.record(k))
    np.testing.assert_allclose(obj.positions, o.vertices)
    assert scene.info["object"] == grasps.object_ids[k]


def test_grasp_scene_layers_and_colours(builder):
    from intermash_viewer.colours import anchor_colours
    from intermash_viewer.contact import CONTACT_MIN, contact_kernel

    scene = builder.grasp_scene(0)
    assert {"object", "hand", "contact", "anchors"} <= set(scene.names())
    anchors = scene.layer("anchors")
    assert len(anchors.positions) == 128  # the default InterMASH anchors
    np.testing.assert_array_equal(anchors.colors, anchor_colours(anchors.positions))
    c = scene.layer("contact")
    assert scene.info["contact"] == "geometry" and len(c.positions) > 0
    # the contact kernel: 1 at contact, decreasing, CONTACT_MIN about 2 cm away
    k = contact_kernel(np.array([0.0, 0.005, 0.02, 0.05]))
    assert k[0] == pytest.approx(1.0) and np.all(np.diff(k) < 0) and k[2] > CONTACT_MIN > k[3]
    assert scene.radius > 0.03


def test_anchor_colour_rule():
    from intermash_viewer.colours import anchor_colours

    a = np.array([[0.2, 0, 0], [0, -0.1, 0], [0, 0, 3.0]])
    np.testing.assert_array_equal(
        anchor_colours(a),
        np.round(255 * (0.15 + 0.7 * (a / np.linalg.norm(a, axis=1, keepdims=True) + 1) / 2)),
    )


def test_token_scene_shows_patches_coloured_by_anchor(token_folder, hand):
    from scipy.spatial import cKDTree

    from intermash_viewer.colours import anchor_colours
    from intermash_viewer.scene import SceneBuilder
    from intermash_viewer.sources import open_source

    b = SceneBuilder(open_source(token_folder), hands={hand.name: hand}, resolution=8)
    scene = b.grasp_scene(0)
    assert scene.info["contact"] == "decoded"
    anchors = scene.layer("anchors").positions
    assert len(anchors) == TOKEN_OPTIONS["n_anchors"]
    hp = scene.layer("hand_patches")
    assert len(hp.positions) > 0
    assert {tuple(c) for c in hp.colors} <= {tuple(c) for c in anchor_colours(anchors)}
    assert "object_patches" in scene.names()
    # decoded hand patches lie on the posed hand (the fit is coarse: refine=False)
    d, _ = cKDTree(scene.layer("hand").positions).query(hp.positions)
    assert np.median(d) < 0.02


def test_sampled_tokens_show_their_decoded_hand(token_folder, hand, tmp_path):
    """Generated shards (kind "sampled") have no ground-truth pose: no hand mesh, the decoded patches instead."""
    import dataclasses

    from intermash_core.token_file import load_tokens, save_tokens
    from intermash_viewer.scene import SceneBuilder
    from intermash_viewer.sources import open_source

    shard = load_tokens(next(token_folder.rglob("*.tokens.safetensors")))
    sampled = dataclasses.replace(shard, root_pose=None, joints=None, source="a checkpoint")
    assert sampled.kind == "sampled"
    save_tokens(tmp_path / "samples" / "shard_0000000.tokens.safetensors", sampled)
    src = open_source(tmp_path / "samples")
    assert (src.kind, len(src)) == ("tokens", len(shard))
    scene = SceneBuilder(src, hands={hand.name: hand}, resolution=8).grasp_scene(0)
    assert "hand" not in scene.names() and len(scene.layer("hand_patches").positions) > 0
    assert scene.info["contact"] == "decoded" and "sampled tokens" in scene.caption


def test_hand_scene(hand):
    import torch

    from intermash_viewer.hand_view import hand_scene

    q = (0.3 * hand.lower + 0.7 * hand.upper).numpy()
    scene = hand_scene(hand, q)
    names = set(scene.names())
    assert {"hand", "fingertips", "keypoints", "contact_candidates", "collision_proxies"} <= names
    qt = torch.as_tensor(q[None])
    T = hand.link_poses(qt)[0].numpy()
    tips = np.array([T[hand.link_names.index(t), :3, 3] for t in hand.fingertip_links])
    np.testing.assert_allclose(scene.layer("fingertips").positions, tips, atol=1e-12)
    kp = hand.keypoints(qt)[0].numpy()[hand.keypoint_mask.numpy()]
    np.testing.assert_allclose(scene.layer("keypoints").positions, kp, atol=1e-12)
    np.testing.assert_allclose(
        scene.layer("contact_candidates").positions, hand.contact_candidates(qt)[0].numpy()
    )
    c, r, _ = hand.collision_proxies(qt)
    np.testing.assert_allclose(scene.layer("collision_proxies").positions, c[0].numpy())
    np.testing.assert_allclose(scene.layer("collision_proxies").radii, r.numpy())
    assert f"hand `{hand.name}`" in scene.caption


# -- export ---------------------------------------------------------------------------------------------------
def test_export_is_one_offline_page(cli, grasp_file, tmp_path):
    out = tmp_path / "grasps.html"
    assert cli("view", grasp_file, "--export", out, "--max-grasps", 2) == 0
    page = out.read_text()
    assert "__VISER_EMBED_DATA__" in page and "<title>intermash view small.grasps.safetensors</title>" in page
    # nothing is fetched: no external scripts, styles or images
    assert not re.search(r"""<(script|link|img)[^>]+(src|href)=["']?(https?:)?//""", page)
    assert cli("view", grasp_file, "--export", tmp_path / "page.png") == 2  # not .html
    assert cli("view", "--hand", "allegro", "--export", tmp_path / "hand.html") == 0
    assert "__VISER_EMBED_DATA__" in (tmp_path / "hand.html").read_text()


# -- the live page in a browser -------------------------------------------------------------------------------
def _colour_fraction(img: np.ndarray, rgb, tol: float = 0.08) -> float:
    """Fraction of pixels whose chromaticity (colour independent of shading) is that of ``rgb``."""
    x = img.reshape(-1, 3).astype(np.float64)
    s = x.sum(1)
    lit = s > 60
    chroma = x[lit] / s[lit, None]
    target = np.asarray(rgb, np.float64) / sum(rgb)
    return float((np.abs(chroma - target).max(1) < tol).sum() / len(x))


def _contact_fraction(img: np.ndarray) -> float:
    """Fraction of pixels in the contact colour map's orange-red range (YlOrRd above its pale end): the object
    where the hand touches it."""
    x = img.reshape(-1, 3).astype(np.float64)
    r, g, b = x[:, 0], x[:, 1], x[:, 2]
    return float(((r > 150) & (b < 0.5 * r) & (g < 0.85 * r)).sum() / len(x))


@pytest.fixture(
    scope="session"
)  # session scope: set up (and skipping) before the module-scoped scene builder
def chromium():
    """The Chromium executable; the test is skipped where there is none."""
    from intermash_viewer.snapshot import find_chromium

    exe = find_chromium()
    if exe is None:
        pytest.skip("Chromium not found (apt-get install chromium, or set INTERMASH_CHROMIUM)")
    return exe


def test_live_viewer_in_headless_chromium(chromium, builder, tmp_path):
    from intermash_viewer.colours import HAND_COLOUR, OBJECT_COLOUR
    from intermash_viewer.server import GraspViewer
    from intermash_viewer.snapshot import is_blank, screenshot

    viewer = GraspViewer(builder, "127.0.0.1", 0, visible={"anchors": False, "contact": False})
    assert viewer.server.get_host() == "127.0.0.1"
    try:
        width = 1000

        def scene_left(img):  # the control panel covers the right ~40 %
            return img[:, : int(0.58 * width)]

        def shows_scene(img):
            left = scene_left(img)
            return (
                _colour_fraction(left, HAND_COLOUR) > 0.02 and _colour_fraction(left, OBJECT_COLOUR) > 0.003
            )

        img = screenshot(
            viewer.url,
            tmp_path / "live.png",
            size=(width, 700),
            timeout=35,
            ready=shows_scene,
            chromium=chromium,
        )
    finally:
        viewer.stop()
    assert not is_blank(img)
    left = scene_left(img)
    assert _colour_fraction(left, HAND_COLOUR) > 0.02, "no hand-coloured pixels in the screenshot"
    assert _colour_fraction(left, OBJECT_COLOUR) > 0.003, "no object-coloured pixels in the screenshot"


def test_exported_page_opens_offline_in_headless_chromium(chromium, cli, grasp_file, tmp_path):
    from intermash_viewer.colours import HAND_COLOUR, OBJECT_COLOUR
    from intermash_viewer.snapshot import screenshot

    page = tmp_path / "page.html"
    assert cli("view", grasp_file, "--export", page, "--max-grasps", 1) == 0

    def shows_scene(img):
        # the object is drawn green, and in the contact colours where the hand touches it (a real grasp can
        # cover most of the visible object with them)
        obj = _colour_fraction(img, OBJECT_COLOUR) + _contact_fraction(img)
        return _colour_fraction(img, HAND_COLOUR) > 0.02 and obj > 0.002

    img = screenshot(
        page.resolve().as_uri(),
        tmp_path / "page.png",
        size=(900, 600),
        timeout=35,
        ready=shows_scene,
        chromium=chromium,
    )
    assert shows_scene(img), "the exported page, opened from disk, does not show the hand and the object"
