"""The one scenario editor: set fields by path in a scenario's document and read it again.

Every variant of a scenario (a sweep sample, a `compare` controller, an exported
sample) is made here, by editing the YAML document the scenario was read from and
validating the result exactly as a file is validated. So a variant's `text` always
describes the variant (a log attaches what was flown), and a value a file would be
refused for is refused here, naming the field.

Paths name fields as the file nests them: "plant.mass", "controller.Q[0]",
"disturbances[1].seed", "plant.actuator.time_constant".
"""

from __future__ import annotations

import copy
import functools
import re
from collections.abc import Mapping
from typing import Any

import yaml

from planquad.errors import ScenarioError
from planquad.factories import is_factory_path
from planquad.scenario import objects as objects_module
from planquad.scenario.objects import is_object
from planquad.printable import printable
from planquad.scenario.yaml_lines import MAX_BYTES, MAX_DEPTH, MAX_NODES, read_yaml, shared_read

# An index of at most 9 digits: a list of a scenario holds far fewer items than 10^9 (its file is at
# most 1 MiB), and int() of an index of 4,301 digits or more raises ValueError (a traceback).
_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[(\d{1,9})\]")


def parse_path(path: str) -> list[str | int]:
    """"controller.Q[0]" → ["controller", "Q", 0]; ScenarioError for anything else."""
    keys, at = [], 0
    while at < len(path):
        match = _TOKEN.match(path, at)
        if match is None or (at == 0 and path.startswith(".")):
            raise ScenarioError(f"{path!r}: expected a field path like plant.mass or controller.Q[0]")
        keys.append(match.group(1) if match.group(1) is not None else int(match.group(2)))
        at = match.end()
    if not keys or not isinstance(keys[0], str):
        raise ScenarioError(f"{path!r}: expected a field path like plant.mass or controller.Q[0]")
    return keys


def set_fields(document: Mapping, overrides: Mapping[str, Any], *, share: bool = False) -> dict:
    """A copy of the scenario document with each path set to its value. Missing mappings on
    the way are created; an index into a list must exist (ScenarioError names the path).
    share: copy only the mappings and lists on the paths set (the rest is the document's own,
    never to be mutated: a sweep sample's edit, ~40x less copying); for a document whose
    blocks hold no YAML alias (_aliased), where a deep copy keeps two names for one block."""
    doc = dict(document) if share else copy.deepcopy(dict(document))
    copied = {id(doc)}            # the nodes this edit owns (share): the others are the document's
    for path, value in overrides.items():
        keys = parse_path(path)
        node = doc
        for depth, key in enumerate(keys[:-1]):
            child = _child(node, key, path, keys[:depth + 1])
            if child is None:
                child = node[key] = {} if isinstance(keys[depth + 1], str) else None
                if child is None:
                    raise ScenarioError(f"{path}: the scenario gives no list {_shown(keys[:depth + 1])} "
                                        f"to index; give it in full")
                copied.add(id(child))
            elif share and isinstance(child, (dict, list)) and id(child) not in copied:
                child = node[key] = copy.copy(child)
                copied.add(id(child))
            node = child
        last = keys[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                raise ScenarioError(f"{path}: no item {last} in {_shown(keys[:-1])}")
        elif not isinstance(node, dict):
            raise ScenarioError(f"{path}: {_shown(keys[:-1])} is not a mapping")
        node[last] = _plain(value)
    return doc


def _child(node, key, path: str, prefix: list):
    if isinstance(key, int):
        if not isinstance(node, list) or key >= len(node):
            raise ScenarioError(f"{path}: no item {key} in {_shown(prefix[:-1])}")
        return node[key]
    if not isinstance(node, dict):
        raise ScenarioError(f"{path}: {_shown(prefix[:-1])} is not a mapping")
    return node.get(key)


def _shown(keys: list) -> str:
    return "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in keys).lstrip(".") or "the scenario"


def _plain(value):
    """numpy scalars and tuples as the plain YAML types a file would hold."""
    if hasattr(value, "tolist") and getattr(value, "ndim", 0) > 0:     # a numpy array: its list
        value = value.tolist()
    if hasattr(value, "item") and not isinstance(value, (list, dict)):
        value = value.item()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def document(scenario) -> dict:
    """The scenario's YAML document as plain data (as the loader read it), a copy."""
    return copy.deepcopy(_document(scenario.text))


@functools.lru_cache(maxsize=8)
def _document(text: str) -> dict:
    """Read once per text: a sweep edits the same document for every sample (never mutate it);
    the loader's own reading where it just read this text."""
    return shared_read(text) or {}


@functools.lru_cache(maxsize=8)
def _aliased(text: str) -> bool:
    """Whether the document of `text` holds one mapping or list at two places (a YAML alias):
    set_fields(share=True) would then edit one place only, where a deep copy edits both."""
    seen, stack = set(), [_document(text)]
    while stack:
        node = stack.pop()
        if isinstance(node, (dict, list)):
            if id(node) in seen:
                return True
            seen.add(id(node))
            stack.extend(node.values() if isinstance(node, dict) else node)
    return False


class DumpedText:
    """A variant's text, written when first read (Scenario.text): to_text(doc, header=header) of
    a document nothing mutates (with_overrides' own edit). Picklable (plain data)."""

    __slots__ = ("doc", "header")

    def __init__(self, doc: Mapping, header: str = ""):
        self.doc, self.header = doc, header

    def __call__(self) -> str:
        return to_text(self.doc, header=self.header)

    def __getstate__(self):
        return self.doc, self.header

    def __setstate__(self, state) -> None:
        self.doc, self.header = state


# libyaml's emitter where PyYAML has it (4x faster), the same text as the pure-Python one.
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def to_text(doc: Mapping, *, header: str = "") -> str:
    """The document as YAML text, fields in their order (floats written to round-trip)."""
    return header + yaml.dump(dict(doc), Dumper=_DUMPER, sort_keys=False)


def named_modules(overrides: Mapping[str, Any]) -> set[str]:
    """The modules the overrides name as factories ("controller.factory": "my_pkg.laws:make", or a
    block holding a `factory`): the caller's own choice in Python, never a file's."""
    found = set()

    def visit(key, value):
        if isinstance(value, Mapping):
            for k, v in value.items():
                visit(k, v)
        elif key == "factory" and is_factory_path(value):
            found.add(value.partition(":")[0])

    for path, value in overrides.items():
        visit(str(path).rsplit(".", 1)[-1], value)
    return found


def _protocol_object(kind: str, value) -> None:
    """ScenarioError unless an object given as the whole trajectory or controller is one of its
    protocol (a trajectory has flat(t, order), a controller is callable): the scenario's own parsed
    block (s.replace(controller=s.controller)) was taken as a controller, refused only by fly."""
    if callable(getattr(value, "flat", None)) if kind == "trajectory" else callable(value):
        return
    name = type(value).__name__
    expected = ("an object with flat(t, order) (the Trajectory protocol)" if kind == "trajectory" else
                "a callable controller(t, x, z, reference) (the Controller protocol)")
    own = {"trajectory": "", "controller": "ControllerOptions"}[kind]
    fix = (f" (a {name} is the scenario's parsed {kind} block: give the block as a file writes it, "
           f"replace({kind}={{'feedback': 'lqr', 'rate': 100}}), or a field by with_overrides("
           f"{{'{kind}.rate': 100}}))" if name == own else "")
    raise ScenarioError(f"{kind}: expected {expected}, got a {printable(name, 80)}{fix}")


def with_objects(scenario, overrides: Mapping[str, Any]) -> tuple[dict, dict]:
    """The overrides with each Python object (at "trajectory" or "controller") replaced by the
    block its text records (planquad.scenario.objects.block_for), and the objects the variant
    carries: the scenario's, less those whose block an override changes, plus the new ones.
    An edit inside an object block (its params, say) is refused: set it on the object."""
    current = _document(scenario.text)
    plain, objects = {}, dict(scenario.objects)
    for path, value in overrides.items():
        keys = parse_path(path)
        if is_object(value):
            if len(keys) != 1 or keys[0] not in objects_module.BLOCKS:
                raise ScenarioError(f"{path}: expected a value a scenario file holds (a number, a string, "
                                    f"a list or a mapping), got a {type(value).__name__}; an object can be "
                                    f"the whole trajectory or controller")
            _protocol_object(keys[0], value)
            kept = current.get(keys[0]) if isinstance(current.get(keys[0]), Mapping) else {}
            plain[path] = objects_module.block_for(value, keys[0], kept)
            objects[keys[0]] = value
            continue
        for kind in objects_module.BLOCKS:
            if kind in objects and objects_module.edits_object(keys, kind):
                block = current.get(kind) if isinstance(current.get(kind), Mapping) else {}
                if len(keys) > 1 and block.get("type") == "object":
                    raise ScenarioError(f"{path}: the scenario's {kind} is a Python object ({block.get('class')}); "
                                        f"change the object and pass it again: scenario.replace({kind}=obj)")
                del objects[kind]       # its block replaced, or its factory's params changed: rebuilt
        plain[path] = value
    return plain, objects


def with_overrides(scenario, overrides: Mapping[str, Any], *, source: str | None = None,
                   header: str = "", drop: tuple[str, ...] = ()):
    """The scenario with each field path set to its value, validated as a file would be.

    drop: top-level fields to remove (e.g. "sweep", "log"). Files the scenario names stay
    relative to its own folder. Raises ScenarioError naming the field and value. The variant
    may import what the scenario's consent allows, and the modules the overrides name as
    factories (the caller's: planquad.factories, docs/api.md "Trust"). "trajectory" and
    "controller" may be the user's own objects (with_objects).
    """
    if scenario.reader is None:
        raise ScenarioError(f"{scenario.source}: this scenario was not made by the loader "
                            f"(planquad.load_scenario / parse_scenario), so it cannot be edited")
    if not isinstance(overrides, Mapping):
        raise ScenarioError(f"overrides: expected a mapping of field paths to values, got a "
                            f"{type(overrides).__name__}")
    for path, value in overrides.items():
        if not isinstance(path, str):
            raise ScenarioError(f"overrides: expected field paths (text) like 'plant.mass', got {printable(path, 80)}")
        if not is_object(value):
            _holdable(path, value)
    overrides, objects = with_objects(scenario, overrides)
    doc = set_fields({k: v for k, v in _document(scenario.text).items() if k not in drop}, overrides,
                     share=not _aliased(scenario.text))
    source = source or scenario.source
    try:
        # Without the MJCF's defaults (a scenario built by hand) the resolved nominal model stands
        # in: the fields the text gives override it as they overrode those, the others hold them.
        # The variant's text is written when read (DumpedText): the reader leaves `doc` as it is.
        defaults = scenario.defaults if scenario.defaults is not None else scenario.model
        return scenario.reader(doc, text=DumpedText(doc, header), source=source, defaults=defaults,
                               path=scenario.path, trust=scenario.trust.adding(*named_modules(overrides)),
                               objects=objects)
    except ScenarioError as error:   # a line of the generated text means nothing to the reader
        raise type(error)(re.sub(rf"^{re.escape(source)}:\d+: ", f"{source}: ", str(error))) from None


def _holdable(path: str, value) -> None:
    """A value given in Python (scenario.replace, with_overrides: perhaps a dict from elsewhere)
    within what a file may hold, as the loader bounds a file: at most MAX_NODES values nested at
    most MAX_DEPTH deep (a list holding itself), text keys, MAX_BYTES of text, whole numbers of
    at most 1024 bits; else ScenarioError naming the path. (A 5,000-digit int was a ValueError of
    the YAML dump, a list holding itself or JSON nested 900 deep a RecursionError.)"""
    stack, count, size = [(value, 1)], 0, 0
    while stack:
        item, depth = stack.pop()
        count += 1
        if count > MAX_NODES or depth > MAX_DEPTH:
            raise ScenarioError(f"{path}: more than {MAX_NODES} values or nested deeper than {MAX_DEPTH} levels "
                                f"(or a list or mapping that holds itself); a scenario holds a few hundred")
        if isinstance(item, Mapping):
            for key, child in item.items():
                if not isinstance(key, str):
                    raise ScenarioError(f"{path}: expected field names (text), got {printable(key, 80)}")
                size += len(key)
                stack.append((child, depth + 1))
        elif isinstance(item, (list, tuple)) or (hasattr(item, "tolist") and getattr(item, "ndim", 0) > 0):
            stack.extend((child, depth + 1) for child in (item.tolist() if hasattr(item, "tolist") else item))
        elif isinstance(item, str):
            size += len(item)
        elif isinstance(item, int) and not isinstance(item, bool) and item.bit_length() > 1024:
            raise ScenarioError(f"{path}: a whole number of {item.bit_length()} bits; no scenario field takes "
                                f"one beyond 1024 bits (1.8e308)")
        if size > MAX_BYTES:
            raise ScenarioError(f"{path}: more than {MAX_BYTES} characters of text; a scenario file holds at most "
                                f"{MAX_BYTES} bytes")


def _within_limits(value):
    """The value, if it holds at most MAX_NODES values once its aliases are expanded (a few
    aliases of aliases make millions: the edit copies them out); else ScenarioError."""
    stack, count = [value], 0
    while stack:
        item = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise ScenarioError(f"more than {MAX_NODES} values once its aliases are expanded")
        if isinstance(item, Mapping):
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    return value


def parsed_settings(settings: list[str]) -> dict[str, Any]:
    """`--set PATH=VALUE` texts as {path: value}, each VALUE read as YAML ("5" → 5, "[1, 2]" → a
    list, "circle" → "circle"); ScenarioError naming the setting for a malformed one. The paths
    are checked when the scenario is edited (with_overrides)."""
    overrides: dict[str, Any] = {}
    for setting in settings:
        path, equals, value = setting.partition("=")
        path = path.strip()
        if not equals or not path:
            raise ScenarioError(f"--set {setting!r}: expected PATH=VALUE, e.g. --set plant.mass=1.2")
        try:
            keys = parse_path(path)     # a malformed path, named now
        except ScenarioError as error:
            raise ScenarioError(f"--set {printable(str(error), 200)}") from None
        if len(keys) > MAX_DEPTH:      # no scenario field is this deep (and the text is built recursively)
            raise ScenarioError(f"--set {printable(path, 80)}: {len(keys)} levels deep; a scenario's fields "
                                f"are at most {MAX_DEPTH}")
        if path in overrides:
            raise ScenarioError(f"--set {path}: given twice; give each field once")
        if not value.strip():
            overrides[path] = None
            continue
        try:       # read as a scenario file is: the same limits on size, nesting, aliases and values
            if len(value.encode()) > MAX_BYTES:
                raise ScenarioError(f"{len(value.encode())} bytes, more than a scenario may hold")
            overrides[path] = _within_limits(read_yaml(value))
        except ScenarioError as error:
            problem = str(error).removeprefix("scenario:1: ").removeprefix("not valid YAML: ")
            raise ScenarioError(f"--set {printable(path, 80)}: its value {printable(value, 80)} is not YAML "
                                f"a scenario may hold ({printable(problem, 160)}); quote text and write lists "
                                f"as [1, 2]") from None
    return overrides


def require_described(scenario) -> None:
    """Refuse a scenario whose text does not describe it (one changed with dataclasses.replace,
    say): a log attaches the text, so it would misdescribe the run, and variants are edits
    of the text. One read of the (cached) document, ~1 ms."""
    if scenario.reader is None:
        return                      # built by hand, not from a file: nothing to hold it to
    try:
        described = scenario.reader(_document(scenario.text), text=scenario.text, source=scenario.source,
                                    defaults=scenario.defaults if scenario.defaults is not None else scenario.model,
                                    path=scenario.path, trust=scenario.trust, objects=scenario.objects)
    except ScenarioError:
        described = None
    if described != scenario:
        raise ScenarioError(f"{scenario.source}: this scenario's fields no longer match its text (was it "
                            f"changed with dataclasses.replace?); change it with scenario.replace(...) or "
                            f"scenario.with_overrides({{...}}) so that its log describes the run flown")
