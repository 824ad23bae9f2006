"""Re-timing a scenario's reference (`planquad check --retime`, `planquad.retime`).

The maths is planquad.reference.retime; here the scenario around it: the nominal model and the
plant's rotor limits it is held to, the re-timed scenario (a `type: retimed` trajectory around
the original block, the run lengthened to match), verified by the same pre-flight check
`planquad check` runs, and written where asked.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

from planquad.errors import InfeasibleReference, OutputError, ScenarioError
from planquad.experiments.assemble import feedforward_inversion
from planquad.reference import feasibility
from planquad.reference.retime import Retiming, retime_uniform, retime_varying
from planquad.scenario import overrides
from planquad.scenario.model import Scenario

RETIMABLE = ("hover", "circle", "figure_eight", "waypoints", "rest_to_rest", "csv")
SUFFIX = "_retimed"


@dataclasses.dataclass(frozen=True)
class RetimeReport:
    """What re-timing found: the uniform slow-down, the time-varying map (None: not tried), and
    the re-timed scenario (`scenario`: the varying one where it is shorter, else the uniform
    one; the original where it already keeps the margin)."""

    original: Scenario
    margin: float
    uniform: Retiming
    varying: Retiming | None
    scenario: Scenario

    @property
    def chosen(self) -> Retiming:
        """The re-timing `scenario` flies."""
        return self.varying if self.varying is not None and self.varying.kind == "varying" else self.uniform

    @property
    def needed(self) -> bool:
        """Whether the reference had to be slowed down at all."""
        return self.uniform.ratio > 1.0

    def write(self, path: str | os.PathLike, *, force: bool = False) -> pathlib.Path:
        """The re-timed scenario as YAML at `path` (never over a file unless force). Files it names
        (a CSV reference, a model_file) are rewritten relative to the new file's folder."""
        from planquad.files import written_atomically

        path = pathlib.Path(path)
        if (path.exists() or path.is_symlink()) and not force:     # a dangling link too
            raise OutputError(f"{path}: exists; pass --force (force=True) to overwrite it")
        text, copies = _moved_text(self.scenario, path.parent, f"{path.stem}-files")
        # As every output: never through a link planted at `path` (path.write_text followed one,
        # dangling or not, and wrote wherever it pointed), written whole or not at all.
        try:
            for name, data in copies.items():     # files outside the new folder: copied beside it
                from planquad.files import made_folder

                made_folder((path.parent / name).parent, own=True)
                with written_atomically(path.parent / name) as partial:
                    partial.write_bytes(data)
            with written_atomically(path) as partial:
                partial.write_text(text)
        except OSError as error:        # a missing folder, no permission: one line, not a traceback
            raise OutputError(f"{path}: cannot write the re-timed scenario "
                              f"({error.strerror or error})") from None
        return path


def retime(scenario: Scenario, *, margin: float = 0.1, uniform: bool = False, intervals: int = 24) -> RetimeReport:
    """Re-time the scenario's reference so that its nominal feedforward keeps each rotor thrust
    `margin` (a fraction of thrust_max - thrust_min) inside the plant's limits. uniform: only
    the uniform slow-down. InfeasibleReference (exit 1) where no re-timing can; ScenarioError
    (exit 2) for a margin out of range or a reference that is code (type python or object)."""
    block = overrides.document(scenario).get("trajectory") or {"type": "circle"}
    kind = block.get("type") if isinstance(block, dict) else None
    if kind not in RETIMABLE:
        raise ScenarioError(f"{scenario.where('trajectory')}: trajectory: re-timing wraps the reference's block "
                            f"in a `type: retimed` one, which holds data only: expected one of "
                            f"{', '.join(RETIMABLE)}, got type {kind!r}" +
                            ("; re-time its own reference instead" if kind == "retimed" else ""))
    if not (isinstance(margin, (int, float)) and 0 <= margin < 0.5):
        raise ScenarioError(f"margin: expected a fraction of the rotor range from 0 to below 0.5, got {margin!r}")
    common = dict(span=scenario.duration, timestep=scenario.timestep, margin=float(margin))
    found = retime_uniform(scenario.trajectory, scenario.model, scenario.actuator, **common)
    if found.ratio <= 1.0:                         # already flyable with the margin
        return RetimeReport(scenario, float(margin), found, None, scenario)
    # The drag-aware feedforward needs the reference to C^6; the time-varying map is C^5: uniform only.
    drag_aware = feedforward_inversion(scenario) is not None
    varying = None if uniform or drag_aware else retime_varying(
        scenario.trajectory, scenario.model, scenario.actuator, start=found, intervals=intervals, **common)
    report = RetimeReport(scenario, float(margin), found, varying, scenario)
    retimed = _retimed_scenario(scenario, block, report.chosen, float(margin))
    check = feasibility.check(retimed.trajectory, retimed.model, duration=retimed.duration,
                              timestep=retimed.timestep, actuator=retimed.actuator,
                              inversion=feedforward_inversion(retimed))    # the check `planquad check` runs
    if not check.flyable and drag_aware:           # the search holds the paper's inversion, without the drag
        raise InfeasibleReference(
            f"the re-timed reference ({report.chosen.ratio:.4f}x, uniform) fails the drag-aware pre-flight "
            f"check: {check.violation.message()}; re-timing keeps the margin on the paper's inversion, "
            f"which leaves the rotor drag out: give a larger --margin")
    if not check.flyable:                          # verified already: a bug if this is ever reached
        raise InfeasibleReference(f"the re-timed reference fails the pre-flight check: {check.violation.message()}")
    return dataclasses.replace(report, scenario=retimed)


def _retimed_scenario(scenario: Scenario, block: dict, chosen: Retiming, margin: float) -> Scenario:
    document = overrides.document(scenario)
    name = scenario.name[:128 - len(SUFFIX)] + SUFFIX
    fields = {"name": name, "duration": chosen.duration,
              "trajectory": {"type": "retimed", "reference": block, "duration": chosen.duration,
                             "rates": list(chosen.time_map.rates)}}
    if isinstance(document.get("description"), str):    # 'refused by check and run' no longer holds
        fields["description"] = (f"{document['description']} (re-timed by planquad check --retime: "
                                 f"{chosen.kind}, {chosen.ratio:.4f}x the duration)")
    if "log" in document:       # never the original's log
        log = pathlib.PurePosixPath(str(document["log"]))
        fields["log"] = str(log.with_name(log.stem + SUFFIX + (log.suffix or ".mcap")))
    from planquad.printable import printable      # one comment line, whatever the file's name holds

    header = (f"# {printable(scenario.source, None)}, re-timed by planquad (margin {margin:g} of the rotor range): "
              f"{chosen.kind}, {chosen.ratio:.4f}x the duration ({chosen.span:g} s -> {chosen.duration:g} s)\n")
    return scenario.with_overrides(fields, header=header)


def _moved_text(scenario: Scenario, folder: pathlib.Path, files: str) -> tuple[str, dict[str, bytes]]:
    """The scenario's text with its file names (a CSV reference, model_file) rewritten for a file
    in `folder`, and the files to copy beside it: a file the new folder does not hold (a
    scenario reads its own folder and below only) is copied to files/<name> (its bytes here)."""
    from planquad.experiments.run import _carried

    document = overrides.document(scenario)
    here = scenario.path.parent if scenario.path is not None else pathlib.Path(".")
    moved, copies = {}, {}
    reference = (document.get("trajectory") or {}).get("reference") or {}
    series = ((document.get("wind") or {}).get("series") or {}) if isinstance(document.get("wind"), dict) else {}
    for field, value in (("trajectory.reference.file", reference.get("file") if reference.get("type") == "csv"
                          else None), ("model_file", document.get("model_file")),
                         ("wind.series.file", series.get("file") if isinstance(series, dict) else None)):
        if not isinstance(value, str):
            continue
        relative = os.path.relpath(here / value, folder)
        if os.path.isabs(value) or relative.split(os.sep)[0] == "..":
            name = f"{files}/{pathlib.PurePath(value).name}"
            name = name if name not in copies else f"{files}/{field.replace('.', '_')}_{pathlib.PurePath(value).name}"
            copies[name] = _carried(here / value, field)
            moved[field] = name
        else:
            moved[field] = relative
    if not moved or os.path.realpath(here) == os.path.realpath(folder):
        return scenario.to_yaml(), {}
    return overrides.to_text(overrides.set_fields(document, moved),
                             header=scenario.text.partition("\n")[0] + "\n"), copies
