"""The aerodynamic wrench on the planar vehicle, from its airspeed and its rotors (docs/aerodynamics.md).

RotorPy's aerodynamic model (rotorpy/vehicles/multirotor.py, `compute_body_wrench`, 3.0.0)
restricted to the vertical plane, plus ground effect. The vehicle flies through air that
moves with the wind w = (w_X, w_Z) and may turn at the rotational gust q_g; its airspeed in
body axes is

    a1 = b1 · (v − w),  a3 = b3 · (v − w),  b1 = (cos θ, −sin θ), b3 = (sin θ, cos θ),

and rotor i, at body x = r_i (r_1 = −ℓ, r_2 = +ℓ), sees a3_i = a3 − r_i (θ̇ − q_g) (the
body rate's ω × r). With ω_i the rotor speed (rotor_speeds) and T_i its thrust:

- parasitic drag at the centre of mass, quadratic: D = −|a| (c_Dx a1, c_Dz a3);
- rotor drag and induced drag at each hub (the H-force), linear in airspeed and in ω_i:
  H_i = −ω_i (k_d a1, k_z a3_i);
- blade flapping, a moment at each hub: M_flap,i = k_flap ω_i a1 (about +y);
- translational lift along b3 at each hub: k_h a1²;
- ground effect along b3 at each hub (Cheeseman–Bennett): T_i (1/(1 − (R/4z_i)²) − 1),
  z_i the hub's height above the ground plane, held at z_i ≥ ground_effect_min_ratio · R
  (where the formula leaves its range: at z = R/4 it is singular).

The body forces (body x, body z) are summed and turned into the world frame; the moment
about +y is Σ −r_i F_3,i + M_flap,i (r × F at each hub). The result [F_X, F_Z, M_y] goes
into MjData.xfrc_applied of the vehicle (force at the centre of mass, torque about y).

This numpy function is the reference the C twin (native/aero.c, planquad_aero) follows
operation for operation; both compute sin, cos and pow with the C library's (math.sin,
math.cos, math.pow here: numpy's own SIMD kernels may differ from libm in the last bit
on some CPUs), sqrt (IEEE exact) and + − × ÷ in the same order, so they agree bit for bit
(tests/sim/test_aero.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# What each preset gives (docs/aerodynamics.md, "Presets"). A planar rotor stands for a pair of
# the real vehicle's rotors, so every per-rotor coefficient is twice RotorPy's (the pair's thrust
# at the same rotor speed is 2 k_eta ω², its H-force 2 k_d ω v, ...); body drag is the body's.
PRESETS = {
    # RotorPy 3.0.0 rotorpy/vehicles/crazyflie_params.py (Forster 2015, "System Identification of
    # the Crazyflie 2.0 Nano Quadrocopter"): k_eta 2.3e-8, k_d 10.2506e-7, k_z 7.553e-7, k_h 0,
    # k_flap 0, c_D 0; rotor radius: the stock 45 mm propellers.
    "crazyflie": dict(thrust_coefficient=4.6e-8, parasitic_drag=(0.0, 0.0), rotor_drag=2.05012e-6,
                      induced_drag=1.5106e-6, translational_lift=0.0, flapping=0.0, rotor_radius=0.0225),
    # A 0.5 kg class vehicle: RotorPy 3.0.0 rotorpy/vehicles/hummingbird_params.py (the AscTec
    # Hummingbird, 0.5 kg, 0.17 m arms, 0.10 m rotors): k_eta 5.57e-6, k_d 1.19e-4, k_z 2.32e-4,
    # k_h 3.39e-3, k_flap 0, c_Dx 0.5e-2, c_Dz 1e-2.
    "half_kg": dict(thrust_coefficient=1.114e-5, parasitic_drag=(0.005, 0.01), rotor_drag=2.38e-4,
                    induced_drag=4.64e-4, translational_lift=6.78e-3, flapping=0.0, rotor_radius=0.10),
}
TERMS = ("parasitic_drag", "rotor_drag", "induced_drag", "translational_lift", "flapping")
RECORD_NAMES = ("wind_X", "wind_Z", "gust_q", "airspeed_1", "airspeed_3", "force_X", "force_Z",
                "moment_y", "omega_1", "omega_2")   # the /planquad/aero topic's columns


@dataclasses.dataclass(frozen=True)
class MeanWind:
    """The wind's height-dependent mean at the vehicle: mean (w_X, w_Z) m/s plus, with a profile,
    w_X += speed · (h / height)^exponent, h = max(Z − ground_height, min_height) (the power law,
    e.g. exponent 1/7 over open ground). Evaluated in the callback at the stage's own Z."""

    mean: tuple[float, float] = (0.0, 0.0)
    profile: bool = False
    speed: float = 0.0           # m/s at the reference height (its sign: the direction along X)
    height: float = 10.0         # m, the reference height
    exponent: float = 1.0 / 7.0
    min_height: float = 0.1      # m: below it the profile holds its value there
    ground_height: float = 0.0   # m: the height the profile's h is measured from


@dataclasses.dataclass(frozen=True)
class AeroParams:
    """The vehicle's aerodynamic coefficients (per planar rotor; SI units) and its geometry.

    thrust_coefficient k_T N/(rad/s)²: ω_i = sqrt(max(T_i, 0)/k_T). parasitic_drag (c_Dx, c_Dz)
    N/(m/s)²; rotor_drag k_d and induced_drag k_z N/((m/s)(rad/s)); translational_lift k_h
    N/(m/s)²; flapping k_flap N m/((m/s)(rad/s)); rotor_radius R m; arm ℓ m (the plant's).
    """

    arm: float
    thrust_coefficient: float = 1.0
    parasitic_drag: tuple[float, float] = (0.0, 0.0)
    rotor_drag: float = 0.0
    induced_drag: float = 0.0
    translational_lift: float = 0.0
    flapping: float = 0.0
    rotor_radius: float = 0.1
    ground_effect: bool = False
    ground_height: float = 0.0
    ground_effect_min_ratio: float = 0.5

    def __post_init__(self):
        for name in ("arm", "thrust_coefficient", "rotor_radius", "ground_effect_min_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"aerodynamics: {name} must be a finite number > 0, got {value!r}")
        if self.ground_effect_min_ratio <= 0.25:
            raise ValueError(f"aerodynamics: ground_effect_min_ratio must be > 0.25 (the formula is singular "
                             f"at z = R/4), got {self.ground_effect_min_ratio!r}")

    def vector(self) -> np.ndarray:
        """The coefficients as the C struct's `k` array (planquad_aero_params). Shape (11,)."""
        return np.array([self.arm, self.thrust_coefficient, *self.parasitic_drag, self.rotor_drag,
                         self.induced_drag, self.translational_lift, self.flapping, self.rotor_radius,
                         self.ground_height, self.ground_effect_min_ratio * self.rotor_radius], dtype=float)


def rotor_speeds(thrust: np.ndarray, k_t, motor: np.ndarray | None = None) -> np.ndarray:
    """Rotor speeds ω (rad/s) of rotors with thrust T (2, S) N: the motor model's state where one
    is simulated (motor, (2, S)), else sqrt(max(T, 0)/k_T). Shape (2, S). The one place the
    aerodynamics reads ω from (the C twin: rotor_speed in native/aero.c)."""
    if motor is not None:
        return np.asarray(motor, dtype=float)
    thrust = np.asarray(thrust, dtype=float)
    return np.sqrt(np.where(thrust > 0.0, thrust, 0.0) / k_t)      # NaN -> 0, as the C twin


def _c(f, *args: float) -> float:
    """f (math.sin, math.cos, math.pow: the C library's own) as C returns it where Python raises:
    NaN for sin/cos of ±inf, inf for an overflowing pow."""
    try:
        return f(*args)
    except ValueError:
        return math.nan
    except OverflowError:
        return math.inf


def _libm(f, values: np.ndarray) -> np.ndarray:
    """f (math.sin, math.cos) elementwise: the C library's, as the C twin calls it."""
    flat = np.asarray(values, dtype=float).ravel()
    return np.array([_c(f, v) for v in flat.tolist()], dtype=float).reshape(np.shape(values))


def mean_wind(wind: MeanWind, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w_X, w_Z) of the mean wind at heights Z (S,). Two arrays of shape (S,)."""
    Z = np.asarray(Z, dtype=float)
    w_X = np.full(Z.shape, wind.mean[0])
    if wind.profile:
        h = Z - wind.ground_height
        h = np.where(h >= wind.min_height, h, wind.min_height)
        ratio = (h / wind.height).tolist()
        w_X = w_X + wind.speed * np.array([_c(math.pow, r, wind.exponent) for r in ratio], dtype=float).reshape(Z.shape)
    return w_X, np.full(Z.shape, wind.mean[1])


def wrench(params: AeroParams, x: np.ndarray, thrust: np.ndarray, air: np.ndarray,
           wind: MeanWind = MeanWind(), *, motor: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The aerodynamic wrench on S vehicles.

    x (6, S) the states; thrust (2, S) the rotors' thrusts T_1, T_2 (N, the actuators' force);
    air (3, S) the wind's time-dependent part at the vehicle [w_X, w_Z, q_g] (m/s, m/s, rad/s),
    to which the mean (wind, at each vehicle's height) is added; motor (2, S): rotor speeds
    from a motor model, or None. Returns (wrench (3, S) [F_X N, F_Z N, M_y N m], record (10, S):
    the RECORD_NAMES columns, the wind at the vehicle, airspeed (a1, a3), the wrench and ω).
    """
    x = np.asarray(x, dtype=float)
    T = np.asarray(thrust, dtype=float)
    air = np.asarray(air, dtype=float)
    p = params
    s, c = _libm(math.sin, x[4]), _libm(math.cos, x[4])
    mean_X, mean_Z = mean_wind(wind, x[2])
    w_X, w_Z = mean_X + air[0], mean_Z + air[1]
    v_X, v_Z = x[1] - w_X, x[3] - w_Z
    a1 = c * v_X - s * v_Z
    a3 = s * v_X + c * v_Z
    rate = x[5] - air[2]
    speed = np.sqrt(a1 * a1 + a3 * a3)
    f1 = -(speed * (p.parasitic_drag[0] * a1))
    f3 = -(speed * (p.parasitic_drag[1] * a3))
    moment = np.zeros_like(a1)
    omega = rotor_speeds(T, p.thrust_coefficient, motor)
    lift = p.translational_lift * (a1 * a1)
    for i, r in enumerate((-p.arm, p.arm)):
        w = omega[i]
        a3i = a3 - r * rate
        h1 = -(w * (p.rotor_drag * a1))
        h3 = -(w * (p.induced_drag * a3i))
        along = h3 + lift
        if p.ground_effect:
            z = x[2] - r * s - p.ground_height
            low = p.ground_effect_min_ratio * p.rotor_radius
            z = np.where(z >= low, z, low)
            q = p.rotor_radius / (4.0 * z)
            along = along + T[i] * (1.0 / (1.0 - q * q) - 1.0)
        f1 = f1 + h1
        f3 = f3 + along
        moment = moment + (p.flapping * (w * a1) - r * along)
    F_X = c * f1 + s * f3
    F_Z = c * f3 - s * f1
    out = np.stack([F_X, F_Z, moment])
    record = np.stack([w_X, w_Z, air[2], a1, a3, F_X, F_Z, moment, omega[0], omega[1]])
    return out, record
