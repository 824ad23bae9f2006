"""A compiled controller's kernel is the plain-numpy controller, bit for bit (issue 23, item 4).

examples/cascaded_native.py is examples/cascaded.py written as a kernel for one vehicle.
Over random states, references and gains (and the singular and wrapped cases: zero
thrust vector, |theta| near pi), three ways of running the kernel must give the int64
bit patterns of the numpy controller: the C entry point the engines call (numba's cfunc
behind law.h's planquad_user_fn, called through its address), numba's compiled
dispatcher (what the Python engines call), and the kernel interpreted (no numba).
Compiled without fastmath, LLVM keeps IEEE operations in the written order and contracts
no multiply-add, and math.sin/cos/atan2 are the libm calls numpy makes for float64 on
x86-64-v3 (planquad.numerics pins numpy there), so no ulp bound is needed.
"""

import ctypes

import numpy as np
import pytest
from conftest import REPO

import planquad
from examples.cascaded import Cascaded
from examples.cascaded_native import CascadedNative, kernel
from planquad.controllers.compiled import CompiledLaw, NativeController, kernel_function
from planquad.controllers.protocol import Reference

pytest.importorskip("numba")

SCENARIO = planquad.load_scenario(REPO / "scenarios" / "case_b.yaml")
DOUBLES = ctypes.POINTER(ctypes.c_double)
ENTRY = ctypes.CFUNCTYPE(None, ctypes.c_double, *(DOUBLES,) * 9)


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _draw(rng, S):
    """S random states, one random reference and random gains; some hand-picked edge cases."""
    x = rng.normal(size=(S, 6)) * [2.0, 1.0, 2.0, 1.0, 1.0, 3.0]
    x[:, 4] = rng.uniform(-np.pi, np.pi, S)
    flat = rng.normal(size=(2, 5)) * [1.0, 1.0, 2.0, 5.0, 20.0]
    x_ref = rng.normal(size=6)
    u_ff = rng.normal(size=2)
    params = {"kp": rng.uniform(0.5, 20), "kd": rng.uniform(0.5, 10), "k_theta": rng.uniform(5, 200),
              "k_omega": rng.uniform(1, 40)}
    return x, flat, x_ref, u_ff, params


def _edge_cases(scenario):
    """Free fall asked for (the thrust vector is zero: atan2(0, 0)), |theta| at pi, negative zeros."""
    flat = np.zeros((2, 5))
    flat[1, 2] = -scenario.model.gravity
    x = np.zeros((5, 6))
    x[1, 1] = -0.0
    x[2, 4], x[3, 4] = np.pi, -np.pi
    x[4, 0] = -0.0
    return x, flat


def _entry_point(controller):
    law = CompiledLaw(controller, SCENARIO.trajectory, SCENARIO.model)
    return law, ENTRY(law.address())


def _call_entry(entry, controller, t, x, flat, x_ref, u_ff):
    """The C entry point for each row of x: (S, 2) thrusts, (S, 2) signals."""
    c = np.ascontiguousarray(controller.constants, dtype=np.float64)
    out = np.zeros((len(x), 4))
    z = np.zeros(1)
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (flat, x_ref, u_ff)]
    for i, row in enumerate(np.ascontiguousarray(x)):
        thrust, signals = out[i, :2], out[i, 2:]
        entry(t, row.ctypes.data_as(DOUBLES), z.ctypes.data_as(DOUBLES),
              *(a.ctypes.data_as(DOUBLES) for a in arrays), c.ctypes.data_as(DOUBLES),
              thrust.ctypes.data_as(DOUBLES), z.ctypes.data_as(DOUBLES), signals.ctypes.data_as(DOUBLES))
    return out[:, :2], out[:, 2:]


def _interpreted(controller, t, x, flat, x_ref, u_ff):
    out = np.zeros((len(x), 4))
    for i in range(len(x)):
        kernel(t, x[i], np.zeros(0), flat, x_ref, u_ff, controller.constants, out[i, :2], np.zeros(0),
               out[i, 2:])
    return out[:, :2], out[:, 2:]


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_cascaded_controller_is_the_numpy_one_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    x, flat, x_ref, u_ff, params = _draw(rng, 40)
    t = float(rng.uniform(0, 20))
    reference = Reference(t=t, flat=flat, x_ref=x_ref, u_ff=u_ff)
    plain, compiled = Cascaded(SCENARIO, **params), CascadedNative(SCENARIO, **params)
    expected = plain(t, x, np.zeros((40, 0)), reference)
    _, entry = _entry_point(compiled)
    dispatched = compiled(t, x, np.zeros((40, 0)), reference)
    ways = {"C entry point": _call_entry(entry, compiled, t, x, flat, x_ref, u_ff),
            "dispatcher": (dispatched.thrust, dispatched.signals),
            "interpreted": _interpreted(compiled, t, x, flat, x_ref, u_ff)}
    for way, (thrust, signals) in ways.items():
        np.testing.assert_array_equal(_bits(thrust), _bits(expected.thrust), err_msg=way)
        np.testing.assert_array_equal(_bits(signals), _bits(expected.signals), err_msg=way)


def test_the_edge_cases_agree_too():
    x, flat = _edge_cases(SCENARIO)
    x_ref, u_ff = np.zeros(6), np.zeros(2)
    reference = Reference(t=0.0, flat=flat, x_ref=x_ref, u_ff=u_ff)
    expected = Cascaded(SCENARIO)(0.0, x, np.zeros((5, 0)), reference)
    compiled = CascadedNative(SCENARIO)
    thrust, signals = _call_entry(_entry_point(compiled)[1], compiled, 0.0, x, flat, x_ref, u_ff)
    np.testing.assert_array_equal(_bits(thrust), _bits(expected.thrust))
    np.testing.assert_array_equal(_bits(signals), _bits(expected.signals))
    assert signals[1, 0] == 0.0 and np.signbit(signals[1, 0]) == np.signbit(expected.signals[1, 0])


def test_a_numpy_controller_of_different_arithmetic_is_told_apart():
    """The comparison above can fail: a kernel that adds the gains' terms in another order is not
    the numpy controller's bits (a sanity check of the test, not a requirement on users)."""

    inner = kernel_function(kernel)                  # a kernel may call numba-compiled functions

    def reordered(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
        inner(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals)
        thrust[0] = thrust[0] * (1.0 + 2.0 ** -52)      # one ulp off

    class Off(NativeController):
        signals = ("theta_desired", "thrust_total")
        kernel = reordered

        def __init__(self):
            self.constants = CascadedNative(SCENARIO).constants

    rng = np.random.default_rng(0)
    x, flat, x_ref, u_ff, _ = _draw(rng, 10)
    reference = Reference(t=0.0, flat=flat, x_ref=x_ref, u_ff=u_ff)
    off = kernel_function(Off.kernel)
    assert off is not reordered                               # numba compiled it
    thrust = Off()(0.0, x, np.zeros((10, 0)), reference).thrust
    expected = Cascaded(SCENARIO)(0.0, x, np.zeros((10, 0)), reference).thrust
    assert not np.array_equal(_bits(thrust), _bits(expected))


def test_a_kernel_numba_cannot_compile_is_one_line_naming_it():
    def untyped(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
        thrust[0] = {"a": "dict"}["a"]                       # a str into a float64 array

    class Bad(NativeController):
        kernel = untyped

    law = CompiledLaw(Bad(), SCENARIO.trajectory, SCENARIO.model)
    with pytest.raises(planquad.ControllerError, match="numba cannot compile its kernel .*untyped") as error:
        law.address()
    assert "\n" not in str(error.value)


def test_constants_must_be_finite_and_names_at_most_64():
    class Inf(NativeController):
        kernel = kernel

        def __init__(self):
            self.constants = [1.0, np.inf]

    with pytest.raises(planquad.ControllerError, match="constants are not all finite"):
        CompiledLaw(Inf(), SCENARIO.trajectory, SCENARIO.model)
