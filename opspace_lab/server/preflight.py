"""What `serve` checks before it opens anything, each an error that names the value and what is allowed (the
command line exits 2 with it): the instructor token, the --allow-origin values, the address and port it binds."""

from __future__ import annotations

import errno
import socket
from urllib.parse import urlsplit

from .gate import MIN_TOKEN


def check_token(token) -> str | None:
    """None (no instructor mode) or a token of at least MIN_TOKEN characters; an empty one (an unset variable
    expanded: `--token "$T"`) is refused rather than turning instructor mode off. The token is never echoed."""
    if token is None:
        return None
    if not isinstance(token, str) or len(token.strip()) == 0:
        raise ValueError("--token is empty (an unset variable?): give a token of at least "
                         f"{MIN_TOKEN} characters, or leave --token and OPSPACE_LAB_TOKEN out to let every "
                         "browser drive")
    if len(token) < MIN_TOKEN:
        raise ValueError(f"--token is {len(token)} characters long; at least {MIN_TOKEN} are needed (a short one "
                         "is guessed: each browser gets one try a second)")
    return token


def check_origins(origins) -> tuple[str, ...]:
    """--allow-origin values: each scheme://host[:port] of a web page (http or https, nothing after the port)."""
    out = []
    for origin in origins:
        try:
            parts = urlsplit(origin)
            ok = (parts.scheme in ("http", "https") and bool(parts.hostname) and parts.path in ("", "/")
                  and not parts.query and not parts.fragment and not parts.username)
            parts.port  # noqa: B018 (raises on a bad port)
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"--allow-origin {origin!r} is not an origin; allowed: scheme://host[:port], e.g. "
                             "http://lecture.example:9000 (http or https, no path)")
        out.append(origin.rstrip("/"))
    return tuple(out)


def check_bind(host: str, port: int) -> None:
    """That `host` names an address of this machine and `port` can be listened on there (a busy port is left to
    the server, which takes the next free one); else a ValueError with the reason, at once."""
    try:
        found = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as err:
        raise ValueError(f"--host {host!r} cannot be resolved ({getattr(err, 'strerror', None) or err}); give an "
                         "address of this machine (ip addr shows them), 127.0.0.1 or 0.0.0.0") from None
    for family, kind, proto, _, address in found:
        with socket.socket(family, kind, proto) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(address)
            except OSError as err:
                if err.errno == errno.EADDRINUSE:
                    continue
                raise ValueError(f"--host {host!r}: cannot listen on {address[0]} port {port} ({err.strerror}); "
                                 "give an address of this machine (ip addr shows them), 127.0.0.1 or 0.0.0.0"
                                 ) from None
