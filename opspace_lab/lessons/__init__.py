"""lessons: the paper taught in scripted steps (issue 26). Each lesson is data (catalog.py: steps that set the lab,
actions at sim times, the question for the class, what to look at, and claims with a number the lab measures),
run headless on the live lab's own Lab (runner.py: `opspace-lab lesson run NAME`), and written out as the
lecturer's guide (guide.py: docs/lessons.md, generated).
May import: everything below it, server included (a lesson runs on the server's Lab). Only cli imports it.
"""

from .catalog import LESSONS, get_lesson

__all__ = ["LESSONS", "get_lesson"]
