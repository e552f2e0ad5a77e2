"""The README and docs/: the README's set-up lines are CI's, the generated references are the code's, every command
and Python block in them runs, and every relative link points to a file (and a heading) that exists."""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from opspace_lab.cli import reference_markdown
from tests.conftest import LineReader, kill_group

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
BIN = Path(sys.executable).parent
README_MAX_LINES = 150  # a lecturer reads it in five minutes; the rest is in docs/

# The docs in reading order (docs/README.md's), then any other page: their commands run in this order, after the
# README's (a page's commands may need the files its earlier commands wrote).
DOCS_ORDER = ("lab", "controllers", "own-controller", "results", "recordings", "identification", "performance",
              "architecture", "cli", "deployment", "README")


def doc_pages() -> list[Path]:
    pages = sorted((ROOT / "docs").glob("*.md"))
    rank = {name: i for i, name in enumerate(DOCS_ORDER)}
    return sorted(pages, key=lambda p: (rank.get(p.stem, len(rank)), p.name))


def documents() -> list[Path]:
    """The files whose commands and Python blocks run: README.md, then docs/*.md."""
    return [ROOT / "README.md", *doc_pages()]


# Commands a page shows in a `sh no-run` block, which the test does not run, each with the reason. A command in
# such a block must be listed here (test_no_run_commands_are_the_listed_ones), and nothing else may be.
NO_RUN = {
    "python -m opspace_lab.perf live --arms 8 --browsers 1 3 --seconds 30 --browser-priority chromium":
        "the measurement above it (which runs) with the pages at Chromium's own priority: one option more",
    "opspace-lab check-law examples/08_naive_law.py:NaiveJacobianTranspose":
        "exits 1 by design (its card has FAILs); tests/test_own_controller.py runs it and reads the card",
    "python -m opspace_lab.perf flood --busy 4":
        "the measurement above it (which runs) beside four busy loops; tests/test_one_laptop.py runs flood(busy=4)",
    ".venv/bin/python -m tests.mutants --out /tmp/mutants && .venv/bin/python -m tests.mutants --report /tmp/mutants":
        "31 mutants, each compiling the laws afresh in its own clone: 2-3 hours on two busy cores "
        "(docs/mutations.md); tests/test_mutation_list.py checks that every mutant applies to the sources",
}


def marked(text: str, name: str) -> str:
    """The text between `<!-- name:start -->` and `<!-- name:end -->`."""
    assert f"<!-- {name}:start -->\n" in text and f"\n<!-- {name}:end -->" in text, name
    return text.split(f"<!-- {name}:start -->\n", 1)[1].split(f"\n<!-- {name}:end -->", 1)[0]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    test_cmd = next(line for line in ci if "pytest" in line)
    assert test_cmd in README.splitlines()


def test_readme_first_command_starts_the_lab():
    first = next(line for line in README.splitlines() if line.startswith("python3 -m venv .venv"))
    assert first.endswith(".venv/bin/opspace-lab serve")


def test_readme_is_the_front_door():
    """At most 150 lines, with its screenshot; what moved out is in docs/ and linked from it."""
    assert len(README.splitlines()) <= README_MAX_LINES, len(README.splitlines())
    assert "](static_scenes/screenshot_lab.png)" in README
    for page in doc_pages():
        assert f"](docs/{page.name})" in README or page.name == "README.md", f"README does not link docs/{page.name}"


def test_cli_reference_is_up_to_date():
    """Regenerate with: opspace-lab reference, between the cli-reference markers of docs/cli.md."""
    body = marked((ROOT / "docs" / "cli.md").read_text(), "cli-reference")
    assert body.strip() == reference_markdown().strip()


def test_controller_gains_table_is_the_catalog_s():
    """docs/controllers.md's gains table is control.catalog.table_markdown(), between the controller-gains
    markers: the controllers' one registration, not a copy."""
    from opspace_lab.control.catalog import table_markdown

    body = marked((ROOT / "docs" / "controllers.md").read_text(), "controller-gains")
    assert body.strip() == table_markdown().strip()


def commands_in(text: str) -> list[str]:
    """The commands a page gives: the lines of its sh blocks that call the lab, and the inline commands (with
    options, or `python -m opspace_lab...`), in the page's order, comments dropped."""
    cmds = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith(("opspace-lab ", "python -m opspace_lab")):
                cmds.append(line)
    for span in re.findall(r"`((?:opspace-lab|python -m opspace_lab)[^`]*)`", text):
        if ("[" not in span and " / " not in span and "\n" not in span and (" --" in span or span.startswith("python -m"))
                and span not in cmds):
            cmds.append(span)
    return cmds


def documented_commands() -> list[str]:
    """Every command of README.md and docs/*.md, each once, in the documents' order."""
    cmds = []
    for path in documents():
        cmds += [c for c in commands_in(path.read_text()) if c not in cmds]
    return cmds


def no_run_commands() -> set[str]:
    found = set()
    for path in documents():
        for block in re.findall(r"```sh no-run\n(.*?)```", path.read_text(), flags=re.S):
            found |= {line.split("  #")[0].strip() for line in block.splitlines() if line.strip()}
    return found


def test_no_run_commands_are_the_listed_ones():
    """A command is left unrun only where the test says so: every `sh no-run` line is in NO_RUN, with a reason,
    and every NO_RUN entry is still shown (and not also run)."""
    assert no_run_commands() == set(NO_RUN)
    assert all(reason for reason in NO_RUN.values())
    assert not set(NO_RUN) & set(documented_commands())


def test_the_docs_give_the_commands_we_expect():
    cmds = documented_commands()
    for needed in ("opspace-lab serve --controllers", "opspace-lab serve --host 0.0.0.0 --token",
                   "opspace-lab bench --preset sarcos", "opspace-lab push", "opspace-lab sweep", "opspace-lab run",
                   "opspace-lab effects", "opspace-lab fit-preset", "opspace-lab inspect", "opspace-lab compare",
                   "opspace-lab identify collect", "opspace-lab identify fit", "opspace-lab identify report",
                   "opspace-lab export-scene", "opspace-lab bench --perf", "python -m opspace_lab.perf live",
                   "python -m opspace_lab.perf load", "python -m opspace_lab.perf soak", "opspace-lab check-law",
                   "opspace-lab serve --controllers 5 --law", "opspace-lab run --law", "opspace-lab bench --perf --law"):
        assert any(c.startswith(needed) for c in cmds), needed


# The smallest arguments that exercise each command: at most 2 tasks x 2 controllers x 1 seed, 2 values of a
# sweep, 10 s of excitation, 50 postures, 1 browser for 2 s after 2 s. The full grids are benchmarks (docs), not tests.
SMALL = {
    "opspace-lab serve": {"--host": ["127.0.0.1"]},  # the lecture example binds every interface; here, loopback
    "opspace-lab bench": {"--tasks": ["step", "figure8_slow"], "--controllers": ["2", "5"], "--seeds": ["0"]},
    "opspace-lab ablate": {"--tasks": ["step"], "--controllers": ["4", "5"], "--seeds": ["0"], "--duration": ["1"]},
    "opspace-lab push": {"--controllers": ["5", "7"]},
    "opspace-lab fit-preset": {"--levels": ["0.1", "0.15"], "--controllers": ["1", "7"], "--no-held-out": []},
    "opspace-lab effects": {"--effects": ["torque_bias"], "--levels": ["0", "0.1"], "--controllers": ["1", "7"]},
    "opspace-lab sweep": {"--values": 2, "--controllers": 2, "--tasks": 1, "--seeds": ["0"]},
    "opspace-lab identify collect": {"--duration": ["10"]},
    "python -m opspace_lab.perf soak": {"--minutes": ["0.1"]},
    "python -m opspace_lab.perf recordings": {"--runs": ["3"]},
    "python -m opspace_lab.perf readers": {"--minutes": ["1"]},
    "python -m opspace_lab.perf class": {"--minutes": ["0.2"], "--repeats": ["1"]},
    "opspace-lab identify report": {"--tasks": 1, "--controllers": 2, "--postures": ["50"]},
    "python -m opspace_lab.perf live": {"--browsers": ["1"], "--seconds": ["2"], "--warmup": ["2"]},
    "python -m opspace_lab.perf load": {"--clients": ["3"], "--seconds": ["2"]},
    "python -m opspace_lab.perf flood": {"--seconds": ["1"]},
    "python -m opspace_lab.perf churn": {"--clients": ["3"], "--seconds": ["2"]},
    "python -m opspace_lab.perf": {"--repeats": ["1"]},
}


def shrink(cmd: str) -> str:
    """`cmd` with the SMALL arguments: a list replaces the option's values, a number keeps that many of the
    command's own (or as many of the list's defaults). `bench --perf` and the single runs are small already."""
    rule = next((v for k, v in SMALL.items() if cmd == k or cmd.startswith(k + " ")), None)
    if rule is None or "--perf" in cmd.split():
        return cmd
    tokens = shlex.split(cmd)
    for opt, small in rule.items():
        if opt in tokens:
            i = tokens.index(opt)
            j = i + 1
            while j < len(tokens) and not tokens[j].startswith("-"):
                j += 1
            values = tokens[i + 1:j] if isinstance(small, int) else small
            tokens[i + 1:j] = values[:small] if isinstance(small, int) else values
        elif not isinstance(small, int):
            tokens += [opt, *small]
    return shlex.join(tokens)


def test_shrink_keeps_the_command_and_cuts_its_grid():
    assert shrink("opspace-lab bench --preset sarcos --json b.json") == (
        "opspace-lab bench --preset sarcos --json b.json --tasks step figure8_slow --controllers 2 5 --seeds 0")
    assert shrink("opspace-lab sweep --param Kp --values 25 50 100 --tasks step --controllers 6 --dask A") == (
        "opspace-lab sweep --param Kp --values 25 50 --tasks step --controllers 6 --dask A --seeds 0")
    assert shrink("opspace-lab bench --perf") == "opspace-lab bench --perf"
    assert shrink("python -m opspace_lab.perf live") == (
        "python -m opspace_lab.perf live --browsers 1 --seconds 2 --warmup 2")


def test_commands_are_found_by_the_rules():
    """Which lines count: sh blocks' lab commands (comments dropped), inline commands with options; not the
    set-up lines, not a command with placeholders ([...], a / b), not a `sh no-run` block, not a text block."""
    page = ("```sh\npython3 -m venv .venv && .venv/bin/opspace-lab serve\nopspace-lab run --task step   # one\n```\n"
            "```sh no-run\nopspace-lab bench --preset sarcos\n```\n```text\nopspace-lab push\n```\n"
            "Inline: `opspace-lab inspect x.rrd`, `opspace-lab run --from REC.rrd@T [--task T]`, "
            "`opspace-lab push --plot p.png`, `python -m opspace_lab --help`, `opspace-lab a / b --c`.")
    assert commands_in(page) == ["opspace-lab run --task step", "opspace-lab push --plot p.png",
                                 "python -m opspace_lab --help"]


@pytest.fixture(scope="module")
def dask_address():
    """The docs' Dask example names tcp://127.0.0.1:8786: a local cluster stands in for it."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_every_documented_command_runs(tmp_path, dask_address, spawn):
    """Each command of README.md and docs/*.md, in their order and with the smallest arguments that exercise it,
    exits 0; `serve` starts serving and stops on SIGTERM. Each runs in its own process group, killed with its
    workers on a failure or a timeout."""
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    (tmp_path / "static_scenes").mkdir()
    (tmp_path / "examples").symlink_to(ROOT / "examples")  # the pages' laws (--law examples/...), as from the root
    done = set()
    for cmd in documented_commands():
        if cmd.startswith("python -m opspace_lab.perf live") and not shutil.which("/usr/bin/chromium"):
            if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
                raise AssertionError(f"{cmd} needs /usr/bin/chromium")
            continue
        if shrink(cmd) in done:  # two pages give the same command (at its small arguments): run it once
            continue
        done.add(shrink(cmd))
        cmd = shrink(cmd).replace("tcp://127.0.0.1:8786", dask_address)
        cmd = cmd.replace("python -m", f"{shlex.quote(sys.executable)} -m")
        if cmd.startswith("opspace-lab serve"):
            proc = spawn(cmd, shell=True, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
            out = LineReader(proc.stdout)
            line = out.wait_for("serving at", timeout=300)
            kill_group(proc)
            assert line is not None, f"{cmd}\n{out.text()[-2000:]}"
            continue
        code, stdout, stderr = spawn.run(cmd, timeout=900, shell=True, cwd=tmp_path, env=env)
        assert code == 0, f"{cmd}\n{stdout[-2000:]}\n{stderr[-2000:]}"
    assert list((tmp_path / "recordings").glob("*_step_c6_ideal.rrd"))
    assert (tmp_path / "bench.png").exists() and (tmp_path / "push.png").exists() and (tmp_path / "map.png").exists()
    assert (tmp_path / "static_scenes" / "star_fast_high_c6.html").exists()
    assert (tmp_path / "identified" / "consistent.txt").exists()


def python_blocks() -> list[tuple[str, str]]:
    return [(path.relative_to(ROOT).as_posix(), block) for path in documents()
            for block in re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)]


BLOCKS = python_blocks()


def test_the_readme_shows_python():
    assert any(name == "README.md" for name, _ in BLOCKS)


@pytest.mark.parametrize("name, code", BLOCKS, ids=[f"{name}-{i}" for i, (name, _) in enumerate(BLOCKS)])
def test_every_python_block_runs(name, code, tmp_path, spawn):
    """Each ```python block of README.md and docs/*.md runs as a script in a fresh folder and exits 0."""
    script = tmp_path / "snippet.py"
    script.write_text(code)
    env = dict(os.environ, MPLBACKEND="Agg")
    rc, out, err = spawn.run([sys.executable, str(script)], timeout=600, cwd=tmp_path, env=env)
    assert rc == 0, f"{name}:\n{code}\n{out[-2000:]}\n{err[-2000:]}"


# --- links ---------------------------------------------------------------------------------------------------------

LINKED = ("README.md", "CONTRIBUTING.md", "CHANGELOG.md", "docs/*.md")


def prose(text: str) -> str:
    """The text without its fenced code blocks (a usage line's [--opt] (...) is not a link)."""
    return re.sub(r"^ *```.*?^ *```", "", text, flags=re.S | re.M)


def anchors(path: Path) -> set[str]:
    """GitHub's anchors for a Markdown file's headings: lower case, punctuation dropped, spaces to hyphens, a
    repeated one numbered."""
    seen: dict[str, int] = {}
    out = set()
    for title in re.findall(r"^#{1,6} +(.+?) *#*$", prose(path.read_text()), flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", title.lower().replace("`", "")).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def relative_links() -> list[tuple[Path, str]]:
    files = sorted({p for pattern in LINKED for p in ROOT.glob(pattern)})
    return [(path, target) for path in files
            for target in re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", prose(path.read_text()))
            if not re.match(r"[a-z][a-z0-9+.-]*:", target)]  # http:, https:, mailto: are not checked here


def test_anchors_follow_github():
    page = ROOT / "docs" / "results.md"
    assert "presets-what-makes-the-simulated-arm-differ-from-its-model" in anchors(page)
    assert "a-fitted-preset-sarcos_fit-and-what-held-out-tasks-say" in anchors(page)
    assert "opspace-lab-serve" in anchors(ROOT / "docs" / "cli.md")


def test_relative_links_point_to_existing_files_and_headings():
    """Every relative link of README.md, CONTRIBUTING.md, CHANGELOG.md and docs/*.md names a file that exists,
    and a #heading of a Markdown file that the file has."""
    links = relative_links()
    assert len(links) > 50, len(links)  # the check sees the links (the pages link each other throughout)
    broken = []
    for path, target in links:
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            broken.append(f"{path.relative_to(ROOT)}: {target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{path.relative_to(ROOT)}: {target} (no such heading)")
    assert not broken, "\n".join(broken)
