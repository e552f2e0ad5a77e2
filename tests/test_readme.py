"""The README's set-up commands are the ones CI and users run."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    test_cmd = next(line for line in ci if "pytest" in line)
    assert test_cmd in readme.splitlines()


def test_readme_main_command_starts_the_lab():
    readme = (ROOT / "README.md").read_text()
    assert any(line.startswith("python3 -m venv .venv") and "opspace-lab " in line for line in readme.splitlines())
