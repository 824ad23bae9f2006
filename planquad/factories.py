"""User code named in a scenario: "package.module:name" imported, with one-line errors.

A scenario may name a controller or a trajectory by its factory
(`controller: {type: python, factory: "my_pkg.laws:make"}`). Reading such a
scenario, and replaying its log, imports that module and runs its code: a
scenario from someone else that names a module is code from someone else
(docs/api.md, "Trust"). Nothing here runs at `import planquad`.
"""

from __future__ import annotations

import importlib
import re
import sys

from planquad.errors import ScenarioError

PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


def is_factory_path(text: str) -> bool:
    """Whether `text` reads "module.path:attribute.path"."""
    return isinstance(text, str) and PATTERN.fullmatch(text) is not None


def load_factory(path: str, *, field: str, cwd_importable: bool = True):
    """The object `path` ("module:qualname") names; ScenarioError (exit 2) naming `field` and the
    reason when the module does not import or lacks the name. `cwd_importable`: the current
    folder is searched too (as `python -m` would), so `examples.cascaded:make` works from the
    repository root."""
    if not is_factory_path(path):
        raise ScenarioError(f"{field}: expected a factory 'package.module:name', got {path!r}")
    module_name, _, qualname = path.partition(":")
    added = cwd_importable and "" not in sys.path
    if added:
        sys.path.insert(0, "")
    try:
        module = importlib.import_module(module_name)
    except Exception as error:   # the user's module: ImportError, SyntaxError, anything it raises
        raise ScenarioError(f"{field}: cannot import {module_name!r} for {path!r} "
                            f"({type(error).__name__}: {error}); make it importable (pip install it, "
                            f"or run from the folder that holds it)") from None
    finally:
        if added:
            sys.path.remove("")
    target = module
    for part in qualname.split("."):
        if not hasattr(target, part):
            raise ScenarioError(f"{field}: {module_name!r} has no {qualname!r} (from {path!r})")
        target = getattr(target, part)
    if not callable(target):
        raise ScenarioError(f"{field}: {path!r} is a {type(target).__name__}, expected a callable factory")
    return target
