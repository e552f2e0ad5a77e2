"""serve's instructor token (issue 42, item 5): from $OPSPACE_LAB_TOKEN, a file (--token-file PATH: its first line)
or a prompt that does not echo (--token-prompt), one of them; --token T still works and warns that the process
list shows it. The token is never printed: not in a warning, an error or anything serve writes."""

import io
import os
import pty
import select
import signal
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout

import pytest

from opspace_lab.cli import TOKEN_ON_COMMAND_LINE, build_parser, main, serve_token
from opspace_lab.server.preflight import token_from_prompt
from tests.conftest import LineReader, wait_for
from tests.support import free_port

TOKEN = "lecture-7-secret"


def _args(*argv):
    return build_parser().parse_args(["serve", *argv])


def _token_file(tmp_path, text: str, mode: int = 0o600):
    path = tmp_path / "token.txt"
    path.write_text(text)
    path.chmod(mode)
    return path


def _serve_exit(*argv, env=None) -> tuple[int, str]:
    """main(["serve", ...]) in this process for a refused invocation (nothing starts): its status and stderr."""
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        try:
            code = main(["serve", *argv])
        except SystemExit as stop:
            code = stop.code
    return code, err.getvalue()


def test_the_token_file_s_first_line_stripped_is_the_token_and_a_private_file_warns_of_nothing(tmp_path, capsys):
    path = _token_file(tmp_path, f"  {TOKEN} \nsecond line\n")
    assert serve_token(_args("--token-file", str(path)), environ={}) == TOKEN
    assert capsys.readouterr().err == ""


def test_a_token_file_other_users_can_read_is_taken_with_a_warning_naming_it_not_the_token(tmp_path, capsys):
    path = _token_file(tmp_path, TOKEN + "\n", mode=0o644)
    assert serve_token(_args("--token-file", str(path)), environ={}) == TOKEN
    err = capsys.readouterr().err
    assert str(path) in err and "644" in err and "chmod 600" in err and TOKEN not in err


@pytest.mark.parametrize("content", [None, "", "\n\nsecond-line-token\n", b"\xff\xfe" + TOKEN.encode(), "folder"])
def test_a_missing_empty_unreadable_or_non_text_token_file_is_one_line_naming_it_exit_2(tmp_path, content):
    path = tmp_path / "token.txt"
    if content == "folder":
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    code, err = _serve_exit("--token-file", str(path))
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and str(path) in lines[0] and "Traceback" not in err, err
    assert TOKEN not in err and "second-line-token" not in err


def test_a_short_token_in_a_file_is_refused_naming_the_file_and_its_length_never_its_text(tmp_path):
    path = _token_file(tmp_path, "abc12\n")
    code, err = _serve_exit("--token-file", str(path))
    assert code == 2 and str(path) in err and "5 characters" in err and "abc12" not in err, err


def test_token_on_the_command_line_still_works_and_warns_of_the_process_list_and_the_three_alternatives(capsys):
    assert serve_token(_args("--token", TOKEN), environ={}) == TOKEN
    err = capsys.readouterr().err
    assert err.strip() == TOKEN_ON_COMMAND_LINE and TOKEN not in err
    for alternative in ("process list", "OPSPACE_LAB_TOKEN", "--token-file", "--token-prompt"):
        assert alternative in err


def test_a_bad_token_on_the_command_line_is_one_line_without_the_warning():
    code, err = _serve_exit("--token", "short")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--token is 5 characters" in err, err


def test_the_environment_gives_the_token_when_no_option_does_and_an_empty_one_is_refused(capsys):
    assert serve_token(_args(), environ={"OPSPACE_LAB_TOKEN": TOKEN}) == TOKEN
    assert serve_token(_args(), environ={}) is None  # no instructor mode: every browser drives
    assert capsys.readouterr().err == ""
    with pytest.raises(ValueError, match=r"\$OPSPACE_LAB_TOKEN is empty"):
        serve_token(_args(), environ={"OPSPACE_LAB_TOKEN": ""})


def test_an_option_is_taken_over_the_environment(tmp_path):
    path = _token_file(tmp_path, TOKEN + "\n")
    assert serve_token(_args("--token-file", str(path)), environ={"OPSPACE_LAB_TOKEN": "another-token"}) == TOKEN


@pytest.mark.parametrize("pair", [("--token", TOKEN, "--token-file", "t.txt"), ("--token-file", "t.txt",
                                                                                "--token-prompt"),
                                  ("--token", TOKEN, "--token-prompt")])
def test_two_token_options_are_one_line_naming_both_exit_2(pair):
    code, err = _serve_exit(*pair)
    lines = err.strip().splitlines()
    flags = [a for a in pair if a.startswith("--")]
    assert code == 2 and len(lines) == 1 and all(f in lines[0] for f in flags) and "not allowed" in lines[0], err
    assert TOKEN not in err


def test_token_prompt_without_a_terminal_on_stdin_is_one_line_exit_2(monkeypatch):
    monkeypatch.setattr(sys, "stdin", io.StringIO(TOKEN + "\n"))  # a pipe: getpass would read it with echo
    code, err = _serve_exit("--token-prompt")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--token-prompt" in err and "terminal" in err, err


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_token_prompt_asks_twice_and_refuses_two_different_or_empty_tokens():
    typed = iter([f" {TOKEN} ", TOKEN])
    assert token_from_prompt(_Terminal(), ask=lambda prompt: next(typed)) == TOKEN
    answers = iter([TOKEN, TOKEN + "x"])
    with pytest.raises(ValueError, match="differ"):
        token_from_prompt(_Terminal(), ask=lambda prompt: next(answers))
    with pytest.raises(ValueError, match="empty"):
        token_from_prompt(_Terminal(), ask=lambda prompt: "")

    def eof(prompt):
        raise EOFError

    with pytest.raises(ValueError, match="no token was typed"):
        token_from_prompt(_Terminal(), ask=eof)


class _Screen:
    """What a pty's master side shows, read as it comes."""

    def __init__(self, fd: int):
        self.fd, self.seen = fd, b""

    def _more(self) -> None:
        if select.select([self.fd], [], [], 0.05)[0]:
            try:
                self.seen += os.read(self.fd, 4096)
            except OSError:  # the terminal's other side is closed (EIO)
                pass

    def wait_for(self, text: bytes, timeout: float = 60.0) -> bool:
        return wait_for(lambda: self._more() or text in self.seen, timeout)


def test_token_prompt_on_a_terminal_does_not_echo_what_is_typed(spawn):
    """The prompt in a process whose stdin is a terminal (a pty; no controlling terminal of its own): the token
    typed twice is taken, and the terminal shows the prompts but never the token."""
    master, slave = pty.openpty()
    code = "from opspace_lab.server.preflight import token_from_prompt; print('length', len(token_from_prompt()))"
    proc = spawn([sys.executable, "-c", code], stdin=slave, stdout=slave, stderr=slave)
    os.close(slave)
    screen = _Screen(master)
    try:
        assert screen.wait_for(b"(not shown): "), screen.seen
        os.write(master, TOKEN.encode() + b"\n")
        assert screen.wait_for(b"again: "), screen.seen
        os.write(master, TOKEN.encode() + b"\n")
        assert screen.wait_for(f"length {len(TOKEN)}".encode()), screen.seen
        assert proc.wait(60) == 0
    finally:
        os.close(master)
    assert TOKEN.encode() not in screen.seen


def test_serve_takes_the_token_file_and_never_prints_the_token(spawn, tmp_path):
    """serve --token-file PATH in a process: the instructor's line says the token is in force (printed only with
    one), and neither its stdout nor its stderr holds the token, up to its exit on SIGTERM."""
    path = _token_file(tmp_path, TOKEN + "\n")
    proc = spawn([sys.executable, "-m", "opspace_lab", "serve", "--port", str(free_port()), "--no-record",
                  "--token-file", str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                 stdin=subprocess.DEVNULL, env={k: v for k, v in os.environ.items() if k != "OPSPACE_LAB_TOKEN"})
    out, err = LineReader(proc.stdout), LineReader(proc.stderr)
    assert out.wait_for("instructor: open the lab's URL", timeout=300), out.text() + err.text()
    proc.send_signal(signal.SIGTERM)
    proc.wait(60)
    for reader in (out, err):
        reader._thread.join(30)  # the pipes read to their end
    assert TOKEN not in out.text() and TOKEN not in err.text()
    assert "warning" not in err.text()  # a private file, not on the command line: nothing to warn of
