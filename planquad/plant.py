"""The only adapter to the MuJoCo model: MjSpec edits, name look-ups, state read-out.

The MJCF in models/ is the one source of the vehicle's geometry and default
parameters; a scenario's real plant is applied by editing the spec, never the text.
"""

from __future__ import annotations

import dataclasses
import pathlib
import re

import mujoco
import numpy as np

from planquad.errors import PlanquadError
from planquad.params import Actuator, Vehicle

MODEL_PATH = pathlib.Path(__file__).resolve().parent.parent / "models" / "planar_quad.xml"
ROTORS = ("rotor1", "rotor2")      # rotor 1 at body x = -arm, rotor 2 at +arm
ERROR_INTEGRATORS = ("integral_x", "integral_z")   # added for integral action: act = ∫ e_X, ∫ e_Z
ADAPTERS = ("adapt_rho", "adapt_dg", "adapt_sigma")   # adaptation: thrust scale, gravity offset, torque scale
JOINTS = ("x", "z", "theta")
INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER, "RK4": mujoco.mjtIntegrator.mjINT_RK4,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}


MAX_MODEL_BYTES = 10 << 20
NAMED = {"body": ("vehicle",), "joint": JOINTS, "site": ROTORS, "actuator": ROTORS,
         "geom": (*ROTORS, "beam")}


class ModelError(PlanquadError):
    """A model file that is not an MJCF file planquad can fly, or that MuJoCo refuses."""

    exit_code = 2


def _mujoco_message(error: Exception) -> str:
    """MuJoCo's compiler error on one line, its line number first when it gives one."""
    text = " ".join(str(error).split())
    line = re.search(r"line (\d+)", text)
    return (f"{line.group(1)}: " if line else " ") + text


def load_spec(path: pathlib.Path = MODEL_PATH) -> mujoco.MjSpec:
    """The MJCF at `path` as an MjSpec, confined to MJCF files and checked for planquad's names."""
    path = pathlib.Path(path)
    if path.suffix.lower() != ".xml":
        raise ModelError(f"{path}: expected an MJCF model file (.xml), got {path.suffix or 'no suffix'}")
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    if path.stat().st_size > MAX_MODEL_BYTES:
        raise ModelError(f"{path}: {path.stat().st_size} bytes, expected at most {MAX_MODEL_BYTES}")
    with open(path, "rb") as f:
        head = f.read(4096)
    if b"<mujoco" not in head:
        raise ModelError(f"{path}: not an MJCF file (no <mujoco> element near its start)")
    _require_no_callback("compiling the model")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as error:
        raise ModelError(f"{path}:{_mujoco_message(error)}") from None
    missing = [f"{kind} '{name}'" for kind, names in NAMED.items() for name in names
               if getattr(spec, kind)(name) is None]
    if missing:
        raise ModelError(f"{path}: the model lacks what planquad drives: {', '.join(missing)} "
                         f"(see models/planar_quad.xml)")
    return spec


def _compile(spec: mujoco.MjSpec, path: pathlib.Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as error:
        raise ModelError(f"{path}:{_mujoco_message(error)}") from None


def _require_no_callback(what: str) -> None:
    # A Python control callback breaks compilation and finite differencing (DESIGN.md).
    if mujoco.get_mjcb_control() is not None:
        raise RuntimeError(f"{what} with a control callback installed; install it only around a run")


def default_vehicle(path: pathlib.Path = MODEL_PATH) -> Vehicle:
    """The vehicle the MJCF describes: mass, |gravity_z|, J_y, and the rotor arm."""
    model = _compile(load_spec(path), path)
    body = model.body("vehicle")
    return Vehicle(mass=float(body.mass[0]), gravity=float(-model.opt.gravity[2]),
                   inertia=float(body.inertia[1]), arm=float(model.site(ROTORS[1]).pos[0]))


@dataclasses.dataclass(frozen=True)
class StateIndex:
    """Where x = [X, Xdot, Z, Zdot, theta, thetadot] lives in concatenate(qpos, qvel)."""

    state: np.ndarray       # (6,) indices into [qpos, qvel]
    actuators: np.ndarray   # (2,) actuator ids of rotor 1 and rotor 2
    integrators: np.ndarray  # (2,) actuator ids of the X and Z error integrators, or (0,)
    adapters: np.ndarray     # (3,) actuator ids of the adaptive estimates rho, dg, sigma, or (0,)

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "StateIndex":
        idx = []
        for name in JOINTS:
            joint = model.joint(name)
            idx += [int(joint.qposadr[0]), model.nq + int(joint.dofadr[0])]
        names = {model.actuator(i).name for i in range(model.nu)}
        integrators = [model.actuator(n).id for n in ERROR_INTEGRATORS if n in names]
        adapters = [model.actuator(n).id for n in ADAPTERS if n in names]
        return cls(np.array(idx), np.array([model.actuator(n).id for n in ROTORS]),
                   np.array(integrators, dtype=int), np.array(adapters, dtype=int))


@dataclasses.dataclass(frozen=True)
class Plant:
    """A compiled plant with the artefacts a log attaches (the model exactly as simulated)."""

    model: mujoco.MjModel
    xml: str
    mjb: bytes
    index: StateIndex
    lagged: bool            # actuators have first-order dynamics (act is state)

    @property
    def integral(self) -> bool:
        """The model carries the two error integrators of integral action."""
        return len(self.index.integrators) == 2

    def integral_act_index(self) -> np.ndarray:
        """act addresses of the integrators (the integral states). Shape (2,) or (0,)."""
        return self.model.actuator_actadr[self.index.integrators]

    def adapter_act_index(self) -> np.ndarray:
        """act addresses of the adaptive estimates [rho, dg, sigma]. Shape (3,) or (0,)."""
        return self.model.actuator_actadr[self.index.adapters]

    def command_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotor command bounds (±inf where unlimited). Two arrays of shape (2,)."""
        ids = self.index.actuators
        limited = self.model.actuator_ctrllimited[ids].astype(bool)
        low, high = self.model.actuator_ctrlrange[ids].T
        return np.where(limited, low, -np.inf), np.where(limited, high, np.inf)

    def state(self, data: mujoco.MjData) -> np.ndarray:
        """Copy of x. Shape (6,)."""
        return np.concatenate((data.qpos, data.qvel))[self.index.state]

    def set_state(self, data: mujoco.MjData, x: np.ndarray, thrust: np.ndarray) -> None:
        """Put x (6,) in qpos/qvel and, with lag, start the filters at steady state for `thrust` (2,)."""
        qv = np.concatenate((data.qpos, data.qvel))
        qv[self.index.state] = x
        data.qpos[:] = qv[:self.model.nq]
        data.qvel[:] = qv[self.model.nq:]
        if len(self.index.adapters):
            data.act[self.adapter_act_index()] = (1.0, 0.0, 1.0)   # no correction before adapting
        if self.lagged:
            # The filter's steady state for this command, as MuJoCo would clamp it.
            data.act[self.model.actuator_actadr[self.index.actuators]] = self.clamped(thrust)

    def clamped(self, ctrl: np.ndarray) -> np.ndarray:
        """Commands clamped to their actuators' ctrlrange where limited, as MuJoCo does. (..., 2)."""
        return np.clip(ctrl, *self.command_range())   # ±inf bounds leave unlimited ones as they are

    def saturated(self, ctrl: np.ndarray) -> np.ndarray:
        """1.0 where a command lies outside its actuator's ctrlrange (MuJoCo clamps it). (n, 2)."""
        low, high = self.command_range()
        return ((ctrl < low) | (ctrl > high)).astype(float)

    def applied_thrust(self, ctrl: np.ndarray, act: np.ndarray) -> np.ndarray:
        """actuator_force as MuJoCo computes it for these actuators. ctrl, act (n, 2) → (n, 2).

        Force = gainprm[0] · (act with lag, else ctrl clamped to ctrlrange): the
        `general` actuator with affine gain and no bias. Tested against MjData.
        """
        ids = self.index.actuators
        gain = self.model.actuator_gainprm[ids, 0]
        return gain * (act if self.lagged else self.clamped(ctrl))  # a filter integrates the clamped command


def plant_from_mjb(mjb: bytes) -> Plant:
    """The plant exactly as a log attached it (MJB), for replay and rendering."""
    import tempfile

    _require_no_callback("loading a model")
    with tempfile.NamedTemporaryFile(suffix=".mjb") as f:
        f.write(mjb)
        f.flush()
        model = mujoco.MjModel.from_binary_path(f.name)
    index = StateIndex.of(model)
    lagged = bool((model.actuator_dyntype[index.actuators] == mujoco.mjtDyn.mjDYN_FILTER).all())
    return Plant(model=model, xml="", mjb=bytes(mjb), index=index, lagged=lagged)


def build_plant(vehicle: Vehicle, actuator: Actuator | None, *, timestep: float = 0.001,
                integrator: str = "RK4", path: pathlib.Path = MODEL_PATH,
                integral: bool = False, adaptation: bool = False, artefacts: bool = True) -> Plant:
    """Compile the MJCF edited to `vehicle`, the lag `actuator` (None: ideal) and the options.

    artefacts: also keep the MJCF text and the MJB a log attaches (False for a sweep's
    plants, which are never logged: a third of the build time).

    integral: add two forceless integrator actuators whose act is ∫ e_X dt and ∫ e_Z dt,
    so that MuJoCo integrates integral action's states with the rest (RK4 included);
    adaptation: likewise two for the adaptive estimates (thrust scale, gravity offset).
    """
    spec = load_spec(path)
    body = spec.body("vehicle")
    body.mass = vehicle.mass
    # Only J_y acts; x and z get the same value so the inertia stays physical for any J_y.
    body.inertia = [vehicle.inertia] * 3
    spec.option.gravity = [0.0, 0.0, -vehicle.gravity]
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    for side, name in zip((-1.0, 1.0), ROTORS):
        site = spec.site(name)
        site.pos = [side * vehicle.arm, site.pos[1], site.pos[2]]
        geom = spec.geom(name)
        geom.pos = [side * vehicle.arm, geom.pos[1], geom.pos[2]]
        if actuator is not None:
            act = spec.actuator(name)
            act.gainprm[0] = actuator.gain
            if actuator.lagged:
                # "filter", not "filterexact": act then integrates as an RK4 state (DESIGN.md).
                act.dyntype = mujoco.mjtDyn.mjDYN_FILTER
                act.dynprm[0] = actuator.time_constant
            if actuator.limited:
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                act.ctrlrange = [actuator.thrust_min, actuator.thrust_max]
    spec.geom("beam").size = [vehicle.arm, *spec.geom("beam").size[1:]]
    for name in (ERROR_INTEGRATORS if integral else ()) + (ADAPTERS if adaptation else ()):
        # Gear 0 and gain 0: act integrates ctrl (an error, an adaptation rate), acts on nothing.
        spec.add_actuator(name=name, trntype=mujoco.mjtTrn.mjTRN_JOINT, target="x",
                          dyntype=mujoco.mjtDyn.mjDYN_INTEGRATOR, gear=[0, 0, 0, 0, 0, 0],
                          gainprm=[0] * 10, biasprm=[0] * 10)
    model = _compile(spec, path)
    xml, mjb = "", b""
    if artefacts:
        buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
        mujoco.mj_saveModel(model, None, buffer)
        xml, mjb = spec.to_xml(), buffer.tobytes()
    return Plant(model=model, xml=xml, mjb=mjb, index=StateIndex.of(model),
                 lagged=actuator is not None and actuator.lagged)
