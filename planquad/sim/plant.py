"""The only adapter to the MuJoCo model: MjSpec edits, name look-ups, state read-out.

The MJCF in models/ is the one source of the vehicle's geometry and default
parameters; a scenario's real plant is applied by editing the spec, never the text.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
import re

import mujoco
import numpy as np

from planquad.errors import ModelError
from planquad.vehicle.motor import Motor
from planquad.vehicle.params import Actuator, Vehicle

# Package data (a wheel ships it; models/planar_quad.xml in the repository links here).
MODEL_PATH = pathlib.Path(__file__).resolve().with_name("planar_quad.xml")
ROTORS = ("rotor1", "rotor2")      # rotor 1 at body x = -arm, rotor 2 at +arm
MOTORS = ("motor1", "motor2")      # with motors: integrators whose act is each rotor's speed (rad/s)
BATTERY = "battery"                # with a battery: an integrator whose act is the charge drawn (C)
JOINTS = ("x", "z", "theta")
INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER, "RK4": mujoco.mjtIntegrator.mjINT_RK4,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}


MAX_MODEL_BYTES = 10 << 20
MAX_ELEMENTS = 10_000       # planquad's vehicle has 30; a model is not a world
MAX_TEXTURE = 4096          # pixels per side of a builtin texture (width x height x 3 bytes)
# What a model may ask MuJoCo to allocate or generate: far above a vehicle's needs, far
# below a machine's memory (an hfield of 60000² floats or <size memory="20G"> otherwise
# allocates before anything is checked; a builtin plate mesh of 100000² vertices never ends).
MAX_ARENA_BYTES = 1 << 30   # <size memory=...>
MAX_SIZE_COUNT = 100_000    # each count in <size> (nuserdata, nkey, nconmax, njmax, nuser_*, ...)
MAX_NUMERIC = 100_000       # <numeric size=...>
MAX_HFIELD = MAX_TEXTURE ** 2   # <hfield nrow x ncol> samples
MAX_MESH_PARAM = 64         # each parameter of a builtin mesh (resolutions and sizes)
# Elements that read other files or multiply the model at compile time: refused, so that no
# model (a user's model_file, a log's attachment) reads outside it or compiles for minutes.
# What all the elements together may ask MuJoCo to generate (textures, height fields, numeric
# fields, builtin meshes, per-element user data and keyframes), counted before it compiles: each
# bound above holds per element, and 40 cube textures of 4096² (12 GB), 60 height fields of 4096²,
# 3000 numeric fields of 100,000, nuser_geom 100,000 on 9,000 geoms or 4000 plate meshes of 64²
# each took the 8 GB a process was allowed (a log of 100-800 KB). planquad's vehicle needs 49 kB.
MAX_GENERATED_BYTES = 1 << 30
FORBIDDEN_ELEMENTS = ("include", "replicate", "composite", "flexcomp", "plugin", "extension")
NAMED = {"body": ("vehicle",), "joint": JOINTS, "site": ROTORS, "actuator": ROTORS,
         "geom": (*ROTORS, "beam")}


def _mujoco_message(error: Exception) -> str:
    """MuJoCo's compiler error on one line, its line number first when it gives one."""
    text = " ".join(str(error).split())
    if isinstance(error, RuntimeError):     # MuJoCo's C++ side threw (std::bad_alloc, mostly)
        text = f"MuJoCo could not build the model ({text}; most often memory it could not allocate)"
    line = re.search(r"line (\d+)", text)
    return (f"{line.group(1)}: " if line else " ") + text


def check_mjcf(text: str, source: str) -> None:
    """Refuse an MJCF text before MuJoCo reads it: not well-formed, a DTD or entities, more than
    MAX_ELEMENTS elements, an element that reads other files or multiplies the model
    (FORBIDDEN_ELEMENTS, any `file` attribute), or a texture larger than MAX_TEXTURE."""
    import xml.etree.ElementTree as ElementTree

    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise ModelError(f"{source}: a DTD or entity declaration; an MJCF model needs neither")
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise ModelError(f"{source}: not well-formed XML ({error})") from None
    if root.tag != "mujoco":
        raise ModelError(f"{source}: not an MJCF file (its root is <{root.tag}>, expected <mujoco>)")
    budget = [0.0, 0]       # bytes asked for so far, elements
    for count, element in enumerate(root.iter(), 1):
        if count > MAX_ELEMENTS:
            raise ModelError(f"{source}: more than {MAX_ELEMENTS} elements; planquad flies one vehicle")
        if element.tag in FORBIDDEN_ELEMENTS:
            raise ModelError(f"{source}: <{element.tag}> is not accepted in a planquad model (it reads other "
                             f"files or multiplies elements at compile time); write the elements out")
        named = [a for a in element.attrib if a == "file" or a.startswith("file")]
        if named:
            raise ModelError(f"{source}: <{element.tag} {named[0]}=...> reads a file; planquad models are "
                             f"self-contained (use builtin textures and primitive geoms)")
        for size in ("width", "height"):
            value = element.attrib.get(size, "0") if element.tag == "texture" else "0"
            if not value.strip().isdigit() or int(value) > MAX_TEXTURE:
                raise ModelError(f"{source}: <texture {size}=\"{value}\">: expected a whole number of pixels "
                                 f"up to {MAX_TEXTURE}")
        _check_allocation(element, source)
        budget[0] += _generated_bytes(element)
        budget[1] = count
    per_element = sum(_count(root.iter("size"), name) for name in
                      ("nuser_body", "nuser_jnt", "nuser_geom", "nuser_site", "nuser_cam", "nuser_tendon",
                       "nuser_actuator", "nuser_sensor")) + 4 * _count(root.iter("size"), "nkey")
    total = budget[0] + 8.0 * per_element * budget[1]       # every element counted as one that has them
    if total > MAX_GENERATED_BYTES:
        raise ModelError(f"{source}: its textures, height fields, numeric fields, builtin meshes, user data "
                         f"and keyframes ask for about {total / 2**20:.0f} MiB, expected at most "
                         f"{MAX_GENERATED_BYTES >> 20} MiB in a planquad model (its own needs a few kB)")


def _whole(text, default: int = 0) -> int:
    """A non-negative count from an attribute's text; `default` for what is not a number (MuJoCo's
    compiler names it)."""
    try:
        return max(int(float(str(text).strip())), 0)
    except (ValueError, OverflowError):
        return default


def _count(elements, name: str) -> int:
    return sum(_whole(element.attrib.get(name, "0")) for element in elements)


def _generated_bytes(element) -> float:
    """About what MuJoCo allocates for this element beyond its text (over-estimated, never under)."""
    attrib, tag = element.attrib, element.tag
    if tag == "texture" and "builtin" in attrib:
        width, height = _whole(attrib.get("width", "0")), _whole(attrib.get("height", "0"))
        faces = 6 if attrib.get("type", "cube").strip() in ("cube", "skybox") else 1
        return 4.0 * faces * width * max(width, height) if faces == 6 else 4.0 * width * height
    if tag == "hfield":
        return 16.0 * _whole(attrib.get("nrow", "0")) * _whole(attrib.get("ncol", "0"))
    if tag == "numeric":
        return 8.0 * _whole(attrib.get("size", "0"))
    if tag == "mesh" and "builtin" in attrib:       # ~1.8 MB for a 64² plate: vertices, faces, hull
        product = 1.0
        for text in attrib.get("params", "").split():
            product *= max(1.0, abs(float(text)) if _is_float(text) else 1.0)
        return 1024.0 * product
    return 0.0


def _is_float(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _check_allocation(element, source: str) -> None:
    """Refuse an element that asks MuJoCo for more memory or geometry than the MAX_* bounds."""
    def count(name: str, limit: int, text: str | None = None) -> int:
        text = element.attrib.get(name, "0") if text is None else text
        try:
            value = int(text.strip())
        except ValueError:
            return 0            # not a number: MuJoCo's compiler names it
        if value > limit:
            raise ModelError(f"{source}: <{element.tag} {name}=\"{text.strip()}\">: at most {limit} "
                             f"in a planquad model")
        return value

    if element.tag == "size":
        for name, text in element.attrib.items():
            if name == "memory":
                _check_arena(text, source)
            else:
                count(name, MAX_SIZE_COUNT, text)
    elif element.tag == "numeric":
        count("size", MAX_NUMERIC)
    elif element.tag == "hfield":
        rows, columns = count("nrow", MAX_HFIELD), count("ncol", MAX_HFIELD)
        if rows * columns > MAX_HFIELD:
            raise ModelError(f"{source}: <hfield nrow=\"{rows}\" ncol=\"{columns}\">: at most {MAX_HFIELD} "
                             f"samples in a planquad model")
    elif element.tag == "mesh" and "builtin" in element.attrib:
        for text in element.attrib.get("params", "").split():
            try:
                big = abs(float(text)) > MAX_MESH_PARAM
            except ValueError:
                continue
            if big:
                raise ModelError(f"{source}: <mesh builtin=\"{element.attrib['builtin']}\" params=...> has "
                                 f"{text}; each parameter at most {MAX_MESH_PARAM} in a planquad model")


def _check_arena(text: str, source: str) -> None:
    """<size memory="…">: bytes with an optional K/M/G/T/P/E suffix, at most MAX_ARENA_BYTES."""
    match = re.fullmatch(r"\s*(-?\d+)\s*([KMGTPE]?)\s*", text, re.IGNORECASE)
    if match is None:
        return                  # MuJoCo's compiler names the malformed value
    value = int(match.group(1)) * 1024 ** " KMGTPE".index(match.group(2).upper() or " ")
    if value > MAX_ARENA_BYTES:
        raise ModelError(f"{source}: <size memory=\"{text.strip()}\">: at most {MAX_ARENA_BYTES >> 20} MiB "
                         f"in a planquad model (its own needs a few kB)")


@functools.lru_cache(maxsize=4)
def _checked_mjcf(text: str, source: str) -> None:
    """check_mjcf once per text (a sweep builds a plant per sample from one MJCF: 0.3 ms each);
    a refusal is raised every time (lru_cache keeps no exception)."""
    check_mjcf(text, source)


def load_spec(path: pathlib.Path = MODEL_PATH) -> mujoco.MjSpec:
    """The MJCF at `path` as an MjSpec, confined to MJCF files and checked for planquad's names."""
    path = pathlib.Path(path)
    if path.suffix.lower() != ".xml":
        raise ModelError(f"{path}: expected an MJCF model file (.xml), got {path.suffix or 'no suffix'}")
    if not path.is_file():      # a regular file (or a link to one): never a FIFO or a device
        raise ModelError(f"{path}: no such model file")
    if path.stat().st_size > MAX_MODEL_BYTES:
        raise ModelError(f"{path}: {path.stat().st_size} bytes, expected at most {MAX_MODEL_BYTES}")
    text = path.read_bytes().decode("utf-8", errors="replace")
    if "<mujoco" not in text[:4096]:
        raise ModelError(f"{path}: not an MJCF file (no <mujoco> element near its start)")
    _checked_mjcf(text, str(path))
    _require_no_callback("compiling the model")
    try:
        spec = mujoco.MjSpec.from_string(text)
    except (ValueError, RuntimeError) as error:      # RuntimeError: an allocation MuJoCo could not make
        raise ModelError(f"{path}:{_mujoco_message(error)}") from None
    missing = [f"{kind} '{name}'" for kind, names in NAMED.items() for name in names
               if getattr(spec, kind)(name) is None]
    if missing:
        raise ModelError(f"{path}: the model lacks what planquad drives: {', '.join(missing)} "
                         f"(see planquad/sim/planar_quad.xml)")
    return spec


def _compile(spec: mujoco.MjSpec, path: pathlib.Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except (ValueError, RuntimeError) as error:
        raise ModelError(f"{path}:{_mujoco_message(error)}") from None


def _require_no_callback(what: str) -> None:
    # A Python control callback breaks compilation and finite differencing (docs/architecture.md).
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
    """Where x = [X, Xdot, Z, Zdot, theta, thetadot] lives in concatenate(qpos, qvel), and
    the actuators: the rotors, and one integrator per state of the controller's own."""

    state: np.ndarray       # (6,) indices into [qpos, qvel]
    actuators: np.ndarray   # (2,) actuator ids of rotor 1 and rotor 2
    controller: np.ndarray  # (m,) actuator ids of the controller's states (act = the state), or (0,)

    @classmethod
    def of(cls, model: mujoco.MjModel, controller_states: tuple[str, ...] = ()) -> "StateIndex":
        idx = []
        for name in JOINTS:
            joint = model.joint(name)
            idx += [int(joint.qposadr[0]), model.nq + int(joint.dofadr[0])]
        names = {model.actuator(i).name for i in range(model.nu)}
        missing = [n for n in controller_states if n not in names]
        if missing:
            raise ModelError(f"the model lacks the controller's state actuators {', '.join(missing)}")
        return cls(np.array(idx), np.array([model.actuator(n).id for n in ROTORS]),
                   np.array([model.actuator(n).id for n in controller_states], dtype=int))


@dataclasses.dataclass(frozen=True)
class Plant:
    """A compiled plant with the artefacts a log attaches (the model exactly as simulated)."""

    model: mujoco.MjModel
    xml: str
    mjb: bytes
    index: StateIndex
    lagged: bool            # actuators have first-order dynamics (act is state)
    motor: Motor | None = None   # motors with a speed (act = rotor speed, planquad.vehicle.motor)

    def motor_act_index(self) -> np.ndarray:
        """act addresses of the rotor speeds (motors only). Shape (2,)."""
        return self.model.actuator_actadr[self.motor_actuators()]

    def motor_actuators(self) -> np.ndarray:
        """Actuator ids of the rotor speeds' integrators (their ctrl is ω̇). Shape (2,)."""
        return np.array([self.model.actuator(n).id for n in MOTORS])

    def battery_index(self) -> tuple[int, int]:
        """(act address, actuator id) of the charge drawn (a motor with a battery only)."""
        actuator = self.model.actuator(BATTERY).id
        return int(self.model.actuator_actadr[actuator]), int(actuator)

    def rotor_act_index(self) -> np.ndarray:
        """act addresses of the rotor filters (lagged rotors only). Shape (2,)."""
        return self.model.actuator_actadr[self.index.actuators]

    def controller_act_index(self) -> np.ndarray:
        """act addresses of the controller's states. Shape (m,)."""
        return self.model.actuator_actadr[self.index.controller]

    def command_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotor command bounds (±inf where unlimited). Two arrays of shape (2,). With motors, the
        thrust commands their speed limits give (k_T ω_min², k_T ω_max²): what saturates them."""
        if self.motor is not None:
            return self.motor.thrust_range()
        ids = self.index.actuators
        limited = self.model.actuator_ctrllimited[ids].astype(bool)
        low, high = self.model.actuator_ctrlrange[ids].T
        return np.where(limited, low, -np.inf), np.where(limited, high, np.inf)

    def state(self, data: mujoco.MjData) -> np.ndarray:
        """Copy of x. Shape (6,)."""
        return np.concatenate((data.qpos, data.qvel))[self.index.state]

    def set_state(self, data: mujoco.MjData, x: np.ndarray, thrust: np.ndarray,
                  controller_states: np.ndarray = ()) -> None:
        """Put x (6,) in qpos/qvel, the controller's states (m,) in act and, with lag, start
        the filters at steady state for `thrust` (2,)."""
        qv = np.concatenate((data.qpos, data.qvel))
        qv[self.index.state] = x
        data.qpos[:] = qv[:self.model.nq]
        data.qvel[:] = qv[self.model.nq:]
        data.act[self.controller_act_index()] = controller_states
        if self.lagged:
            # The filter's steady state for this command, as MuJoCo would clamp it.
            data.act[self.rotor_act_index()] = self.clamped(thrust)
        if self.motor is not None:
            # The motors' steady speeds for this command, the battery full.
            data.act[self.motor_act_index()] = self.motor.speed_for(thrust)
            if self.motor.battery is not None:
                data.act[self.battery_index()[0]] = 0.0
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
        if self.motor is not None:      # act: the motors' thrust k_T ω² the engines wrote to ctrl
            return gain * act
        return gain * (act if self.lagged else self.clamped(ctrl))  # a filter integrates the clamped command


def model_from_xml(xml: str, source: str) -> mujoco.MjModel:
    """A compiled model from MJCF text of untrusted origin (a log's `model.xml`): checked by
    check_mjcf, then compiled by MuJoCo's compiler, which validates it. A foreign MJB is never
    loaded: its arrays are not validated and crafted indices crash MuJoCo."""
    if len(xml) > MAX_MODEL_BYTES:
        raise ModelError(f"{source}: {len(xml)} bytes, expected at most {MAX_MODEL_BYTES}")
    check_mjcf(xml, source)
    _require_no_callback("compiling a model")
    try:
        return mujoco.MjSpec.from_string(xml).compile()
    except (ValueError, RuntimeError) as error:
        raise ModelError(f"{source}:{_mujoco_message(error)}") from None


def build_plant(vehicle: Vehicle, actuator: Actuator | Motor | None, *, timestep: float = 0.001,
                integrator: str = "RK4", path: pathlib.Path = MODEL_PATH,
                controller_states: tuple[str, ...] = (), artefacts: bool = True,
                ground: float | None = None) -> Plant:
    """Compile the MJCF edited to `vehicle`, the lag `actuator` (None: ideal; a Motor: motors with
    a speed) and the controller.

    With a Motor the rotors are plain force actuators (force = gain · ctrl, no filter, no
    ctrlrange) whose ctrl the engines set to k_T ω², and each rotor speed ω is the act of a
    forceless integrator actuator (MOTORS; ctrl = ω̇), so MuJoCo integrates it with the plant:
    under RK4 the engines' stage callback applies the thrust of every stage's own ω. A battery
    adds one more integrator (BATTERY: act = the charge drawn, ctrl = the current).

    controller_states: the names of the controller's own states (error integrals,
    adaptive estimates, ...): each gets a forceless integrator actuator whose act is the
    state and whose ctrl its rate, so that MuJoCo integrates them with the rest (RK4
    included). artefacts: also keep the MJCF text and the MJB a log attaches (False for
    a sweep's plants, which are never logged: a third of the build time). ground: the height
    (m) of a ground plane to add (the one ground effect measures from, drawn in renders; no
    contact, as the model disables contacts), or None: the model as it is.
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
        if isinstance(actuator, Motor):
            pass                        # force = 1 · ctrl: the MJCF's ideal actuator as it is
        elif actuator is not None:
            act = spec.actuator(name)
            act.gainprm[0] = actuator.gain
            if actuator.lagged:
                # "filter", not "filterexact": act then integrates as an RK4 state (docs/architecture.md).
                act.dyntype = mujoco.mjtDyn.mjDYN_FILTER
                act.dynprm[0] = actuator.time_constant
            if actuator.limited:
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                act.ctrlrange = [actuator.thrust_min, actuator.thrust_max]
    spec.geom("beam").size = [vehicle.arm, *spec.geom("beam").size[1:]]
    if ground is not None:
        spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20, 20, 0.1],
                                pos=[0, 0, ground], rgba=[0.55, 0.6, 0.5, 1], contype=0, conaffinity=0)
    motor = actuator if isinstance(actuator, Motor) else None
    for name in (*MOTORS, *((BATTERY,) if motor is not None and motor.battery is not None else ())) \
            if motor is not None else ():
        spec.add_actuator(name=name, trntype=mujoco.mjtTrn.mjTRN_JOINT, target="x",
                          dyntype=mujoco.mjtDyn.mjDYN_INTEGRATOR, gear=[0, 0, 0, 0, 0, 0],
                          gainprm=[0] * 10, biasprm=[0] * 10)
    for name in controller_states:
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
    return Plant(model=model, xml=xml, mjb=mjb, index=StateIndex.of(model, controller_states),
                 lagged=actuator is not None and actuator.lagged, motor=motor)
