"""The live lab's own laws: the laws the operator loaded with `serve --law FILE.py:ClassName`, by their tags.

An arm's controller is a built-in's number (control.catalog) or a loaded law's tag "law:ClassName"
(control.external). A tag stands for a file only through the lab's table of loaded laws (`LawTable`), made from the
command line: a value from a browser is a dropdown choice among the built-ins and those tags (server.controls), never
a path, so no browser can make the lab open a file. A law arm whose law fails again right after its reset runs
FALLBACK instead.
"""

from __future__ import annotations

from ..control.catalog import CONTROLLERS, controller_info
from ..control.external import LawSpec, controller_key, display, is_law, law_label, short_name, tag_of

MAX_ARMS = 8  # arms side by side at most
FALLBACK = 5  # what a law arm runs after its law failed twice in a row (the paper's recommendation, Section 7)



def parse_controllers(values) -> tuple:
    """`serve --controllers`: the catalog's numbers (or names) and the laws of `serve --law`
    (control.external.LawSpec), each once, at most MAX_ARMS, or "all" (every built-in of the catalog)."""
    values = [values] if isinstance(values, (int, str)) else list(values)
    keys = tuple(CONTROLLERS) if values == ["all"] else tuple(controller_key(v) for v in values)
    tags = [tag_of(k) for k in keys]
    if not keys or len(set(tags)) != len(tags) or len(keys) > MAX_ARMS:
        numbers = f"{min(CONTROLLERS)}-{max(CONTROLLERS)}"
        raise ValueError(f"--controllers takes each of {numbers} at most once (or all), and with the --law laws at "
                         f"most {MAX_ARMS} arms, got {' '.join(map(str, values))} ({len(keys)} arms)")
    return keys

class LawTable:
    """The loaded laws, tag -> LawSpec, in the order given."""

    def __init__(self, specs=()):
        self.specs: dict[str, LawSpec] = {}
        for spec in specs:
            if not isinstance(spec, LawSpec):
                raise ValueError(f"a loaded law must be a LawSpec (serve --law FILE.py:ClassName), got {spec!r}")
            if spec.tag in self.specs and self.specs[spec.tag] != spec:
                raise ValueError(f"two laws named {spec.class_name} ({self.specs[spec.tag]} and {spec}): give the "
                                 "classes different names")
            self.specs[spec.tag] = spec

    @property
    def tags(self) -> tuple[str, ...]:
        return tuple(self.specs)

    def choose(self, key):
        """A controller a command names -> what ArmSettings.controller holds (a number, or a loaded law's tag);
        ValueError for anything else (a tag not loaded, a path, an unknown name)."""
        if isinstance(key, LawSpec):
            key = key.tag
        if is_law(key):
            if key not in self.specs:
                loaded = ", ".join(self.specs) or "none (serve --law FILE.py:ClassName loads one)"
                raise ValueError(f"controller {key!r} is not a law this lab loaded; loaded: {loaded}")
            return key
        return controller_info(key).number

    def key(self, c):
        """What the Runner takes for ArmSettings.controller `c`: the number, or the law's LawSpec."""
        return self.specs[c] if is_law(c) else c

    def title(self, c) -> str:
        """'5 (Simplified acceleration ...)' or 'law:MyLaw (its docstring's first line)'."""
        return f"{c} ({law_label(self.specs[c]) if is_law(c) else CONTROLLERS[c].label})"

    def lesson(self, c) -> str:
        """The lesson panel's text (Markdown) for controller `c`."""
        if not is_law(c):
            info = CONTROLLERS[c]
            return f"**{c}: {info.label}.** {info.does}  \n*Try:* {info.tries}"
        spec = self.specs[c]
        return (f"**{short_name(c)}: {law_label(spec)}** (your law, from `{spec}`)  \n*Try:* push the elbow and "
                "compare with the arms beside it; `opspace-lab check-law` grades it.")


__all__ = ["FALLBACK", "LawTable", "display", "is_law"]
