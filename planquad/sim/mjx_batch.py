"""The MJX engine: the sampled law and the sweep's metrics as JAX functions over S plants.

The twin of planquad.sim.sampled for the built-in tracking law alone: the law is
evaluated at each physics step's start from the same tabulated x_ref, u_ff and K
(TrackingLaw.tabulate, one block of steps at a time, shared by every sample), held
over the step, mixed to rotor commands by eq. (6) with the nominal arm, clamped by
MuJoCo's ctrlrange and lagged by the rotors' `filter` act, and stepped by MJX
(mujoco-mjx on JAX): `jax.lax.scan` over the steps of a block, `jax.vmap` over the
samples (each its own mjx.Model leaves where the plants differ: mass, inertia, gravity,
arm, lag, gain, limits), `jax.jit` over both, on whatever device JAX has
(jax.devices()[0]: the CPU here, a GPU where one is installed, with no code change).

Each step's verdict (non-finite state, position error beyond the bound) and the metrics
(planquad.sim.metrics.TrackingStats' sums and maxima) are carried through the scan in
time order, as the Batch engine measures them. Not bit-exact with it: XLA fuses and
orders floating-point operations its own way and MJX's RK4 is its own code, so the
tables agree to the tolerance docs/sweeps.md states, measured per column
(tests/sim/test_mjx_batch.py). MJX has no MuJoCo warnings: a state that blows up is
caught as non-finite, or by the position bound, one step later at most.

JAX computes in float64 here (`jax_enable_x64` is switched on at import: in float32 the
tracking errors of 1e-2 m would carry errors of 1e-6 relative, and the comparison with
the Batch engine would measure float32, not the engine).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable, Sequence

import numpy as np

from planquad.errors import EngineUnavailable

try:
    import jax
except ImportError as error:          # the optional extra: planquad[mjx]
    raise EngineUnavailable("the MJX engine needs JAX and MuJoCo MJX: pip install 'planquad[mjx]' "
                            f"({error})") from None
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

try:
    import contextlib
    import io

    # mujoco.mjx prints "Failed to import warp: ..." on stdout where warp-lang (its optional GPU
    # backend, not used here) is absent: kept off planquad's output.
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx  # noqa: E402
except ImportError as error:
    raise EngineUnavailable(f"the MJX engine needs mujoco-mjx: pip install 'planquad[mjx]' ({error})") from None

from planquad.sim.plant import Plant  # noqa: E402
from planquad.sim.verdict import reason, singular_point  # noqa: E402

BLOCK_STEPS = 2000          # steps per scan: the law's table of one block, as the Batch engine cuts them


def device() -> str:
    """The JAX device the engine runs on, in words ("cpu:0", "cuda:0 (NVIDIA H100 ...)")."""
    d = jax.devices()[0]
    kind = getattr(d, "device_kind", "")
    return f"{d.platform}:{d.id}" + (f" ({kind})" if kind and kind.lower() != d.platform else "")


def batched_model(plants: Sequence[Plant]):
    """(mjx.Model with a leading sample axis on the leaves where the plants differ, (its treedef,
    the vmap in_axes of each leaf: 0 or None)). The plants share one structure (what MJX keeps
    static); leaves equal in every plant stay unbatched.

    mjx.put_model runs once (0.03–0.1 s a model here): the other plants' leaves are read from
    their MjModel by the leaf's name (body_mass, opt.gravity, ...), each reading checked to
    reproduce put_model's leaf on the first plant; leaves with no MjModel name (the solver's
    private options) are checked equal on the last plant's put_model, else every plant is put."""
    first = mjx.put_model(plants[0].model, impl="jax")
    paths, tree = jax.tree_util.tree_flatten_with_path(first)
    leaves = [leaf for _, leaf in paths]
    names = [tuple(getattr(key, "name", None) for key in path) for path, _ in paths]

    def read(model, k):
        value = model
        for name in names[k]:
            value = getattr(value, name, None) if name is not None and not name.startswith("_") else None
            if value is None:
                return None
        leaf = np.asarray(leaves[k])
        value = np.asarray(value)
        return value.astype(leaf.dtype).reshape(leaf.shape) if value.size == leaf.size else None

    named = [read(plants[0].model, k) is not None and
             np.array_equal(read(plants[0].model, k), np.asarray(leaves[k]), equal_nan=True)
             for k in range(len(leaves))]
    if len(plants) > 1 and not all(named):
        last = jax.tree_util.tree_leaves(mjx.put_model(plants[-1].model, impl="jax"))
        if any(not ok and not np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
               for ok, a, b in zip(named, leaves, last)):
            rows = [jax.tree_util.tree_leaves(mjx.put_model(p.model, impl="jax")) for p in plants]
            return _stacked(tree, [[np.asarray(r[k]) for r in rows] for k in range(len(leaves))], leaves)
    columns = [[np.asarray(leaf)] + ([read(p.model, k) for p in plants[1:]] if ok else
                                     [np.asarray(leaf)] * (len(plants) - 1))
               for k, (leaf, ok) in enumerate(zip(leaves, named))]
    return _stacked(tree, columns, leaves)


def _stacked(tree, columns: list[list[np.ndarray]], leaves: list):
    """The model of the leaves' columns (one value per plant): stacked where they differ."""
    batched, axes = [], []
    for values, leaf in zip(columns, leaves):
        if all(np.array_equal(v, values[0], equal_nan=True) for v in values[1:]):
            batched.append(leaf)
            axes.append(None)
        else:
            batched.append(jnp.asarray(np.stack(values)))
            axes.append(0)
    return jax.tree_util.tree_unflatten(tree, batched), (tree, tuple(axes))


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where the engine reads and writes, the same in every plant: x's indices into
    concatenate(qpos, qvel), the rotors' actuator ids, their filters' act addresses (lag)."""

    state: tuple[int, ...]
    rotors: tuple[int, ...]
    rotor_act: tuple[int, ...] | None

    @classmethod
    def of(cls, plant: Plant) -> "Layout":
        return cls(tuple(int(i) for i in plant.index.state), tuple(int(i) for i in plant.index.actuators),
                   tuple(int(i) for i in plant.rotor_act_index()) if plant.lagged else None)




@functools.lru_cache(maxsize=16)
def _block_function(layout: Layout, axes: tuple):
    """jit(vmap(scan)): one block of steps for every sample. Arguments: the batched model, the
    batched mjx.Data, the carry (the metrics and verdicts, each with a sample axis), the per-sample limits and
    gains, then the block's shared tables and constants. Cached by the layout and which model
    leaves are batched (axes: (treedef, in_axes per leaf)), so that every loop of one shape
    reuses one compilation (jit compiles once per argument shape)."""
    model_axes = jax.tree_util.tree_unflatten(*axes)
    state = np.array(layout.state)
    rotors = np.array(layout.rotors)
    rotor_act = None if layout.rotor_act is None else np.array(layout.rotor_act)
    tracked = np.array([0, 2, 4])       # X, Z, theta: the metrics' columns

    def one(m, d, carry, low, high, gains, x_ref, u_ff, K, step_no, valid, mix, bound):
        def step(state_, inputs):
            d, c = state_
            xr, uf, Kk, k, ok = inputs
            x = jnp.concatenate((d.qpos, d.qvel))[state]
            e = x - xr
            fb = Kk[:, 0] * e[0]
            for j in range(1, 6):        # term by term from the first, as law_step sums
                fb = fb + Kk[:, j] * e[j]
            u = uf - fb
            cmd = mix[:, 0] * u[0] + mix[:, 1] * u[1]              # eq. (6)
            # The verdict on the state at the step's start (planquad.sim.verdict.first_bad).
            error = jnp.hypot(e[0], e[2])
            bad = ~jnp.all(jnp.isfinite(x)) | ~(error <= bound)
            counted = c["alive"] & ~bad & ok
            newly = c["alive"] & bad & ok
            et = jnp.where(counted, e[tracked], 0.0)
            applied = d.act[rotor_act] if rotor_act is not None else jnp.clip(cmd, low, high)
            thrust = gains * applied
            c = {"alive": c["alive"] & ~(bad & ok),
                 "steps": c["steps"] + counted.astype(jnp.int64),
                 "sum_sq": c["sum_sq"] + et * et,
                 "max_abs": jnp.maximum(c["max_abs"], jnp.abs(et)),
                 "max_position": jnp.maximum(c["max_position"], jnp.hypot(et[0], et[1])),
                 "saturated": c["saturated"] + (counted & jnp.any((cmd < low) | (cmd > high))).astype(jnp.int64),
                 "peak": jnp.fmax(c["peak"], jnp.where(counted, jnp.max(thrust), -jnp.inf)),
                 "diverged_step": jnp.where(newly, k, c["diverged_step"]),
                 "x_diverged": jnp.where(newly, x, c["x_diverged"])}
            d = mjx.step(m, d.replace(ctrl=d.ctrl.at[rotors].set(cmd)))
            return (d, c), None

        (d, carry), _ = jax.lax.scan(step, (d, carry), (x_ref, u_ff, K, step_no, valid))
        return d, carry

    return jax.jit(jax.vmap(one, in_axes=(model_axes, 0, 0, 0, 0, 0) + (None,) * 7))


class MjxLoop:
    """S plants (one structure, their own parameters) under one TrackingLaw, from x0 (6,),
    stepped by MJX. `run` fills the per-sample metrics and verdicts: after it, `stats`
    (TrackingStats' fields: steps, sum_sq, max_abs, max_position, saturated, peak),
    `diverged_step` (S,) (−1: none) and `reasons`."""

    def __init__(self, plants: Sequence[Plant], law, x0: np.ndarray, *, max_position_error: float):
        import mujoco

        self.plants, self.law, self.S = list(plants), law, len(plants)
        first = self.plants[0]
        self.h = float(first.model.opt.timestep)
        self.bound = float(max_position_error)
        self.layout = Layout.of(first)
        if any(Layout.of(p) != self.layout for p in self.plants):
            raise ValueError("MjxLoop: every plant has the same layout")
        self.model, axes = batched_model(self.plants)
        self.block = _block_function(self.layout, axes)
        x0 = np.asarray(x0, dtype=float)
        data = mujoco.MjData(first.model)
        command, states = law.initial_command(x0), law.initial_states(x0)
        qpos, qvel, act = [], [], []
        for plant in self.plants:                   # the start the Batch engine takes
            plant.set_state(data, x0, command, states)
            qpos.append(data.qpos.copy()), qvel.append(data.qvel.copy()), act.append(data.act.copy())
        single = mjx.make_data(first.model, impl="jax")
        self.data = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (self.S,) + a.shape), single)
        self.data = self.data.replace(qpos=jnp.asarray(np.array(qpos)), qvel=jnp.asarray(np.array(qvel)),
                                      act=jnp.asarray(np.array(act)).reshape(self.S, -1))
        bounds = [p.command_range() for p in self.plants]
        self.low = jnp.asarray(np.array([b[0] for b in bounds]))       # (S, 2)
        self.high = jnp.asarray(np.array([b[1] for b in bounds]))
        self.gains = jnp.asarray(np.array([p.model.actuator_gainprm[p.index.actuators, 0] for p in self.plants]))
        S = self.S
        self.carry = {"alive": jnp.ones(S, dtype=bool), "steps": jnp.zeros(S, dtype=jnp.int64),
                      "sum_sq": jnp.zeros((S, 3)), "max_abs": jnp.zeros((S, 3)), "max_position": jnp.zeros(S),
                      "saturated": jnp.zeros(S, dtype=jnp.int64), "peak": jnp.zeros(S),
                      "diverged_step": jnp.full(S, -1, dtype=jnp.int64), "x_diverged": jnp.full((S, 6), np.nan, dtype=jnp.float64)}
        self.mix = jnp.asarray(law.mix)
        # Committed to the device, as the block's outputs are: uncommitted first inputs would
        # compile the block a second time for the second block (jit keys on the placement).
        self.device = jax.devices()[0]
        self.model, self.data, self.carry, self.low, self.high, self.gains, self.mix = jax.device_put(
            (self.model, self.data, self.carry, self.low, self.high, self.gains, self.mix), self.device)
        self.diverged_step = np.full(S, -1)
        self.reasons = [""] * S
        self.stats: dict[str, np.ndarray] = {}

    def run(self, n_steps: int, on_block: Callable[[int], None] | None = None, *,
            block_steps: int = BLOCK_STEPS, stop: Callable[[], bool] | None = None) -> str:
        """Step every sample n_steps; "completed", or "interrupted" when stop() said so between
        blocks. Every block has the same length (the last one padded with steps that do not
        count), so the scan compiles once. on_block(steps) hears each block's steps."""
        n_block = min(block_steps, n_steps)
        start, singular_at = 0, None
        status = "completed"
        while start < n_steps:
            if stop is not None and stop():
                status = "interrupted"
                break
            n = min(n_block, n_steps - start)
            table = self.law.tabulate(start * self.h, self.h, n, per_step=1)
            singular = singular_point(table, self.law.nominal)
            if singular is not None:
                n, singular_at = singular[0], (start + singular[0], singular[1])
            if n:
                self._step_block(start, n, n_block, table)
            if on_block is not None:
                on_block(n)
            start += n
            if singular_at is not None or not bool(jnp.any(self.carry["alive"])):
                break
        self._finish(singular_at)
        return status

    def _step_block(self, start: int, n: int, n_block: int, table) -> None:
        def padded(a):
            out = np.zeros((n_block,) + a.shape[1:])
            out[:n] = a[:n]
            return out

        valid = np.zeros(n_block, dtype=bool)
        valid[:n] = True
        K = table.K[:, :, :6]
        tables = jax.device_put((padded(table.x_ref), padded(table.u_ff), padded(K),
                                 np.asarray(start + np.arange(n_block)), valid, np.float64(self.bound)),
                                self.device)
        self.data, self.carry = self.block(self.model, self.data, self.carry, self.low, self.high, self.gains,
                                           *tables[:5], self.mix, tables[5])

    def _finish(self, singular_at) -> None:
        c = {name: np.asarray(value) for name, value in self.carry.items()}
        self.stats = {name: c[name] for name in ("steps", "sum_sq", "max_abs", "max_position", "saturated", "peak")}
        self.diverged_step = c["diverged_step"].astype(int)
        for i in np.flatnonzero(self.diverged_step >= 0):
            t = self.diverged_step[i] * self.h
            x_ref = self.law.tabulate(t, self.h, 1, per_step=1).x_ref[0]
            self.reasons[i] = reason(c["x_diverged"][i], x_ref, t, self.bound)
        if singular_at is not None:
            for i in np.flatnonzero(self.diverged_step < 0):
                self.diverged_step[i], self.reasons[i] = singular_at

    def rms(self) -> np.ndarray:
        """RMS of e_X, e_Z, e_theta over the counted steps. Shape (S, 3)."""
        return np.sqrt(self.stats["sum_sq"] / np.maximum(self.stats["steps"], 1)[:, None])

    def rms_position(self) -> np.ndarray:
        """sqrt(mean(e_X² + e_Z²)). Shape (S,)."""
        s = self.stats["sum_sq"]
        return np.sqrt((s[:, 0] + s[:, 1]) / np.maximum(self.stats["steps"], 1))
