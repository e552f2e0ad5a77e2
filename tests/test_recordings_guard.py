"""What inspect and compare may trust of a session folder (issue 42, item 8): a recording cut short says that it is
truncated and up to when it reads, and its figures are of that part; an index naming a file outside its folder is
refused as a bad index."""

import json
import os
import shutil

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.cli import main
from opspace_lab.live.lab import Lab
from opspace_lab.record.reader import read_recording, stats_key
from tests.support import Clock, tick


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A live session of 6 s of sim time on a hand-set clock (its errors are sent through the file as it runs, as
    serve's are), closed: its folder, its one segment's file, and that segment read whole."""
    clock = Clock()
    lab = Lab(osl.load_robot(), recordings=tmp_path_factory.mktemp("rec"), clock=clock)
    tick(lab, clock, 6.0)
    lab.stop()
    folder = lab.session.dir
    segment = folder / json.loads((folder / "index.json").read_text())["segments"][0]["file"]
    return folder, segment, read_recording(segment, norms_only=True)


def _cut_copy(session, tmp_path, fraction: float):
    """A copy of the session folder whose segment is cut to `fraction` of its bytes (the index left as it was)."""
    folder, segment, _ = session
    copy = tmp_path / "session"
    shutil.copytree(folder, copy)
    cut = copy / segment.name
    data = segment.read_bytes()
    cut.write_bytes(data[: int(fraction * len(data))])
    return copy, cut


@pytest.mark.parametrize("fraction", [0.5, 0.75, 0.99])
def test_a_segment_cut_to_a_fraction_of_its_bytes_says_it_is_truncated_and_up_to_when_it_reads(
        session, tmp_path, capsys, fraction):
    """inspect of the file and of its folder, and compare, say "truncated" and the sim time of the last control
    step the cut file holds; the errors up to then are the whole file's, and the RMS shown is the whole file's
    over that part only (at 50 % well short of its end, not the whole segment's figure)."""
    _, _, whole = session
    copy, cut = _cut_copy(session, tmp_path, fraction)
    t_all = whole.series["/errors/position"][0]
    stats = whole.series[stats_key("/errors/position")][1]  # each block's min, max, sum of squares, steps
    end = whole.span()[1]
    back = read_recording(cut, norms_only=True)
    t = back.series["/errors/position"][0]
    upto = back.span()[1]  # the last control step of its last whole block
    assert np.array_equal(t, t_all[: len(t)])
    if fraction < 0.6:  # (the file's last third is its footer and closing scene chunk, since issue 43's rates)
        assert upto < end - 0.1  # the cut lost control steps: a figure of the whole would be wrong
    rms = float(np.sqrt(stats[: len(t), 2].sum() / stats[: len(t), 3].sum()))  # of the part's control steps
    said = f"the file is truncated; it reads up to {upto:.3f} s of sim time"
    assert main(["inspect", str(cut)]) == 0
    out = capsys.readouterr().out
    assert said in out and f"RMS position error     {rms:.6f} m" in out
    assert (f"(the run went to {end:.3f} s)" in out) == (upto < end)  # the end its index gives
    assert main(["inspect", str(copy)]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith(f"| {cut.name} |"))
    assert f"| {upto:.3f} | {1e3 * rms:.3f} |" in row and f"note        {cut.name}: " in out and said in out
    assert main(["compare", str(cut)]) == 0
    assert f"note: run00 ({cut.name}): " in (out := capsys.readouterr().out) and said in out


def test_a_whole_segment_and_its_folder_say_nothing_of_truncation(session, capsys):
    """The intact recording: no note, its index's figures in the folder's table."""
    folder, segment, whole = session
    assert main(["inspect", str(segment)]) == 0 and "truncated" not in capsys.readouterr().out
    assert main(["inspect", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "note" not in out and f"| {whole.span()[1]:.3f} |" in out


def _with_entry(session, tmp_path, entry: str):
    """A copy of the session folder whose index lists, after its segment, a second entry naming `entry`."""
    folder, _, _ = session
    copy = tmp_path / "session"
    shutil.copytree(folder, copy)
    doc = json.loads((copy / "index.json").read_text())
    doc["segments"].append(dict(doc["segments"][0], file=entry))
    (copy / "index.json").write_text(json.dumps(doc))
    return copy


@pytest.mark.parametrize("entry", ["../../../../etc/passwd", "/etc/passwd", "../outside.rrd", "sub/../../outside.rrd",
                                   "link.rrd"])
def test_an_index_entry_outside_the_session_folder_is_a_bad_index(session, tmp_path, capsys, entry):
    """An absolute path, a `..` or a symlink leading out of the folder (to a readable recording of the lab, so that
    only the check can refuse it): exit 2, one line naming the entry and the folder, no row listed."""
    _, segment, _ = session
    shutil.copy(segment, tmp_path / "outside.rrd")
    copy = _with_entry(session, tmp_path, entry)
    os.symlink(tmp_path / "outside.rrd", copy / "link.rrd")
    assert main(["inspect", str(copy)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "a bad session index" in lines[0]
    assert repr(entry) in lines[0] and f"outside the session folder {copy}" in lines[0]


def test_a_symlink_inside_the_folder_is_listed(session, tmp_path, capsys):
    """The check refuses only what leads out: a link to the folder's own segment is a row like any other."""
    _, segment, _ = session
    copy = _with_entry(session, tmp_path, "alias.rrd")
    os.symlink(segment.name, copy / "alias.rrd")
    assert main(["inspect", str(copy)]) == 0
    assert "| alias.rrd |" in capsys.readouterr().out
