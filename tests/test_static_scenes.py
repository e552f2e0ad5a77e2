"""Static scenes: an export plays (it parses, with the arm's nodes and one frame per 1/30 s), and the folder is
small and indexed."""

import base64
import io
import re
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zstandard
from PIL import Image

from opspace_lab.cli import main
from opspace_lab.record.palette import controller_color

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "static_scenes"


def parse_viser(data: bytes) -> dict:
    """viser's recording: [u64 inner size][zstd([u64 msgpack length][msgpack][binary buffers])]."""
    size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    return msgpack.unpackb(inner[8:8 + n], strict_map_key=False)


def binary_buffers(data: bytes) -> list[bytes]:
    """viser's recording's binary buffers (numpy arrays a message holds as {"__binary_index": i}): after the
    msgpack, each 8-byte aligned, of the lengths its "binaryBufferLengths" lists."""
    size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    out, at = [], 8 + n
    for length in msgpack.unpackb(inner[8:8 + n], strict_map_key=False)["binaryBufferLengths"]:
        at += (8 - at % 8) % 8
        out.append(inner[at:at + length])
        at += length
    return out


def test_export_scene_records_the_arm_frame_by_frame(tmp_path, capsys):
    assert main(["export-scene", "--task", "star_fast_high", "--controller", "6", "--duration", "0.5",
                 "-o", str(tmp_path / "s")]) == 0
    scene = parse_viser((tmp_path / "s.viser").read_bytes())
    assert abs(scene["durationSeconds"] - 0.5) < 0.04
    msgs = scene["messages"]
    links = {m["name"] for _, m in msgs if m["type"] == "BatchedMeshesMessage"}  # one arm: one instance each
    assert {f"/arms/{b}" for b in ("R_SFE", "R_SAA", "R_HR", "R_EB", "R_WR", "R_WFE", "R_WAA")} <= links
    assert {"/arm1/path", "/arm1/trace"} <= {m["name"] for _, m in msgs if m["type"] == "LineSegmentsMessage"}
    wrist = [t for t, m in msgs if m["type"] == "SceneNodeUpdateMessage" and m["name"] == "/arms/R_WR"
             and "batched_positions" in m["updates"]]
    assert len(wrist) >= 14 and len(set(wrist)) == len(wrist)  # one pose per frame, 30 frames a second
    html = (tmp_path / "s.html").read_text()
    embedded = re.search(r'__VISER_EMBED_DATA__="([A-Za-z0-9+/=]+)"', html).group(1)
    assert parse_viser(base64.b64decode(embedded))["messages"] == msgs  # the page carries the same scene
    assert "s.viser" in capsys.readouterr().out


def test_export_scene_side_by_side_records_a_labelled_arm_per_controller(tmp_path):
    assert main(["export-scene", "--task", "figure8_slow", "--controllers", "1", "5", "6", "--duration", "0.4",
                 "--push-at", "0.2", "-o", str(tmp_path / "row")]) == 0
    msgs = parse_viser((tmp_path / "row.viser").read_bytes())["messages"]
    batched = {m["name"] for _, m in msgs if m["type"] == "BatchedMeshesMessage"}  # a link: one mesh, an instance
    assert "/arms/R_EB" in batched and "/arms/R_WR" in batched                    # per arm
    moves = [m for _, m in msgs if m["type"] == "SceneNodeUpdateMessage" and m["name"] == "/arms/R_EB"]
    assert len([m for m in moves if "batched_positions" in m["updates"]]) > 5  # moved frame by frame
    bases = {m["name"] for _, m in msgs if m["type"] == "MeshMessage"}
    assert bases == {f"/arm{i}/base" for i in (1, 2, 3)}  # the fixed parts, one per arm
    labels = {m["name"]: m for _, m in msgs if m["type"] == "ImageMessage" and m["name"].endswith("/label")}
    assert sorted(labels) == ["/arm1/label", "/arm2/label", "/arm3/label"]  # a card per arm in its colour
    for c, name in zip((1, 5, 6), sorted(labels)):  # each in its controller's colour, not its place's
        card = np.asarray(Image.open(io.BytesIO(labels[name]["props"]["_data"])).convert("RGBA")).astype(int)
        ink = (card[..., 3] == 255) & (np.abs(card[..., :3] - controller_color(c)).sum(axis=-1) < 10)
        assert ink.mean() > 0.05, name
    frames = {m["name"]: m for _, m in msgs if m["type"] == "FrameMessage" and m["name"] in ("/arm1", "/arm2", "/arm3")}
    assert len(frames) == 3
    arrows = [m for _, m in msgs if m["type"] == "SetSceneNodeVisibilityMessage" and m["name"].endswith("/push")
              and m["visible"]]
    assert {m["name"] for m in arrows} == {"/arm1/push", "/arm2/push", "/arm3/push"}  # every arm pushed


def test_export_scene_of_a_lesson_plays_its_steps_one_after_another_and_indexes_it(tmp_path):
    """coupled_gains (two steps of 3 s, two arms each): one scene of 6 s, each step's card and arms in turn, the
    gains of step 2 in its arms' motion (the step with Kp x4 differs from the first), and lessons.html listing the
    lesson with every step's question and claims."""
    from opspace_lab.lessons import get_lesson

    assert main(["export-scene", "--lesson", "coupled_gains", "-o", str(tmp_path)]) == 0
    scene = parse_viser((tmp_path / "lesson_coupled_gains.viser").read_bytes())
    assert abs(scene["durationSeconds"] - 6.0) < 0.1
    msgs = scene["messages"]
    cards = [t for t, m in msgs if m["type"] == "ImageMessage" and m["name"] == "/lesson/step"]
    assert len(cards) == 2 and cards[0] < 1.0 and abs(cards[1] - 3.0) < 0.1  # one card per step, at its start
    removed = [t for t, m in msgs if m["type"] == "RemoveSceneNodeMessage" and m["name"] == "/arms/R_EB"]
    assert len(removed) == 1 and abs(removed[0] - 3.0) < 0.1  # the first step's arms gone when the second begins
    hand = [(t, m["updates"]["batched_positions"]) for t, m in msgs if m["type"] == "SceneNodeUpdateMessage"
            and m["name"] == "/arms/R_WAA" and "batched_positions" in m["updates"]]
    assert len(hand) > 2 * 3 * 10  # frame by frame through both steps
    index = (tmp_path / "lessons.html").read_text()
    assert 'href="lesson_coupled_gains.html"' in index
    for step in get_lesson("coupled_gains").steps:
        assert step.question in index and all(c.text.replace("'", "&#x27;") in index for c in step.claims)
    assert main(["export-scene", "--lesson", "no_such_lesson", "-o", str(tmp_path)]) == 2


def test_static_scenes_folder_is_small_and_indexed():
    files = [p for p in SCENES.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) < 20e6
    pages = sorted(p.name for p in SCENES.glob("*.html") if p.name not in ("index.html", "lessons.html"))
    index = (SCENES / "index.html").read_text()
    assert 'href="lessons.html"' in index  # the lessons' index (export-scene --lesson), every lesson scene in it
    lessons = (SCENES / "lessons.html").read_text()
    assert [p for p in pages if p.startswith("lesson_")] == sorted(re.findall(r'href="(lesson_\w+\.html)"', lessons))
    assert len(pages) >= 7
    for page in pages:
        assert f'href="{page}"' in index
        assert (SCENES / page).with_suffix(".viser").exists()
    for needed in ("figure8_slow_c1", "figure8_slow_c5", "figure8_slow_c6", "star_fast_high_c1", "star_fast_high_c5",
                   "star_fast_high_c6", "push_figure8_slow_c5"):
        assert f"{needed}.html" in pages


def _label_ink(message, colour) -> float:
    card = np.asarray(Image.open(io.BytesIO(message["props"]["_data"])).convert("RGBA")).astype(int)
    return float(((card[..., 3] == 255) & (np.abs(card[..., :3] - colour).sum(axis=-1) < 10)).mean())


@pytest.mark.parametrize("scene, controllers", [("side_by_side_figure8_slow", range(1, 9)),
                                                ("lesson_null_space_compliance", (1, 5, 6))])
def test_the_stored_scenes_colour_each_arm_by_its_controller(scene, controllers):
    """The folder's scenes were exported with the palette (record.palette): each arm's label card in its
    controller's colour and its links' instances in its controller's tint, so 5 is the same colour in the row of
    eight and in the lesson of 1, 5 and 6 (regenerate them after a palette change: static_scenes/README.md)."""
    from opspace_lab.server.scene import instance_colors, tint

    data = (SCENES / f"{scene}.viser").read_bytes()
    msgs, buffers = parse_viser(data)["messages"], binary_buffers(data)
    labels = {}
    for _, m in msgs:  # each arm's first card (a lesson's later steps come after)
        if m["type"] == "ImageMessage" and m["name"].endswith("/label"):
            labels.setdefault(m["name"], m)
    meshes = [m for _, m in msgs if m["type"] == "BatchedMeshesMessage" and m["name"] == "/arms/R_EB"]
    assert meshes, scene
    colours = np.frombuffer(buffers[meshes[0]["props"]["batched_colors"]["__binary_index"]], np.uint8).reshape(-1, 3)
    for i, c in enumerate(controllers):
        assert _label_ink(labels[f"/arm{i + 1}/label"], controller_color(c)) > 0.05, (scene, i, c)
        np.testing.assert_array_equal(colours[i], instance_colors(tint(c), 1)[0])
