"""A sweep's Parquet table is read only as planquad writes it (attack31).

Up to 0.8.0 `sweep --verify` checked the row groups' total_byte_size, a number in the file's own
footer, against the table's size limit: a 14.7 KB results.parquet whose footer said 1000 bytes
for 300 MB of zstd pages took 1 GB of memory before any row was checked (a 450 KB one, under the
limit of a 4-sample sweep, ~35 GB). Now a column compressed otherwise than planquad writes it
(snappy, at most ~22-fold, or none) is refused before a page is read, and so is a table of more
rows than the sweep has; one line, no traceback. And a summary.json claiming 1,000,000 samples
(what --verify draws without --samples) is checked against the table's rows before the draw.
"""

import shutil
import struct

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from planquad.cli.app import main

SCENARIO = ("duration: 0.05\ntrajectory: {type: circle, radius: 1.0, period: 12.566}\n"
            "sweep: {samples: 3, seed: 4, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n")


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    here = tmp_path_factory.mktemp("parquet")
    (here / "s.yaml").write_text(SCENARIO)
    assert main(["sweep", str(here / "s.yaml"), "-o", str(here / "out")]) == 0
    return here


def _verify(folder, capsys, *options):
    code = main(["sweep", str(folder / "s.yaml"), "-o", str(folder / "out"), "--verify", *options])
    out, err = capsys.readouterr()
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip() and not line.startswith("verify:")]
    assert "Traceback" not in err and len(lines) <= 1, err
    return code, out, lines[0] if lines else ""


def _footer_claiming(path, real: int, claimed: int) -> None:
    """The file's footer with each varint `real` (zigzag, as Thrift writes an i64) replaced by
    `claimed`, padded to the same length: the sizes a forger states."""
    data = bytearray(path.read_bytes())
    length = struct.unpack("<I", data[-8:-4])[0]
    start = len(data) - 8 - length

    def varint(n: int, width: int | None = None) -> bytes:
        out = []
        while True:
            out.append(n & 0x7F)
            n >>= 7
            if not n and (width is None or len(out) >= width):
                break
        return bytes(b | 0x80 for b in out[:-1]) + bytes(out[-1:])

    target = varint(real << 1)
    data[start:start + length] = bytes(data[start:start + length]).replace(target, varint(claimed << 1, len(target)))
    path.write_bytes(bytes(data))


def test_a_genuine_table_verifies(made, capsys):
    assert _verify(made, capsys)[0] == 0


def test_a_table_whose_footer_understates_its_zstd_pages_is_refused_before_reading_them(made, tmp_path, capsys):
    folder = tmp_path / "f"
    shutil.copytree(made, folder)
    path = folder / "out" / "results.parquet"
    pq.write_table(pa.table({"sample": ["a" * (1 << 20)] * 40}), path, compression="zstd", use_dictionary=False)
    real = pq.ParquetFile(path).metadata.row_group(0).total_byte_size
    _footer_claiming(path, real, 1000)
    assert pq.ParquetFile(path).metadata.row_group(0).total_byte_size == 1000     # the forged claim
    code, _, err = _verify(folder, capsys, "--samples", "3", "--seed", "4")     # not summary.json's
    assert code == 2 and "column 'sample' is compressed with ZSTD; planquad writes SNAPPY or UNCOMPRESSED" in err


def test_a_table_of_more_rows_than_the_sweep_is_refused_before_reading_them(made, tmp_path, capsys):
    folder = tmp_path / "g"
    shutil.copytree(made, folder)
    path = folder / "out" / "results.parquet"
    table = pq.read_table(path)
    pq.write_table(pa.concat_tables([table] * 1000), path)
    code, _, err = _verify(folder, capsys, "--samples", "3", "--seed", "4")
    assert code == 1 and "results.parquet: 3000 rows, the sweep has 3" in err
    code, _, err = _verify(folder, capsys)      # the samples summary.json records: counted first
    assert code == 1 and "summary.json: 3 samples, but results.parquet holds 3000 rows" in err


def test_a_summary_claiming_a_million_samples_is_refused_before_they_are_drawn(made, tmp_path, capsys):
    """summary.json's samples decide what `--verify` draws when --samples is not given: a forged
    1,000,000 made it draw and check a million samples (> 2 min here, ~23 min in all) before its
    3-row table was found short. The table's rows are counted first."""
    import json

    folder = tmp_path / "h"
    shutil.copytree(made, folder)
    path = folder / "out" / "summary.json"
    summary = json.loads(path.read_text())
    assert summary["samples"] == 3
    path.write_text(json.dumps({**summary, "samples": 1_000_000}))
    code, _, err = _verify(folder, capsys)
    assert code == 1 and "summary.json: 1000000 samples, but results.csv holds 3 rows" in err
