"""YAML with line numbers: a scenario's text as plain data, and where each field sits.

SafeLoader, made to read floats like 1e-3 (YAML 1.1 would read them as text) and
to refuse hostile documents (deep nesting, alias bombs) while composing. Every
problem becomes one `FILE:LINE: field.path: message` ScenarioError.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from planquad.errors import ScenarioError
from planquad.printable import printable

MAX_BYTES = 1 << 20     # a scenario is a page of text; refuse anything near this before reading
MAX_DEPTH = 32          # nesting; the real schema needs 4
MAX_ALIASES = 64        # anchors are for merging a few blocks, not for expanding documents
MAX_NODES = 50_000      # values in all: 5,000 waypoints take 15,000; composing costs ~0.1 ms each


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads floats like 1e-3, which YAML 1.1 would read as text.

    It also bounds nesting and aliases while composing, so hostile documents
    (deep nesting, "billion laughs") are refused at once instead of exhausting
    the stack or memory.
    """

    _depth = 0
    _aliases = 0
    _nodes = 0

    def compose_node(self, parent, index):
        self._nodes += 1
        if self._nodes > MAX_NODES:
            raise yaml.composer.ComposerError(None, None, f"more than {MAX_NODES} values (a scenario holds a "
                                              f"few hundred)", self.peek_event().start_mark)
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise yaml.composer.ComposerError(None, None, f"more than {MAX_ALIASES} aliases",
                                                  self.peek_event().start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels",
                                                  self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except (ValueError, TypeError, AttributeError):   # e.g. `!!float abc`: give it a line
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read {node.value!r} as {node.tag}", node.start_mark) from None


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def _problem(source: str, line: int, path: tuple, message: str) -> ScenarioError:
    """`FILE:LINE: field.path: message` on one line; the path's keys come from the file (an
    unknown key may hold an escape sequence), so they are shown printable and bounded."""
    field = "".join(f"[{p}]" if isinstance(p, int) else f".{printable(p, 60)}" for p in path).lstrip(".")
    where = f"{field}: " if field else ""
    return ScenarioError(" ".join(f"{source}:{line}: {where}{message}".split()))


_BOOL_WORDS = {"yes", "no", "on", "off"}      # YAML 1.1 booleans that YAML 1.2 (and a reader) takes as words
_OCTAL = re.compile(r"^[-+]?0[0-7_]+$")        # YAML 1.1 octal: 010 is 8


def _surprise(node: yaml.ScalarNode) -> str | None:
    """Why a plain scalar means something else in YAML 1.1 than it reads as (None: it does not):
    `1:30` is the sexagesimal 90, `yes`/`no`/`on`/`off` are booleans, `010` is octal 8."""
    if node.style is not None:        # quoted or a block scalar: text, as written
        return None
    value, shown = node.value, printable(node.value, 40)
    if node.tag in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float") and ":" in value:
        meant = _meant(value)
        return (f"{shown} is a YAML 1.1 sexagesimal number (base 60: {meant}), not what it looks like: write the "
                f"number itself ({meant}), or quote it for text")
    if node.tag == "tag:yaml.org,2002:bool" and value.lower() in _BOOL_WORDS:
        return (f"{shown} is a YAML 1.1 boolean ({_meant(value)}), not the word: write true or false for a flag, "
                f"or quote it ('{shown}') for text")
    if node.tag == "tag:yaml.org,2002:int" and _OCTAL.match(value):
        return (f"{shown} is a YAML 1.1 octal number ({_meant(value)}): write the number without its leading "
                f"zero, or quote it for text")
    return None


def _meant(value: str):
    """What YAML 1.1 reads a plain scalar as (a few characters: cheap)."""
    try:
        return yaml.safe_load(value[:40])
    except yaml.YAMLError:
        return "?"


def _line_map(root: yaml.Node, source: str) -> dict[tuple, int]:
    """Key path -> 1-based line of the key (of the item, in lists). Refuses duplicate keys."""
    lines = {(): root.start_mark.line + 1}
    seen = set()

    def walk(node, path):
        if id(node) in seen:      # an alias: lines stay those of its first occurrence
            return
        seen.add(id(node))
        if isinstance(node, yaml.ScalarNode) and (why := _surprise(node)):
            raise _problem(source, node.start_mark.line + 1, path, why)
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                line, key_path = key.start_mark.line + 1, path + (key.value,)
                if key.tag == "tag:yaml.org,2002:merge":
                    continue      # fields merged in by `<<: *x` report the mapping's line
                if key.tag != "tag:yaml.org,2002:str":
                    shown = key.value if isinstance(key, yaml.ScalarNode) else "a collection"
                    raise _problem(source, line, path, f"expected field names, got {shown}")
                if key_path in lines:
                    raise _problem(source, line, key_path,
                                   f"duplicate field (first on line {lines[key_path]})")
                lines[key_path] = line
                walk(value, key_path)
        elif isinstance(node, yaml.SequenceNode):
            for index, item in enumerate(node.value):
                lines[path + (index,)] = item.start_mark.line + 1
                walk(item, path + (index,))

    walk(root, ())
    return lines


def read_yaml(text: str) -> Any:
    """A scenario's YAML as plain data, read as parse_scenario reads it (1e-3 is a float)."""
    return _load_yaml(text, "scenario")[0]


# The document parse_scenario read last, with its text: a run's require_described reads the
# same text again right after loading it (issue 25, item 3: ~2 ms of a run's start).
_last_read: tuple[str, Any] | None = None


def note_read(text: str, data: Any) -> None:
    """parse_scenario's document of `text`, for shared_read (held, never mutated)."""
    global _last_read
    _last_read = (text, data)


def shared_read(text: str) -> Any:
    """read_yaml(text), or the document parse_scenario last read from the same text: one object
    shared with its other readers (planquad.scenario.overrides' cache), so never mutate it."""
    last = _last_read
    if last is not None and (last[0] is text or last[0] == text):
        return last[1]
    return read_yaml(text)


def _load_yaml(text: str, source: str) -> tuple[Any, dict[tuple, int]]:
    loader = None
    try:
        loader = _Loader(text)   # the reader refuses forbidden characters right here
        node = loader.get_single_node()
        if node is None:
            raise ScenarioError(f"{source}:1: expected a mapping of scenario fields, "
                                f"got an empty file")
        lines = _line_map(node, source)       # before construction, which flattens merges
        return loader.construct_document(node), lines
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        detail = exc.problem or exc.context
        if exc.problem and exc.context:   # e.g. "(while parsing a flow sequence on line 3)"
            started = f" on line {exc.context_mark.line + 1}" if exc.context_mark else ""
            detail += f" ({exc.context}{started})"
        raise _problem(source, mark.line + 1 if mark else 1, (),
                       f"not valid YAML: {detail}") from None
    except yaml.reader.ReaderError as exc:   # a character YAML forbids, e.g. NUL
        raise _problem(source, text.count("\n", 0, exc.position) + 1, (),
                       f"not valid YAML: unacceptable character #x{exc.character:04x}: "
                       f"{exc.reason}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: not valid YAML: nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


# --- Problems -> the first one in the file.
