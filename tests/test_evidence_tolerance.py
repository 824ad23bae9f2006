"""`replay --verify --tolerance` proves the records, not only the numbers (attack31).

Up to 0.8.0 a log whose steps differed from the re-simulation in any bit took the tolerance path,
which compared the steps and the summary's numbers and nothing else: one bit flipped in one step
was the key to certifying (exit 0) a log with an attachment planquad never writes
("certificate.txt"), its /tf track deleted, a foreign channel, or a metadata entry changed. Within
a tolerance the numbers may be another MuJoCo's; the records must still be those the run writes.
"""

import pytest
from conftest import circle_log, verify_here
from log_records import rebuilt, records

genuine = circle_log("tolerance_records", 0.3)


def _nudged(genuine, target, edit=None):
    """The log with one bit of one step's message flipped (its x, within 1e-15), and `edit` applied."""
    log = records(genuine.read_bytes())
    steps = [m for m in log.messages if m[0] == "/planquad/step"]
    data = bytearray(steps[100][3])
    data[20] ^= 1
    steps[100][3] = bytes(data)
    if edit is not None:
        edit(log)
    target.write_bytes(rebuilt(log))
    return target


def _verify_within(path, capsys):
    return verify_here(path, capsys, "--tolerance", "1e-6")


def test_a_nudged_step_is_reproduced_within_the_tolerance(genuine, tmp_path, capsys):
    code, out, err = _verify_within(_nudged(genuine, tmp_path / "n.mcap"), capsys)
    assert code == 0, err
    assert "reproduced within 1e-06 (not bit for bit)" in out and "its other records those this run writes" in out


@pytest.mark.parametrize("named, edit", [
    ("it holds an attachment planquad does not write: 'certificate.txt'",
     lambda log: log.attachments.append(["certificate.txt", "text/plain", b"flight-worthy", 0, 0])),
    ("its '/tf' messages (0)", lambda log: setattr(log, "messages", [m for m in log.messages if m[0] != "/tf"])),
    ("it holds a channel planquad does not write: '/approval'",
     lambda log: log.messages.append(["/approval", log.messages[-1][1], 0, b"{}", 0])),
    ("its metadata record 'planquad' differs", lambda log: log.metadata[0][1].update(scenario="case_a")),
])
def test_a_nudged_step_opens_no_door_to_other_records(genuine, tmp_path, capsys, named, edit):
    code, _, err = _verify_within(_nudged(genuine, tmp_path / "f.mcap", edit), capsys)
    assert code == 1 and named in err, err
