"""Facts of the native sources that no twin test can see: one block of C per concept.

The twin tests hold each C path to its numpy reference bit for bit, but two copies of the same
block in C pass them just as well, until one copy is mended and the other is not."""

from pathlib import Path

NATIVE = Path(__file__).resolve().parents[2] / "planquad" / "sim" / "native"


def _sources() -> dict[str, str]:
    return {path.name: path.read_text() for path in sorted(NATIVE.glob("*.c"))}


def test_the_batch_rows_rotor_drive_is_written_once():
    """The motors' drive of a batch row (omega_dot into ctrl, the battery's current, the logged
    motor row) is law.c's drive_rotors, which the sampled engine's step and the flight
    computer's loop (avionics.c) both call: no unit writes the block itself."""
    sources = _sources()
    writes = {name: text.count("rec_motor[(k * ") for name, text in sources.items()}
    assert sum(writes.values()) == 1 and writes["law.c"] == 1, writes
    assert sum(text.count("static void drive_rotors(") for text in sources.values()) == 1
    calls = {name: text.count("drive_rotors(") for name, text in sources.items()}
    assert calls["law.c"] == 2 and calls["avionics.c"] == 1, calls   # its definition and two calls
