import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

import opspace_lab as osl

# The suite runs the compiled step (each worker's first run loads it from numba's cache, or builds it there first:
# one build at a time, the others wait for it), and so do the commands it starts; a test of the cold start or the
# reference step chooses for itself (the `step` fixture, OPSPACE_LAB_STEP in a command's environment).
os.environ["OPSPACE_LAB_STEP"] = "compiled"

# The longest files, first: under `-n 2 --dist loadfile` a file runs whole on one worker, and the README's commands
# (about 10 min of a busy two-core machine) handed out late leave the other worker idle at the end. pytest-xdist
# hands out files in the order collected only with --no-loadscope-reorder (by default, the most tests first).
LONGEST_FIRST = ("test_readme.py", "test_viewer.py", "test_threats.py")


# The slow tier: each test here took 10 s or more of a quiet two-core machine beside the other worker (measured
# 2026-12-25, `--durations`; docs/performance.md#the-test-suite). `pytest -m "not slow and not browser"` leaves them
# out: the contributor's loop, with every module's own tests and the paper's identities in it.
SLOW = {
    "test_readme.py::test_every_documented_command_runs",  # 355-470 s: every command of the pages
    "test_build.py::test_a_cold_serve_moves_the_arm_at_once_and_takes_the_compiled_step_over",  # a cold build
    "test_build.py::test_short_commands_on_a_cold_cache_run_the_reference_step",  # 40 s: three commands, cold
    "test_threats.py::test_bound_to_every_interface_it_prints_each_address_and_a_qr_code_and_never_the_token",
    "test_threats.py::test_in_chromium_the_instructor_types_the_token_presses_drive_and_sees_the_students_qr_code",
    "test_threats.py::test_every_message_type_viser_defines_sent_by_a_watcher_leaves_the_lab_untouched",  # 21 s
    "test_threats.py::test_a_flood_of_switches_then_sigterm_leaves_index_and_files_consistent",  # 11 s
    "test_threats.py::test_markdown_in_a_refused_value_or_a_notice_is_shown_as_text_in_the_page",  # 11 s
    "test_threats.py::test_a_watchers_vote_is_a_listed_choice_of_the_open_question_at_a_bounded_rate",  # 13 s
    "test_vote.py::test_a_served_lesson_step_waits_for_the_class_votes_runs_reveals_and_records",  # 12 s
    "test_viewer.py::",  # 47-49 s each: rerun's web viewer in Chromium
    "test_class_recordings.py::test_the_compare_view_at_1366x768_shows_each_controller_in_its_plot_and_colour",  # 60 s
    "test_class_recordings.py::test_the_default_budget_holds_a_two_hour_lecture_of_eight_arms",  # 14 s at load 20
    "test_lessons.py::test_every_claim_of_every_lesson_holds",  # 24 s: every lesson's every step
    "test_own_controller.py::test_check_law_passes_example_07_with_the_numbers_of_controller_5",  # 24 s
    "test_own_controller.py::test_push_sweep_and_effects_take_a_law",  # 23 s
    "test_own_controller.py::test_check_law_shows_what_the_naive_law_lacks",  # 16 s
    "test_own_controller.py::test_run_law_names_it_in_its_result_and_recording",  # 10 s
    "test_compiled_cache.py::test_one_compile_per_install_is_shared_by_every_command",  # 21 s
    "test_segments.py::test_serve_on_a_full_disk_exits_0_on_sigterm",  # 19 s
    "test_segments.py::test_a_disk_filled_by_another_program_stops_recording_and_the_file_still_reads",  # 10 s
    "test_identify.py::test_identify_cli_collect_fit_report",  # 16 s
    "test_guest.py::test_the_command_line_says_one_line_and_exits_2_for_a_load_that_hangs_or_exits",  # 13 s
    "test_guest.py::test_a_law_that_hangs_or_exits_at_its_first_call_is_refused_at_load",  # 12 s
    "test_bench.py::test_sweep_is_identical_on_a_process_pool_and_a_dask_cluster",  # 12 s
    "test_family.py::test_the_family_grid_is_identical_on_a_process_pool_and_a_dask_cluster",  # 10 s
    "test_ablate.py::test_ablate_small_the_plants_g_removes_the_static_offset",  # 12 s: 60 runs, six variants
    "test_classroom.py::test_a_watchers_refusal_is_said_in_its_one_line_and_over_its_view_for_the_notices_lifetime",
    "test_drag_push.py::test_a_50_px_drag_on_the_elbow_is_the_labs_push_and_does_what_the_readme_says",  # 8-10 s each
}


def _is_slow(item) -> bool:
    node = f"{item.path.name}::{item.originalname}"
    return any(node == s or (s.endswith("::") and node.startswith(s)) for s in SLOW)


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
    for item in items:
        if _is_slow(item):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def robot():
    return osl.load_robot()


@pytest.fixture(scope="session")
def exact(robot):
    return osl.controller_model(robot, "exact")


@pytest.fixture(params=["compiled", "reference"])
def step(request):
    """The test runs on the compiled step, then on the reference step (model.compiled.use_reference: the same
    functions as Python): what one checks, the other must pass too."""
    from opspace_lab.model import compiled
    from opspace_lab.run.step import prepare

    prepare()  # the compiled step ready first (built where the cache lacks it)
    if request.param == "reference":
        compiled.use_reference()
    try:
        yield request.param
    finally:
        compiled.use_compiled()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_state(robot, rng, speed=2.0):
    """A posture uniformly within the joint limits and a joint velocity in [-speed, speed] rad/s."""
    return rng.uniform(robot.q_min, robot.q_max), rng.uniform(-speed, speed, robot.n)


def wait_for(cond, timeout: float = 120.0, poll: float = 0.02) -> bool:
    """Poll `cond` until it holds or `timeout` [s] passes. Generous by default: on a busy machine the condition
    comes later, and a passing test returns as soon as it holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(poll)
    return bool(cond())


def kill_group(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """SIGTERM the process group `proc` leads, give it `grace` s, then SIGKILL whatever of the group is left
    (workers and grandchildren included)."""
    for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            pass


class Spawner:
    """Start subprocesses each in its own process group (session); every group is killed at teardown."""

    def __init__(self):
        self.procs: list[subprocess.Popen] = []

    def __call__(self, cmd, **kwargs) -> subprocess.Popen:
        proc = subprocess.Popen(cmd, start_new_session=True, **kwargs)
        self.procs.append(proc)
        return proc

    def run(self, cmd, timeout: float, **kwargs) -> tuple[int, str, str]:
        """Run to completion (output captured, text); on timeout the whole group is killed and the test fails."""
        proc = self(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            kill_group(proc, grace=2.0)
            out, err = proc.communicate()
            pytest.fail(f"timed out after {timeout} s: {cmd}\n{out[-2000:]}\n{err[-2000:]}")
        kill_group(proc, grace=0.0)  # the leader is done: leave nothing of its group behind
        return proc.returncode, out, err

    def cleanup(self) -> None:
        for proc in self.procs:
            kill_group(proc)
            for pipe in (proc.stdin, proc.stdout, proc.stderr):
                if pipe is not None:
                    pipe.close()


@pytest.fixture
def spawn():
    """`spawn(cmd, ...)` is subprocess.Popen in a new process group; `spawn.run(cmd, timeout)` runs one to the end.
    Whatever they started is killed with its children when the test ends, passed or failed."""
    spawner = Spawner()
    yield spawner
    spawner.cleanup()


class LineReader:
    """Collects a text pipe's lines in a thread, so that waiting for a line never blocks past its timeout."""

    def __init__(self, pipe):
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(pipe,), daemon=True)
        self._thread.start()

    def _read(self, pipe):
        for line in pipe:
            self.lines.append(line)

    def wait_for(self, text: str, timeout: float = 120.0) -> str | None:
        found = wait_for(lambda: any(text in line for line in self.lines), timeout)
        return next((line for line in self.lines if text in line), None) if found else None

    def text(self) -> str:
        return "".join(self.lines)
