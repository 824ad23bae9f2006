"""What a scenario of an older release could say: the fields each release first read.

`replay --verify` re-simulates a log with the rules of the release it names (its writer) and, when
the records agree, certifies it "as planquad <writer> wrote it". A scenario that gives a field the
writer's loader did not know (it refused the key, or the value) is one that release never flew: a
newer log relabelled. The fields below came with the release named, measured by walking each
release's schema (planquad.scenario.schema) at its last commit (tests/data/releases/README.md) and
diffing the paths it accepts; those of 0.6.0 that a log could name are refused by the loader's
`_came_with_0_6`, the estimator's by `_estimator`, `controller.solver` (0.8.0) by `_controller_options`.
"""

from __future__ import annotations

from planquad.scenario.yaml_lines import _problem
from planquad.version import RELEASES

_ANY = object()     # any value given
# (path in the document, the value that is new (_ANY: the key itself), the release it came with)
CAME_WITH = (
    (("controller", "adaptation", "gravity_bound"), _ANY, "0.3.0"),
    (("plant", "actuator", "model"), _ANY, "0.6.0"),                  # `model: lag` spelled out
    (("trajectory", "t0"), _ANY, "0.7.0"),                            # waypoints, rest_to_rest
    (("trajectory", "reference", "t0"), _ANY, "0.7.0"),               # inside a retimed reference
    (("sensors",), None, "0.8.0"),                                     # `sensors: null`
)


def _given(doc, path: tuple):
    """The value at `path` in the YAML document, or _MISSING where it gives none."""
    for key in path:
        if not isinstance(doc, dict) or key not in doc:
            return _MISSING
        doc = doc[key]
    return doc


_MISSING = object()


def refuse_newer_fields(doc, writer: str | None, source: str, lines: dict) -> None:
    """ScenarioError (one line, exit 2) naming the first field of the validated document `doc` that
    came with a release after `writer` (None, or this release: nothing is refused)."""
    if writer is None or writer not in RELEASES:
        return
    before = RELEASES[:RELEASES.index(writer) + 1]
    for path, value, came in CAME_WITH:
        if came in before:
            continue
        held = _given(doc, path)
        if held is _MISSING or (value is not _ANY and held is not value):
            continue
        what = f"{path[-1]}: null" if value is None else path[-1]
        raise _problem(source, lines.get(path, lines.get(path[:1], 1)), path,
                       f"{what} came with planquad {came}: a log naming planquad {writer} as its writer "
                       f"cannot hold it (that release's loader refused it)")
