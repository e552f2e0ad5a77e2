"""What `serve` checks before it opens anything, each an error that names the value and what is allowed (the
command line exits 2 with it): the instructor token (and where it is read from: a file, a prompt), the
--allow-origin values, the address and port it binds."""

from __future__ import annotations

import errno
import getpass
import os
import socket
import stat
import sys
import warnings
from urllib.parse import urlsplit

from .gate import MIN_TOKEN

MAX_TOKEN_LINE = 4096  # characters of --token-file's first line read at most (a token is a line, not a file)


def check_token(token, source: str = "--token") -> str | None:
    """None (no instructor mode) or a token of at least MIN_TOKEN characters; an empty one (an unset variable
    expanded: `--token "$T"`) is refused rather than turning instructor mode off. `source` names where it came
    from in the error (--token, $OPSPACE_LAB_TOKEN, the file of --token-file); the token is never echoed."""
    if token is None:
        return None
    if not isinstance(token, str) or len(token.strip()) == 0:
        raise ValueError(f"{source} is empty (an unset variable?): give a token of at least {MIN_TOKEN} characters, "
                         "or leave out --token, --token-file, --token-prompt and OPSPACE_LAB_TOKEN to let every "
                         "browser drive")
    if len(token) < MIN_TOKEN:
        raise ValueError(f"{source} is {len(token)} characters long; at least {MIN_TOKEN} are needed (a short one "
                         "is guessed: each browser gets one try a second)")
    return token


def token_from_file(path) -> tuple[str, str | None]:
    """--token-file PATH: its first line, stripped (at most MAX_TOKEN_LINE characters are read), and a warning
    where other users of the machine can read or change the file (None where they cannot). A file that is missing,
    unreadable, not text or with an empty first line is a ValueError naming the path, never its content."""
    try:
        with open(path, encoding="utf-8") as f:
            mode = os.fstat(f.fileno()).st_mode
            token = f.readline(MAX_TOKEN_LINE).strip()
    except OSError as err:
        raise ValueError(f"--token-file {str(path)!r} cannot be read ({err.strerror or type(err).__name__})") from None
    except UnicodeDecodeError:
        raise ValueError(f"--token-file {str(path)!r} is not UTF-8 text") from None
    if not token:
        raise ValueError(f"--token-file {str(path)!r}: its first line is empty; write the token (at least "
                         f"{MIN_TOKEN} characters) on it")
    warning = None
    if stat.S_ISREG(mode) and mode & 0o066:
        warning = (f"opspace-lab: warning: --token-file {str(path)!r} can be read or changed by other users of "
                   f"this machine (mode {stat.S_IMODE(mode):03o}): chmod 600 it")
    return token, warning


def token_from_prompt(stdin=None, ask=None) -> str:
    """--token-prompt: the token typed twice at a prompt that does not echo it (getpass), stripped. Without a
    terminal on stdin (a pipe, /dev/null, a service) a ValueError saying so: getpass would fall back to reading
    the token with echo, or wait on a terminal nobody watches."""
    stdin = sys.stdin if stdin is None else stdin
    if stdin is None or not stdin.isatty():
        raise ValueError("--token-prompt reads the token from a terminal, without echo, and stdin is not one: give "
                         "the token in OPSPACE_LAB_TOKEN or in a file (--token-file PATH)")
    ask = ask or getpass.getpass
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", getpass.GetPassWarning)  # its fallback would read with echo
            first = ask("Instructor token (not shown): ").strip()
            again = ask("The same token again: ").strip()
    except getpass.GetPassWarning:
        raise ValueError("--token-prompt: the terminal's echo cannot be turned off; give the token in "
                         "OPSPACE_LAB_TOKEN or in a file (--token-file PATH)") from None
    except (EOFError, KeyboardInterrupt):
        raise ValueError("--token-prompt: no token was typed (end of input or Ctrl-C); nothing was started") from None
    if not first:
        raise ValueError(f"--token-prompt: an empty token was typed; type one of at least {MIN_TOKEN} characters")
    if first != again:
        raise ValueError("--token-prompt: the two tokens typed differ; nothing was started")
    return first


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
