"""The air the vehicle flies in, and the aerodynamics it feels there (docs/aerodynamics.md).

A scenario's `aerodynamics:` and `wind:` blocks become one `Air`: the vehicle's coefficients
(planquad.sim.aero.AeroParams), the wind's height-dependent mean (MeanWind, evaluated by the
engines at the vehicle's own height at every stage) and the wind's time-dependent sources
(a time series, turbulence, gusts: each an object with `air(t) -> (n, 3)` [w_X, w_Z, q_g],
a pure function of time and seed). The engines tabulate `Air.table` per block on the
half-step grid, like the legacy forces, and add the wrench planquad.sim.aero.wrench gives to
MjData.xfrc_applied.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import pathlib

import numpy as np

from planquad.sim.aero import AeroParams, MeanWind

MAX_SERIES_BYTES = 1 << 20     # a wind series file, as a waypoint CSV (planquad.reference.waypoints)


@dataclasses.dataclass(frozen=True)
class WindSeries:
    """Wind [w_X, w_Z] (m/s) from a table: linear between its times, held before the first and
    after the last. t (k,) strictly increasing s; w (k, 2)."""

    t: tuple[float, ...]
    w: tuple[tuple[float, float], ...]

    def air(self, t: np.ndarray) -> np.ndarray:
        """[w_X, w_Z, 0] at times t (n,). Shape (n, 3)."""
        t = np.asarray(t, dtype=float)
        times, w = np.asarray(self.t, dtype=float), np.asarray(self.w, dtype=float)
        out = np.zeros((len(t), 3))
        out[:, 0] = np.interp(t, times, w[:, 0])
        out[:, 1] = np.interp(t, times, w[:, 1])
        return out


def _snippet(text: str) -> str:
    """Cells of a CSV for an error line: escaped, bounded (a file not ours is not echoed)."""
    from planquad.printable import printable

    return printable(text, 40)


def read_series(file: pathlib.Path) -> WindSeries:
    """A wind series CSV: a header naming t, w_X, w_Z once each (any order), then one row per time,
    t strictly increasing. ValueError `LINE: problem` for the loader to place (path first)."""
    from planquad.files import read_regular_file

    try:
        raw = read_regular_file(pathlib.Path(file), MAX_SERIES_BYTES, what="wind series CSV file")
        text = raw.decode("utf-8-sig")
        reader = csv.reader(io.StringIO(text, newline=""))
        lines = [(reader.line_num, [cell.strip() for cell in row]) for row in reader
                 if any(cell.strip() for cell in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise ValueError(f"cannot read the wind series: {error}") from None
    names = ("t", "w_X", "w_Z")
    if not lines:
        raise ValueError("1: missing header: expected the columns t, w_X, w_Z")
    line, header = lines[0]
    if sorted(header) != sorted(names):
        raise ValueError(f"{line}: header {_snippet(', '.join(header))}: expected the columns t, w_X, w_Z once each")
    rows = []
    for line, cells in lines[1:]:
        if len(cells) != 3:
            raise ValueError(f"{line}: expected 3 fields (t, w_X, w_Z), got {len(cells)}")
        try:
            row = {name: float(cell) for name, cell in zip(header, cells)}
        except ValueError:
            raise ValueError(f"{line}: expected numbers, got {_snippet(', '.join(cells))}") from None
        if not all(math.isfinite(v) for v in row.values()):
            raise ValueError(f"{line}: expected finite numbers, got {_snippet(', '.join(cells))}")
        if rows and row["t"] <= rows[-1][0]:
            raise ValueError(f"{line}: t = {row['t']:g} s: expected times strictly increasing")
        rows.append((row["t"], row["w_X"], row["w_Z"]))
    if not rows:
        raise ValueError(f"{lines[0][0]}: no rows: expected at least one time t, w_X, w_Z")
    return WindSeries(tuple(r[0] for r in rows), tuple((r[1], r[2]) for r in rows))


@dataclasses.dataclass(frozen=True)
class Air:
    """The aerodynamics (params), the wind's mean (mean) and its time-dependent sources; ground:
    whether the model gets a ground plane (ground effect, or asked for)."""

    params: AeroParams
    mean: MeanWind = MeanWind()
    sources: tuple = ()
    ground: bool = False

    def table(self, t: np.ndarray) -> np.ndarray:
        """The sources' [w_X, w_Z, q_g] summed in their order at times t (n,). Shape (n, 3)."""
        t = np.asarray(t, dtype=float)
        total = np.zeros((len(t), 3))
        for source in self.sources:
            total = total + source.air(t)
        return total
