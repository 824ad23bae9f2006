"""User code named in a file: imported only with consent, and then only a planquad factory.

A scenario may name a controller or a trajectory by its factory
(`controller: {type: python, factory: "my_pkg.laws:make"}`), and a log carries its
scenario. Every file is untrusted (docs/reliability.md), so a module a file
names is imported only when the person running the command consents for it: a
`Trust` (`--trust MODULE` / `--trust-code` on the command line, `trust=` /
`trust_code=` in Python) or the allow-list they keep (PLANQUAD_TRUSTED_MODULES, the
file `trusted-modules`). Even then planquad calls only a callable marked with
`@planquad.factory`, never one of the standard library's, and the current folder is
searched after the installed packages, so a `json.py` there shadows nothing. A log
records the SHA-256 of its controller's source: a module whose source differs is
refused before it is imported, wherever it can be found without executing it.
Every refusal is one ScenarioError or LogError line (exit 2). docs/api.md, "Trust".
Nothing here runs at `import planquad`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib
import importlib.machinery
import os
import pathlib
import re
import sys
import types
from collections.abc import Iterable, Mapping

from planquad.errors import LogError, ScenarioError

MODULE = r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*"
PATTERN = re.compile(rf"{MODULE}:{MODULE}")
MODULE_PATTERN = re.compile(MODULE)
MARK = "__planquad_factory__"
ENVIRONMENT = "PLANQUAD_TRUSTED_MODULES"
SHA256 = re.compile(r"[0-9a-f]{64}")
MAX_ALLOW_LIST_BYTES = 1 << 16


class UntrustedCode(ScenarioError):
    """A file names a module the person running the command has not consented to import (exit 2)."""


def factory(target):
    """Mark a function or a class as a planquad factory, one a scenario may name
    (`controller: {type: python, factory: "my_pkg.laws:make"}`): planquad calls no other
    callable a file names. Put it directly above the `def` or `class`:

        @planquad.factory
        def make(scenario, **params): ...

    A subclass of a marked class is not marked (mark it too)."""
    if not isinstance(target, (types.FunctionType, type)):
        raise TypeError(f"planquad.factory: expected a function or a class, got {type(target).__name__}")
    setattr(target, MARK, True)
    return target


def is_factory(target) -> bool:
    """Whether `target` was marked with @planquad.factory (on itself, not inherited)."""
    if isinstance(target, types.MethodType):      # a classmethod or staticmethod of a marked function
        target = target.__func__
    return isinstance(target, (types.FunctionType, type)) and vars(target).get(MARK) is True


def is_factory_path(text: str) -> bool:
    """Whether `text` reads "module.path:attribute.path"."""
    return isinstance(text, str) and PATTERN.fullmatch(text) is not None


def is_module_name(text: str) -> bool:
    return isinstance(text, str) and MODULE_PATTERN.fullmatch(text) is not None


# --- consent

@dataclasses.dataclass(frozen=True)
class Trust:
    """What the person running the command consents to import: every module a file names
    (`everything`, --trust-code), or these modules and their submodules (--trust MODULE).
    `pins`: (module, SHA-256 of its source file) that a log recorded: a module whose source
    differs is refused before it is imported. `folders`: the folders (resolved) outside a
    scenario's own that its files (a CSV, a model_file) may be read from (--allow-files DIR):
    none by default, a scenario reads files in its own folder and below only."""

    everything: bool = False
    modules: frozenset = frozenset()
    pins: tuple = ()
    folders: tuple = ()

    @classmethod
    def given(cls, trust_code: bool = False, trust: str | Iterable[str] = (),
              allow_files: str | os.PathLike | Iterable[str | os.PathLike] = ()) -> "Trust":
        """The consent of a command or an API call: trust_code (every module), trust (module
        names, or one name), allow_files (folders a scenario's files may lie in besides its
        own). ScenarioError for a name that is no module name or a folder that is none."""
        names = (trust,) if isinstance(trust, str) else tuple(trust or ())
        for name in names:
            if not is_module_name(name):
                raise ScenarioError(f"trust: expected module names like 'my_pkg.laws', got {name!r}")
        given = (allow_files,) if isinstance(allow_files, (str, os.PathLike)) else tuple(allow_files or ())
        folders = []
        for folder in given:
            resolved = pathlib.Path(folder).resolve()
            if not resolved.is_dir():
                raise ScenarioError(f"allow_files: {folder}: not a folder (expected folders a scenario's "
                                    f"files may lie in)")
            folders.append(resolved)
        return cls(everything=bool(trust_code), modules=frozenset(names), folders=tuple(folders))

    def allows_file(self, file: pathlib.Path, folder: pathlib.Path) -> bool:
        """Whether a scenario in `folder` may read `file`: it resolves (links followed) inside
        the scenario's folder or one the user allowed."""
        resolved = file.resolve()
        return any(resolved.is_relative_to(base) for base in (folder.resolve(), *self.folders))

    def without_files(self) -> "Trust":
        """This consent less its folders: a log replays from its own attachments only."""
        return dataclasses.replace(self, folders=())

    def allows(self, module: str) -> bool:
        """Whether `module` is consented to: itself, or a package above it, is trusted."""
        return self.everything or any(module == m or module.startswith(m + ".") for m in self.modules)

    def adding(self, *modules: str) -> "Trust":
        """This consent and these modules (the user's own: named in Python or on the command line)."""
        return dataclasses.replace(self, modules=self.modules | frozenset(modules))

    def pinning(self, identity) -> "Trust":
        """This consent, held to the source a log's controller identity records (its summary's
        `controller`: class "module:qualname", source_sha256); unchanged if it records none."""
        if not isinstance(identity, Mapping):
            return self
        cls, digest = identity.get("class"), identity.get("source_sha256")
        if not is_factory_path(cls) or not isinstance(digest, str) or not SHA256.fullmatch(digest):
            return self
        module = cls.partition(":")[0]
        if module == "__main__":          # a script's or a notebook's class: no file to hold it to
            return self
        return dataclasses.replace(self, pins=(*self.pins, (module, digest)))


NO_TRUST = Trust()


def allow_list_path() -> pathlib.Path:
    """The allow-list file: $XDG_CONFIG_HOME/planquad/trusted-modules (~/.config/... by default)."""
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return pathlib.Path(base, "planquad", "trusted-modules")


def allow_list() -> frozenset:
    """The modules the user always trusts: PLANQUAD_TRUSTED_MODULES (names separated by commas
    or spaces) and the allow-list file (one name a line, # comments). A name that is no module
    name is a one-line ScenarioError naming where it is."""
    names = set()
    for name in re.split(r"[,\s]+", os.environ.get(ENVIRONMENT, "").strip()):
        if name and not is_module_name(name):
            raise ScenarioError(f"{ENVIRONMENT}: expected module names separated by commas, got {name!r}")
        names.add(name)
    path = allow_list_path()
    try:
        with open(path, "rb") as file:
            raw = file.read(MAX_ALLOW_LIST_BYTES + 1)
    except OSError:
        raw = b""                          # none kept (or unreadable: nothing trusted from it)
    if len(raw) > MAX_ALLOW_LIST_BYTES:
        raise ScenarioError(f"{path}: expected at most {MAX_ALLOW_LIST_BYTES} bytes of module names")
    for number, line in enumerate(raw.decode("utf-8", errors="replace").splitlines(), 1):
        name = line.split("#", 1)[0].strip()
        if name and not is_module_name(name):
            raise ScenarioError(f"{path}:{number}: expected one module name a line, got {name[:80]!r}")
        names.add(name)
    names.discard("")
    return frozenset(names)


def named_code(document) -> list[tuple[str, str]]:
    """The factories a scenario document (plain YAML data, perhaps not valid) names:
    [(field, "module:qualname")], e.g. [("controller.factory", "my_pkg.laws:make")]."""
    named = []
    if isinstance(document, Mapping):
        for block in ("trajectory", "controller"):
            options = document.get(block)
            if isinstance(options, Mapping) and options.get("type") == "python" and "factory" in options:
                named.append((f"{block}.factory", options["factory"]))
    return named


def require_consent(named: Iterable[tuple[str, str]], trust: Trust, *, source: str,
                    lines: Mapping | None = None) -> Trust:
    """Refuse (UntrustedCode, one line, exit 2) a file that names a module `trust` and the
    user's allow-list do not consent to; nothing is imported. Returns `trust` with the
    allow-listed modules it used, so that the consent travels with the scenario (to Dask
    workers, to its variants). `lines`: field path tuple -> line, for the message."""
    kept = None
    for field, path in named:
        module = path.partition(":")[0] if isinstance(path, str) else str(path)
        if trust.allows(module):
            continue
        kept = allow_list() if kept is None else kept
        if Trust(modules=kept).allows(module):
            trust = trust.adding(*(m for m in kept if module == m or module.startswith(m + ".")))
            continue
        line = (lines or {}).get(tuple(field.split(".")))
        where = f"{source}:{line}" if line else source
        raise UntrustedCode(
            f"{where}: names code: module {module!r} ({field} {path!r}); planquad imports no module a file "
            f"names unless you consent: add --trust {module} (or --trust-code) to the command, pass "
            f"trust=[{module!r}] (or trust_code=True) in Python, or list it in {ENVIRONMENT} or "
            f"{_shown_path(allow_list_path())}")
    return trust


def _shown_path(path: pathlib.Path) -> str:
    home = os.path.expanduser("~")
    text = str(path)
    return "~" + text[len(home):] if home not in ("", "/") and text.startswith(home + os.sep) else text


# --- finding a module without running it

def _here(entry: str, cwd: str) -> bool:
    """Whether a sys.path entry is the current folder."""
    if entry in ("", "."):
        return True
    try:
        return os.path.realpath(entry) == cwd
    except (OSError, ValueError):
        return False


@contextlib.contextmanager
def installed_first():
    """sys.path with the current folder moved to its end (added there if absent) while a factory
    is found and imported: `examples.cascaded:make` works from the repository root, and a module
    in the current folder never shadows an installed one (a json.py there is not the json)."""
    saved = list(sys.path)
    try:
        cwd = os.path.realpath(os.getcwd())
    except OSError:              # the current folder was removed: search only what is installed
        cwd = None
    here = [p for p in saved if cwd is not None and _here(p, cwd)]
    ordered = [p for p in saved if p not in here] + (here or ([""] if cwd is not None else []))
    sys.path[:] = ordered
    try:
        yield
    finally:   # what the import added to sys.path stays; the order is the caller's again
        sys.path[:] = saved + [p for p in sys.path if p not in saved and p not in ordered]


def locate(module_name: str) -> str | None:
    """The file module `module_name` would be imported from (its origin), found without
    executing anything: importlib.machinery.PathFinder walks sys.path and each package's
    submodule_search_locations (importlib.util.find_spec("a.b") would import package a).
    A module already imported: its __file__. None where it cannot be found this way (a
    finder of its own, such as some editable installs)."""
    parts = module_name.split(".")
    search, origin = None, None
    for i in range(1, len(parts) + 1):
        name = ".".join(parts[:i])
        module = sys.modules.get(name)
        if module is not None:
            search, origin = getattr(module, "__path__", None), getattr(module, "__file__", None)
        else:
            try:
                spec = importlib.machinery.PathFinder.find_spec(name, None if i == 1 else list(search))
            except (ImportError, ValueError, OSError):
                return None
            if spec is None:
                return None
            search, origin = spec.submodule_search_locations, spec.origin
        if i < len(parts) and search is None:        # "a.b" where a is no package
            return None
    return origin if isinstance(origin, str) else None


def source_sha256(origin: str | None) -> str | None:
    """SHA-256 of a module's file, or None where there is no regular file to read."""
    if origin is None or not os.path.isfile(origin):
        return None
    digest = hashlib.sha256()
    with open(origin, "rb") as file:
        for chunk in iter(lambda: file.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _standard_library(module_name: str) -> bool:
    top = module_name.partition(".")[0]
    return top in sys.stdlib_module_names or top in sys.builtin_module_names


def _require_pins(trust: Trust, where: str, path: str) -> None:
    """Refuse, before anything is imported, a module whose source is not the one a log recorded."""
    for module, recorded in trust.pins:
        origin = locate(module)
        now = source_sha256(origin)
        if now is not None and now != recorded:
            raise LogError(f"{where}: {path!r}: module {module!r} ({origin}) is not the source the log "
                           f"was written with (sha256 {recorded[:12]}… in the log, {now[:12]}… here); "
                           f"planquad imports no changed code a log names: re-run its scenario to log "
                           f"this source")


def load_factory(path: str, *, field: str, where: str, trust: Trust = NO_TRUST):
    """The planquad factory `path` ("module:qualname") names, imported only with consent.

    In order, each a one-line error (exit 2) before anything is imported: a path that is no
    factory path; a module `trust` (and the allow-list) does not consent to (UntrustedCode);
    a standard-library module (no planquad factory lives there); a module whose source
    differs from a log's record (LogError). Then the module is imported, the current folder
    searched after the installed packages (installed_first), and the callable must be marked
    with @planquad.factory. `field`: "controller.factory" or "trajectory.factory"; `where`:
    the file (and line) the messages start with."""
    at = f"{where}: {field}"
    if not is_factory_path(path):
        raise ScenarioError(f"{at}: expected a factory 'package.module:name', got {path!r}")
    module_name, _, qualname = path.partition(":")
    require_consent([(field, path)], trust, source=where)
    if _standard_library(module_name):
        raise ScenarioError(f"{at}: {path!r} is not a planquad factory: {module_name.partition('.')[0]!r} "
                            f"is Python's standard library (a factory is your own callable, marked with "
                            f"@planquad.factory)")
    importlib.invalidate_caches()           # a module written since the last import is found
    with installed_first():
        _require_pins(trust, at, path)
        try:
            module = importlib.import_module(module_name)
        except Exception as error:   # the user's module: ImportError, SyntaxError, anything it raises
            raise ScenarioError(f"{at}: cannot import {module_name!r} for {path!r} "
                                f"({type(error).__name__}: {error}); make it importable (pip install it, "
                                f"or run from the folder that holds it)") from None
    target = module
    for part in qualname.split("."):
        if not hasattr(target, part):
            raise ScenarioError(f"{at}: {module_name!r} has no {qualname!r} (from {path!r})")
        target = getattr(target, part)
    if not is_factory(target):
        raise ScenarioError(f"{at}: {path!r} is not a planquad factory (mark it with @planquad.factory)")
    return target


# --- the parameters a factory takes

def params_refused(make, params: Mapping, leading: tuple[str, ...] = ()) -> tuple[str | None, str] | None:
    """Why `make(*leading, **params)` cannot be called, read off its signature before calling it:
    (the first parameter it does not take, or None for a missing one; the reason), else None.
    `leading`: the positional arguments planquad passes first (the scenario, for a controller)."""
    import inspect

    try:
        signature = inspect.signature(make)
    except (TypeError, ValueError):       # a builtin or a C callable: its call says
        return None
    try:
        signature.bind(*leading, **params)
    except TypeError as error:
        named = [name for name in params if name not in signature.parameters]
        taken = [name for name, p in signature.parameters.items()
                 if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)][len(leading):]
        if named:
            return named[0], f"not a parameter of it (its parameters: {', '.join(taken) or 'none'})"
        return None, f"{error} (its parameters: {', '.join(taken) or 'none'})"
    return None


def param_unexpected(error: TypeError, params: Mapping) -> str | None:
    """The parameter a TypeError "unexpected keyword argument 'NAME'" names, where it is one of
    `params` (a factory passing **params on to a class that does not take it), else None."""
    found = re.search(r"unexpected keyword argument '([A-Za-z_][A-Za-z0-9_]*)'", str(error))
    return found.group(1) if found is not None and found.group(1) in params else None
