"""The Dockerfile (no Docker engine here): its entry point, port, user and paths match the CLI."""

import json
import re
from pathlib import Path

from opspace_lab.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent


def _instructions():
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_entrypoint_is_a_valid_serve_command_on_the_exposed_port_and_volume():
    ins = _instructions()
    entry = json.loads(next(rest for word, rest in ins if word == "ENTRYPOINT"))
    assert entry[0] == "opspace-lab"
    args = build_parser().parse_args(entry[1:])  # the CLI accepts it as written
    assert args.command == "serve" and args.host == "0.0.0.0"
    assert str(args.port) in [rest for word, rest in ins if word == "EXPOSE"][0].split()
    volume = json.loads(next(rest for word, rest in ins if word == "VOLUME"))
    assert volume == ["/data/recordings"] and args.recordings == "/data/recordings"


def test_small_base_non_root_and_what_the_package_needs():
    ins = _instructions()
    assert re.fullmatch(r"python:3\.11-slim", next(rest for word, rest in ins if word == "FROM"))
    user = [rest for word, rest in ins if word == "USER"]
    assert user and user[-1] not in ("root", "0")
    copied = " ".join(rest for word, rest in ins if word == "COPY")
    for needed in ("pyproject.toml", "opspace_lab", "robots"):  # the package reads its MJCF from robots/
        assert needed in copied
    run = " ".join(rest for word, rest in ins if word == "RUN")
    assert "pip install" in run and "apt-get" not in run and "gcc" not in run
