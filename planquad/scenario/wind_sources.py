"""Wind sources from scenario data: the turbulence and gust entries of a `wind:` block.

`turbulence_from_spec` and `gust_from_spec` take a plain mapping (as loaded from YAML) and
return the planquad.sim objects that expose `air(t) -> (n, 3)` [w_X, w_Z, q_g], or raise a
one-line ScenarioError `FILE:LINE: wind.turbulence.field: expected ..., got ...` (the path
given as `where`, the line from `lines` where the loader has them), as the loader does for
`disturbances:`. What the models' own checks refuse (a filter that cannot be discretised at
that airspeed and sample time) comes the same way, on the block's line.
"""

from __future__ import annotations

from typing import Any, Mapping

from planquad.errors import ScenarioError
from planquad.scenario.schema import GUST, TURBULENCE, validate
from planquad.scenario.yaml_lines import _problem
from planquad.sim.gusts import CosineGust
from planquad.sim.turbulence import Dryden, VonKarman

TURBULENCE_MODELS = {"dryden": Dryden, "von_karman": VonKarman}   # schema.TURBULENCE_MODELS names them

def _fail(problems, where: tuple, source: str, lines: Mapping | None) -> ScenarioError:
    path, message = problems[0]
    full = (*where, *path)
    lines = lines or {}
    line = next((lines[full[:i]] for i in range(len(full), -1, -1) if full[:i] in lines), 1)
    return _problem(source, line, full, message)


def _build(cls, settings: dict, where: tuple, source: str, lines: Mapping | None):
    try:
        return cls(**settings)
    except ValueError as error:   # the model's own check: one line, on the block's line
        raise _fail([((), str(error))], where, source, lines) from None


def turbulence_from_spec(spec: Any, where: tuple = ("wind", "turbulence"), *, span: float | None = None,
                         source: str = "<scenario>", lines: Mapping | None = None) -> Dryden | VonKarman:
    """The turbulence of a `wind.turbulence` mapping: Dryden (model: dryden, the default) or
    VonKarman. `span` (m) is used where the mapping gives none (the caller's 2·arm)."""
    fields, problems = validate(TURBULENCE, spec)
    if problems:
        raise _fail(problems, where, source, lines)
    return turbulence_from_fields(fields, where, span=span, source=source, lines=lines)


def turbulence_from_fields(fields: Mapping, where: tuple = ("wind", "turbulence"), *, span: float | None = None,
                           source: str = "<scenario>", lines: Mapping | None = None) -> Dryden | VonKarman:
    """turbulence_from_spec for a mapping schema.TURBULENCE has already validated."""
    settings = {key: value for key, value in fields.items() if key != "model"}
    if settings["span"] is None:
        settings["span"] = span
    if settings["span"] is None:
        raise _fail([(("span",), "required field is missing (m, the vehicle's arm span 2·arm)")],
                    where, source, lines)
    return _build(TURBULENCE_MODELS[fields["model"]], settings, where, source, lines)


def gust_from_spec(spec: Any, where: tuple = ("wind", "gusts", 0), *, source: str = "<scenario>",
                   lines: Mapping | None = None) -> CosineGust:
    """The 1 − cos gust of one `wind.gusts` entry."""
    fields, problems = validate(GUST, spec)
    if problems:
        raise _fail(problems, where, source, lines)
    return gust_from_fields(fields, where, source=source, lines=lines)


def gust_from_fields(fields: Mapping, where: tuple = ("wind", "gusts", 0), *, source: str = "<scenario>",
                     lines: Mapping | None = None) -> CosineGust:
    """gust_from_spec for a mapping schema.GUST has already validated."""
    return _build(CosineGust, {k: v for k, v in fields.items() if k != "type"}, where, source, lines)
