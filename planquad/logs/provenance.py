"""Where a log came from: the planquad that wrote it, and the nominal model its law used.

A run records, as metadata, the versions it ran with and the nominal model as
resolved (the scenario's `model:` over the MJCF's defaults), so that a log is
understood without the files it was made from. The one route to both.
"""

from __future__ import annotations

import dataclasses

from planquad.logs.format import METADATA_NAME
from planquad.vehicle.params import Vehicle


def run_metadata(log) -> dict[str, str]:
    """The log's planquad metadata record (empty if it has none)."""
    return dict(log.metadata.get(METADATA_NAME, {}))


def written_by(log) -> str:
    """The planquad version that wrote the log ("unknown" if it does not say)."""
    return run_metadata(log).get("planquad", "unknown")


def nominal_vehicle(log) -> Vehicle | None:
    """The nominal model the log's law used, from its metadata; None if it is missing or
    malformed (a log not written by `planquad run`)."""
    meta = run_metadata(log)
    try:
        return Vehicle(**{f.name: float(meta[f"model.{f.name}"]) for f in dataclasses.fields(Vehicle)})
    except (KeyError, ValueError, TypeError):
        return None


def vehicle_metadata(vehicle: Vehicle) -> dict[str, str]:
    """The metadata entries that `nominal_vehicle` reads back exactly (repr round-trips floats)."""
    return {f"model.{f.name}": repr(getattr(vehicle, f.name)) for f in dataclasses.fields(Vehicle)}
