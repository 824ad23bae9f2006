"""A user's Python object in a scenario: what its text records, and whether a log can rebuild it.

A scenario's trajectory or controller may be an object the user made in Python
(`scenario.replace(trajectory=RoundedSquare())`, `planquad.fly(s, MyPID(s))`), of no
registered kind, with no `__eq__` and no module file. Its text cannot hold the object,
so it records what planquad can say about it, and the Scenario carries the object:

- a **factory** block, `{type: python, factory: "module:Class", params: {...}}`, where the
  object's class is marked `@planquad.factory`, importable by that name, and its
  `params` (a dict) rebuild it (`Class(**params)` for a trajectory,
  `Class(scenario, **params)` for a controller): its log re-simulates, with consent;
- otherwise an **object** block, `{type: object, class: "module:qualname",
  class_sha256: <SHA-256 of inspect.getsource(class)>, description: "..."}` (and its
  `params` where it has them, as a record): the log says what flew, and that it cannot
  be re-simulated from the file alone (`not_resimulable`).

The object is identified by identity (`is`), never by `==`: a class need not define
`__eq__`.
"""

from __future__ import annotations

import collections.abc
import hashlib
import inspect
import sys
from collections.abc import Mapping

from planquad.factories import is_factory, is_factory_path

BLOCKS = ("trajectory", "controller")
# Fields of a block that are planquad's, not the object's: editing them keeps the object.
OWN_FIELDS = {"trajectory": frozenset({"hold_end"}),
              "controller": frozenset({"sampling", "rate", "delay"})}
PLAIN = (str, int, float, bool, type(None), list, tuple, dict)
MAX_DESCRIPTION = 200


def is_object(value) -> bool:
    """Whether `value` is a Python object rather than plain YAML data (a block as a file writes it)."""
    if isinstance(value, PLAIN) or isinstance(value, Mapping):
        return False
    return not (hasattr(value, "item") and hasattr(value, "dtype"))      # numpy scalars are numbers


def class_path(cls: type) -> str:
    """"module:qualname" of a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def class_sha256(cls: type) -> str | None:
    """SHA-256 of the class's source text (inspect.getsource), None where Python has none
    (a class typed at the prompt, or built by type())."""
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        return None
    return hashlib.sha256(source.encode("utf-8")).hexdigest()


def _importable(cls: type) -> bool:
    """Whether `module:qualname` finds this very class again (not __main__, not a local class)."""
    path = class_path(cls)
    if cls.__module__ == "__main__" or not is_factory_path(path):
        return False
    target = sys.modules.get(cls.__module__)
    for part in cls.__qualname__.split("."):
        target = getattr(target, part, None)
    return target is cls


def _params(obj) -> dict | None:
    params = getattr(obj, "params", None)
    return dict(params) if isinstance(params, collections.abc.Mapping) else None


def description(obj) -> str:
    """One line naming the object: its class, its module, and that it is a Python object."""
    cls = type(obj)
    text = f"{cls.__qualname__} from {cls.__module__}, a Python object"
    return text if len(text) <= MAX_DESCRIPTION else text[:MAX_DESCRIPTION - 1] + "…"


def block_for(obj, kind: str, kept: Mapping | None = None) -> dict:
    """The `trajectory:` or `controller:` block (`kind`) a scenario's text records for `obj`:
    a factory block where the object's class can rebuild it from its params, else an
    object block; `kept`: planquad's own fields of the block it replaces (OWN_FIELDS)."""
    cls, params = type(obj), _params(obj)
    own = {k: v for k, v in (kept or {}).items() if k in OWN_FIELDS[kind]}
    if params is not None and is_factory(cls) and _importable(cls):
        return {"type": "python", "factory": class_path(cls), "params": params, **own}
    block = {"type": "object", "class": class_path(cls), "class_sha256": class_sha256(cls),
             "description": description(obj)}
    if params is not None:
        block["params"] = params
    return {**block, **own}


def not_resimulable(document) -> list[str]:
    """Why a log of the scenario `document` (plain YAML data, perhaps not valid) cannot be
    re-simulated from the file alone: one reason per object block, [] if it can."""
    reasons = []
    if isinstance(document, Mapping):
        for kind in BLOCKS:
            block = document.get(kind)
            if isinstance(block, Mapping) and block.get("type") == "object":
                digest = block.get("class_sha256")
                shown = (f"class source sha256 {digest[:12]}…" if isinstance(digest, str)
                         else "no source recorded")
                reasons.append(f"the scenario's {kind} is a Python object (class "
                               f"{str(block.get('class'))[:120]}, {shown})")
    return reasons


def edits_object(path_keys: list, kind: str) -> bool:
    """Whether an override at this field path changes the object's own block (so the object no
    longer describes it): the whole block, or a field of it that is not planquad's own."""
    return path_keys[0] == kind and (len(path_keys) == 1 or path_keys[1] not in OWN_FIELDS[kind])
