"""The EKF's predict in C: the full products (ekf.c as of a git revision, by default main's
before the structural products) beside this tree's (A's structural non-zeros only).

    python bench/bench_ekf_predict.py [--before REV] [--samples 1000] [--steps 200] [--repeat 5]

Both ekf.c's are compiled here with the same flags (planquad.sim.native._build) and step the
same filters (n = 6, 7, 10, 11) through planquad_ekf_predict_batch, taken in turn; the fastest
repeat of each is printed (the least preempted), per sample-step, and before / after. Asserts
nothing.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import pathlib
import subprocess
import sys
import tempfile
import time

sys.path[:0] = [str(pathlib.Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

import planquad  # noqa: E402,F401  (the pinned kernels)
from planquad.avionics.estimator import EstimatorOptions, ExtendedKalmanFilter  # noqa: E402
from planquad.sim.native import _build  # noqa: E402
from planquad.sim.native.ekf import EKF_HEADER, EKF_SOURCE, set_filter  # noqa: E402
from planquad.vehicle.params import Vehicle  # noqa: E402


def _compiled(source: str, header: str, folder: pathlib.Path):
    name = "_bench_ekf_" + hashlib.sha256((source + header).encode()).hexdigest()[:12]
    path = _build(name, folder, cdef=header, source=source, what=name)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="be55570", help="git revision of the full products' ekf.c")
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    root = pathlib.Path(__file__).resolve().parents[1]

    def at(rev, path):
        return subprocess.run(["git", "show", f"{rev}:{path.relative_to(root)}"], cwd=root, check=True,
                              capture_output=True, text=True).stdout

    with tempfile.TemporaryDirectory() as folder:
        modules = {"before": _compiled(at(args.before, EKF_SOURCE), at(args.before, EKF_HEADER), pathlib.Path(folder)),
                   "after": _compiled(EKF_SOURCE.read_text(), EKF_HEADER.read_text(), pathlib.Path(folder))}
        S, rng = args.samples, np.random.default_rng(0)
        nominal = Vehicle(mass=0.5, gravity=9.81, inertia=0.01, arm=0.15)
        std = {"position": np.full((2, S), 0.01), "attitude": np.full((1, S), 0.01), "rate": np.full((1, S), 0.01)}
        print(f"S = {S}, {args.steps} predicts, fastest of {args.repeat}; before = {args.before}'s ekf.c")
        for bias, model_error in ((False, False), (True, False), (False, True), (True, True)):
            f = ExtendedKalmanFilter(EstimatorOptions(model_error=model_error), nominal, 1e-3,
                                     rng.normal(0, 0.1, (S, 6)), std, gyro_walk=np.full(S, 1e-3) if bias else None)
            n = f.x.shape[1]
            u = np.ascontiguousarray(np.column_stack([np.full(S, 5.0), rng.normal(0, 0.01, S)]))
            runs, best = {}, {}
            for label, module in modules.items():
                ffi = module.ffi
                filters = ffi.new("planquad_ekf[]", S)
                for i in range(S):
                    set_filter(filters[i], f, i)
                x, P = f.x.copy(), f.P.copy()
                cast = [ffi.cast("double *", a.ctypes.data) for a in (u, x, P)]
                runs[label] = (module.lib.planquad_ekf_predict_batch, filters, cast, x, P)
                best[label] = np.inf
            for _ in range(args.repeat):
                for label, (predict, filters, (cu, cx, cP), x, P) in runs.items():
                    start = time.perf_counter()
                    for _ in range(args.steps):
                        predict(filters, S, cu, cx, cP)
                    best[label] = min(best[label], time.perf_counter() - start)
            same = np.array_equal(runs["before"][4], runs["after"][4])
            per = {k: v / (S * args.steps) * 1e9 for k, v in best.items()}
            print(f"  n = {n:2}: before {per['before']:7.1f} ns, after {per['after']:7.1f} ns per sample-step, "
                  f"before / after {per['before'] / per['after']:5.2f}x (P equal as values: {same})")


if __name__ == "__main__":
    main()
