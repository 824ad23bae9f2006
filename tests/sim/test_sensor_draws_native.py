"""The sensors' normals drawn in C (avionics.c: Philox4x64-10 and Box-Muller per measurement)
are planquad.avionics.sensors._normals' bit for bit: random seeds (up to 2⁶⁴ − 1), channels and
measurement numbers (to 10¹²), compared as int64 views."""

import numpy as np
import pytest

from planquad.avionics.sensors import _normals


def test_the_c_draws_are_the_sensor_banks_bit_for_bit():
    from planquad.errors import NativeUnavailable
    from planquad.sim.native import load

    try:
        module = load()
    except NativeUnavailable as error:
        pytest.skip(f"no native law here: {error}")
    rng = np.random.default_rng(25)
    out = np.empty(4)
    pointer = module.ffi.cast("double *", out.ctypes.data)
    cases = [(0, 0, 0), (2**64 - 1, 2, 10**12)] + [
        (int(rng.integers(0, 2**63)) * int(rng.integers(1, 3)) - int(rng.integers(0, 2)), int(rng.integers(0, 3)),
         int(rng.choice([rng.integers(0, 5000), rng.integers(0, 10**12)]))) for _ in range(300)]
    for seed, channel, m in cases:
        seed %= 2**64
        module.lib.planquad_sensor_normals(seed, channel, m, pointer)
        expected = _normals(seed, channel, m, 1)[0]
        assert (out.view(np.int64) == expected.view(np.int64)).all(), (seed, channel, m)
    # a run of consecutive measurements, as the bank draws them in blocks
    block = _normals(7, 1, 1000, 64)
    for j in range(64):
        module.lib.planquad_sensor_normals(7, 1, 1000 + j, pointer)
        assert (out.view(np.int64) == block[j].view(np.int64)).all()
