"""The EKF's step in C (planquad/sim/native/ekf.c) against its numpy reference, at S = 1 and S = 1000.

    python bench/bench_ekf.py [--repeat 5] [--steps 200]

One step is what the flight computer does at a step: predict, update with the channels that
measure (position, attitude and rate; the gyro's bias where it is in the state) and the NEES.
"every step": all three channels at every step; "fc rates": scenarios/flight_computer.yaml's
(position at 100 Hz, attitude and rate at 500 Hz, h = 1 ms). Two layouts: n = 7 (the default
filter with a rate channel: the gyro's bias) and n = 11 (scenarios/flight_computer.yaml: bias
and model error). Columns: 0.6.0's numpy filter (numpy_solve: LAPACK's solve for the gain and
the NEES, which the fixed-order LDLᵀ replaced), this numpy filter, and the C through cffi's
batch entries with every pointer cast once (so at S = 1 the figure includes cffi's calls,
~0.1-0.3 µs each, which the flight computer's native loop does not pay); per step and per
sample-step; numpy / C; and the C per sample-step over bare mj_step of Case B's model (the
issue's baseline). The repeats are taken in turn and the fastest of each is printed (the least
preempted: on a loaded machine a median is mostly the other processes). Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import time

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1]), str(pathlib.Path(__file__).parent)]

import planquad  # noqa: E402,I001  (before numpy: the pinned kernels)
import numpy as np  # noqa: E402
from bench_speed import bare_stepping  # noqa: E402  (this folder)
from planquad.avionics.estimator import EstimatorOptions, ExtendedKalmanFilter  # noqa: E402
from planquad.experiments.assemble import plant_for  # noqa: E402
from planquad.sim.native import ekf  # noqa: E402
from planquad.vehicle.params import Vehicle  # noqa: E402

CHANNELS = {"position": 2, "attitude": 1, "rate": 1}


def _filters(S: int, model_error: bool, *, numpy_solve: bool = False):
    rng = np.random.default_rng(0)
    nominal = Vehicle(mass=1.0, gravity=1.0, inertia=1.0, arm=1.0)
    std = {name: rng.uniform(0.001, 0.01, (c, S)) for name, c in CHANNELS.items()}
    options = EstimatorOptions(model_error=model_error, numpy_solve=numpy_solve)
    f = ExtendedKalmanFilter(options, nominal, 0.001, rng.normal(0, 0.01, (S, 6)), std, gyro_walk=np.full(S, 1e-3))
    return f, (None if numpy_solve else ekf.NativeFilter(f))


def _inputs(S: int, steps: int):
    rng = np.random.default_rng(1)
    u = [np.ascontiguousarray(np.column_stack([rng.uniform(0.9, 1.1, S), rng.normal(0, 0.01, S)])) for _ in range(steps)]
    z = [{name: rng.normal(0, 0.01, (c, S)) for name, c in CHANNELS.items()} for _ in range(steps)]
    return u, z, np.zeros((S, 6))


def measured(k: int, every: bool) -> tuple[str, ...]:
    """The channels that measure at step k: all of them, or scenarios/flight_computer.yaml's
    rates at h = 1 ms (position at 100 Hz, attitude and rate at 500 Hz)."""
    if every:
        return tuple(CHANNELS)
    return (("position",) if k % 10 == 0 else ()) + (("attitude", "rate") if k % 2 == 0 else ())


def numpy_steps(f, u, z, x_true, every: bool = True) -> None:
    for k in range(len(u)):
        f.predict(u[k])
        for name in measured(k, every):
            f.update(name, z[k][name])
        f.nees(x_true)


def c_steps(c, u, z, x_true, every: bool = True) -> float:
    """The batch entries with every pointer cast before the loop."""
    lib, ffi = c.module.lib, c.module.ffi
    ptr = lambda a, t="double *": ffi.cast(t, a.ctypes.data)       # noqa: E731
    rows = {name: np.array(r, dtype=np.int32) for name, r in (("position", (0, 2)), ("attitude", (4,)), ("rate", (5,)))}
    rows_p = {name: ptr(r, "int *") for name, r in rows.items()}
    bias = {name: (6 if c.bias and name == "rate" else -1) for name in CHANNELS}
    zc = [{name: np.ascontiguousarray(v.T) for name, v in zk.items()} for zk in z]
    zp = [{name: ptr(v) for name, v in zk.items()} for zk in zc]
    up = [ptr(a) for a in u]
    rp = {name: ptr(r) for name, r in c.R.items()}
    xp, Pp, tp = ptr(c.x), ptr(c.P), ptr(x_true)
    out = np.empty(c.S)
    op = ptr(out)
    S, filters = c.S, c.filters
    start = time.perf_counter()
    for k in range(len(u)):
        lib.planquad_ekf_predict_batch(filters, S, up[k], xp, Pp)
        for name in measured(k, every):
            lib.planquad_ekf_update_batch(filters, S, CHANNELS[name], rows_p[name], bias[name], zp[k][name], rp[name],
                                          xp, Pp)
        lib.planquad_ekf_nees_batch(filters, S, xp, Pp, tp, op)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}; "
          f"{args.steps} steps a repeat, fastest of {args.repeat}")
    print(f"{'channels':10} {'layout':8} {'S':>5} {'0.6 numpy':>10} {'numpy us/step':>14} {'C us/step':>10} {'numpy us/sample':>16} "
          f"{'C us/sample':>12} {'numpy / C':>10} {'C / bare':>10}")
    case_b = planquad.load_scenario("scenarios/case_b.yaml")
    bare = bare_stepping(plant_for(case_b).model, 2000)
    bare_seconds = []
    for every, model_error, S in [(e, m, S) for e in (True, False) for m in (False, True) for S in (1, 1000)]:
        label = "every step" if every else "fc rates"
        steps = args.steps if S == 1 else max(10, args.steps // 20)
        u, z, x_true = _inputs(S, steps)
        timings = {"numpy": [], "C": [], "old": []}
        for _ in range(args.repeat):
            start = time.perf_counter()
            bare()
            bare_seconds.append((time.perf_counter() - start) / 2000)
            old, _ = _filters(S, model_error, numpy_solve=True)      # 0.6.0's reference: LAPACK's solve
            start = time.perf_counter()
            numpy_steps(old, u, z, x_true, every)
            timings["old"].append((time.perf_counter() - start) / steps)
            f, c = _filters(S, model_error)
            start = time.perf_counter()
            numpy_steps(f, u, z, x_true, every)
            timings["numpy"].append((time.perf_counter() - start) / steps)
            timings["C"].append(c_steps(c, u, z, x_true, every) / steps)
        t_old, t_np, t_c = (min(timings[k]) for k in ("old", "numpy", "C"))   # the fastest: least preempted
        n = f.x.shape[1]
        print(f"{label:10} n = {n:<4} {S:>5} {t_old * 1e6:10.1f} {t_np * 1e6:14.1f} {t_c * 1e6:10.2f} "
              f"{t_np / S * 1e6:16.3f} {t_c / S * 1e6:12.3f} {t_np / t_c:10.1f} {t_c / S / min(bare_seconds):10.2f}")
    print(f"bare mj_step of Case B's model: {min(bare_seconds) * 1e6:.2f} us/step (fastest of "
          f"{len(bare_seconds)}, taken in turn with the rest)")

if __name__ == "__main__":
    main()
