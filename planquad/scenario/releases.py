"""What a scenario of an older release could say: the fields each release first read.

`replay --verify` re-simulates a log with the rules of the release it names (its writer) and, when
the records agree, certifies it "as planquad <writer> wrote it". A scenario that gives a field the
writer's loader did not know (it refused the key, or the value) is one that release never flew: a
newer log relabelled. The fields below came with the release named, measured by walking each
release's schema (planquad.scenario.schema) at its last commit (tests/data/releases/README.md) and
diffing the paths it accepts (0.1.0's pydantic models, planquad/scenario.py at 2872ed8^, read by
hand); those of 0.6.0 that a log could name are refused by the loader's `_came_with_0_6`, the
estimator's by `_estimator`, `controller.solver` (0.8.0) by `_controller_options`.
"""

from __future__ import annotations

from planquad.scenario.yaml_lines import _problem
from planquad.version import RELEASES

_ANY = object()     # any value given
# (path in the document, the value that is new (_ANY: the key itself), the release it came with)
CAME_WITH = (
    # 0.1.0's schema (pydantic: planquad/scenario.py at 2872ed8^) against 0.2.0's
    (("sensors",), _ANY, "0.2.0"),
    (("estimator",), _ANY, "0.2.0"),
    (("disturbances", "[]", "type"), "dryden", "0.2.0"),
    (("disturbances", "[]", "type"), "white_force", "0.2.0"),
    (("controller", "gain"), "discrete", "0.2.0"),
    (("controller", "rate"), _ANY, "0.2.0"),
    (("controller", "delay"), _ANY, "0.2.0"),
    (("controller", "type"), _ANY, "0.2.0"),
    (("controller", "factory"), _ANY, "0.2.0"),
    (("controller", "params"), _ANY, "0.2.0"),
    (("trajectory", "type"), "python", "0.2.0"),
    (("controller", "adaptation", "gravity_bound"), _ANY, "0.3.0"),
    (("plant", "actuator", "model"), _ANY, "0.6.0"),                  # `model: lag` spelled out
    (("trajectory", "t0"), _ANY, "0.7.0"),                            # waypoints, rest_to_rest
    (("trajectory", "reference", "t0"), _ANY, "0.7.0"),               # inside a retimed reference
    (("sensors",), None, "0.8.0"),                                     # `sensors: null`
)


def _given(doc, path: tuple, at: tuple = ()) -> list[tuple[tuple, object]]:
    """(where, value) of each value at `path` in the YAML document ("[]": each item of a list
    there, `where` naming its index); [] where it gives none."""
    if not path:
        return [(at, doc)]
    key, rest = path[0], path[1:]
    if key == "[]":
        return [found for i, item in enumerate(doc) for found in _given(item, rest, at + (i,))] \
            if isinstance(doc, list) else []
    if not isinstance(doc, dict) or key not in doc:
        return []
    return _given(doc[key], rest, at + (key,))


def _matches(held, value) -> bool:
    return value is _ANY or (held is None if value is None else (type(held) is str and held == value))


def refuse_newer_fields(doc, writer: str | None, source: str, lines: dict) -> None:
    """ScenarioError (one line, exit 2) naming the first field of the validated document `doc` that
    came with a release after `writer` (None, or this release: nothing is refused)."""
    if writer is None or writer not in RELEASES:
        return
    before = RELEASES[:RELEASES.index(writer) + 1]
    for path, value, came in CAME_WITH:
        if came in before:
            continue
        for where, held in _given(doc, path):
            if not _matches(held, value):
                continue
            what = path[-1] if value is _ANY else f"{path[-1]}: {'null' if value is None else value}"
            raise _problem(source, lines.get(where, lines.get(path[:1], 1)), where,
                           f"{what} came with planquad {came}: a log naming planquad {writer} as its "
                           f"writer cannot hold it (that release's loader refused it)")
