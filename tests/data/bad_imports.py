"""A law file that misbehaves at import, as BAD_IMPORT says (tests/test_guest.py)."""

import os
import sys

how = os.environ.get("BAD_IMPORT", "")
if how == "loop":
    while True:
        pass
elif how == "exit":
    sys.exit(3)
elif how == "interrupt":
    raise KeyboardInterrupt
elif how == "base":
    class Odd(BaseException):
        pass

    raise Odd("not an Exception")
elif how == "quit":
    os._exit(9)


class Law:
    def command(self, s):
        return s.h
