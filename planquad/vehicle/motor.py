"""Motors with a speed: rotor speed ω as a state, thrust k_T ω², reaction torque k_Q ω².

    ω_c      = clamp(sqrt(max(T_c, 0) / k_T), ω_min, ω_max)   the law's thrust command as a speed
    s        = max(1 − drop · q / Q, 0)  (1 without a battery)  the battery's voltage V / V_0
    ω̇        = clamp(rate · (s ω_c − ω), −α_max, α_max)        first order, rate-limited
    T        = k_T ω²,  τ = k_Q ω²                              thrust and reaction torque
    I        = (τ_1 ω_1 + τ_2 ω_2) / (η V_0 s)                   the current drawn (q̇ = I)

`rate` is 1/τ_m where the law runs at every integrator stage (the continuous engine: the ODE
itself, exact at every RK4 stage), and (1 − e^(−h/τ_m))/h where ω̇ is held over a step of h
(the sampled engine: ω then lands on the exact solution for the held target at the step's end,
when the rate limit does not bind). The reaction torque acts about the rotor axis (body z, a
yaw torque); the planar model has no yaw degree of freedom, so it is computed and logged only.
Rotor 1 spins +1, rotor 2 −1 about body z: the net yaw torque is τ_1 − τ_2.

`motor_step` is the one numpy reference of these lines, vectorised over S samples; its C
twin `motor` (planquad/sim/native/motor.c) does the same operations in the same order (no
libm but sqrt, which IEEE rounds exactly; fmin/fmax as np.fmin/np.fmax), held equal bit for
bit by tests/vehicle/test_motor.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planquad.vehicle.params import check_positive

SPIN = (1.0, -1.0)      # rotor 1, rotor 2 about body z


@dataclasses.dataclass(frozen=True)
class Battery:
    """A battery whose voltage falls linearly with the charge drawn, from `voltage` (full, the
    voltage the speed commands assume) to `voltage_empty` at `capacity` (C; 1 mAh = 3.6 C) drawn.
    The motors' targets scale by V/V_0; the current drawn is the rotors' shaft power over
    (efficiency · V)."""

    voltage: float
    voltage_empty: float
    capacity: float
    efficiency: float = 1.0

    def __post_init__(self):
        check_positive("actuator.battery", voltage=self.voltage, capacity=self.capacity,
                       efficiency=self.efficiency)
        if not 0 <= self.voltage_empty < self.voltage:
            raise ValueError(f"actuator.battery.voltage_empty: expected 0 <= voltage_empty < voltage = "
                             f"{self.voltage}, got {self.voltage_empty!r}")
        if self.efficiency > 1:
            raise ValueError(f"actuator.battery.efficiency: expected at most 1, got {self.efficiency!r}")


@dataclasses.dataclass(frozen=True)
class Motor:
    """A rotor's motor: speed time constant τ_m (s), thrust and torque coefficients k_T
    (N/(rad/s)²) and k_Q (N m/(rad/s)²), speed limits [speed_min, speed_max] (rad/s; None:
    no upper limit), acceleration limit (rad/s²; None: none), and an optional battery."""

    time_constant: float
    thrust_coefficient: float
    torque_coefficient: float = 0.0
    speed_min: float = 0.0
    speed_max: float | None = None
    acceleration_max: float | None = None
    battery: Battery | None = None

    def __post_init__(self):
        check_positive("actuator", time_constant=self.time_constant, thrust_coefficient=self.thrust_coefficient)
        if not (math.isfinite(self.torque_coefficient) and self.torque_coefficient >= 0):
            raise ValueError(f"actuator.torque_coefficient: expected a number >= 0, got {self.torque_coefficient!r}")
        if self.acceleration_max is not None:
            check_positive("actuator", acceleration_max=self.acceleration_max)
        if self.speed_max is not None:
            check_positive("actuator", speed_max=self.speed_max)
        top = math.inf if self.speed_max is None else self.speed_max
        if not 0 <= self.speed_min < top:
            raise ValueError(f"actuator.speed_min: expected 0 <= speed_min < speed_max = {top}, "
                             f"got {self.speed_min!r}")

    # What the rest of planquad asks of an actuator (feasibility, advice, the run's header): the
    # thrust limits are those of the speed limits; the thrust is k_T ω² itself (gain 1).
    lagged = False
    gain = 1.0

    @property
    def limited(self) -> bool:
        return self.speed_max is not None

    @property
    def thrust_min(self) -> float:
        """k_T ω_min² (N)."""
        return self.thrust_coefficient * self.speed_min * self.speed_min

    @property
    def thrust_max(self) -> float | None:
        """k_T ω_max² (N), or None without a speed limit."""
        return None if self.speed_max is None else self.thrust_coefficient * self.speed_max * self.speed_max

    def thrust_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The thrust commands the speed limits give, k_T ω_min² .. k_T ω_max² (inf: none). (2,) each."""
        return np.full(2, self.thrust_min), np.full(2, math.inf if self.thrust_max is None else self.thrust_max)

    def speed_for(self, thrust: np.ndarray) -> np.ndarray:
        """The steady speed that gives the thrust command (clamped to the limits). (..., 2)."""
        return speed_command(np.asarray(thrust, dtype=float), self.thrust_coefficient, self.speed_min,
                             math.inf if self.speed_max is None else self.speed_max)

    def log_names(self) -> tuple[str, ...]:
        """The columns of the /planquad/motor topic (docs/log-format.md)."""
        return MOTOR_NAMES + (BATTERY_NAMES if self.battery is not None else ())


MOTOR_NAMES = ("omega_1", "omega_2", "omega_cmd_1", "omega_cmd_2", "torque_1", "torque_2", "yaw_torque")
BATTERY_NAMES = ("voltage", "charge", "current")


def speed_command(thrust: np.ndarray, k_T, low, high) -> np.ndarray:
    """ω_c = clamp(sqrt(max(T_c, 0)/k_T), low, high), elementwise (fmax/fmin: a NaN command gives low)."""
    return np.fmin(np.fmax(np.sqrt(np.fmax(thrust, 0.0) / k_T), low), high)


@dataclasses.dataclass(frozen=True)
class MotorParams:
    """The constants motor_step reads, each a float or an (S,) array (one value per sample)."""

    rate: np.ndarray          # 1/s: 1/τ_m (continuous) or (1 − e^(−h/τ_m))/h (held over a step)
    k_T: np.ndarray
    k_Q: np.ndarray
    omega_min: np.ndarray
    omega_max: np.ndarray     # inf: none
    accel_max: np.ndarray     # inf: none
    battery: bool = False     # the same for every sample (it adds a state)
    drop: np.ndarray = 0.0          # 1 − V_empty/V_0
    inv_capacity: np.ndarray = 0.0  # 1/Q, 1/C
    voltage: np.ndarray = 0.0       # V_0
    inv_power: np.ndarray = 0.0     # 1/(η V_0), A/W

    @classmethod
    def of(cls, motors, *, held_over: float | None = None) -> "MotorParams":
        """The parameters of one Motor or of a sequence of them (one per sample); held_over: the
        step h over which ω̇ is held (the sampled engine), None: evaluated at every stage."""
        many = not isinstance(motors, Motor)
        motors = list(motors) if many else [motors]
        if len({m.battery is not None for m in motors}) > 1:
            raise ValueError("actuator.battery: every sample of a sweep has a battery or none does")

        def rate(m: Motor) -> float:
            if held_over is None:
                return 1.0 / m.time_constant
            return -math.expm1(-held_over / m.time_constant) / held_over

        def column(f):
            values = np.array([float(f(m)) for m in motors])
            return values if many else float(values[0])

        battery = motors[0].battery is not None
        b = (lambda f: column(lambda m: f(m.battery))) if battery else (lambda f: 0.0)
        return cls(rate=column(rate), k_T=column(lambda m: m.thrust_coefficient),
                   k_Q=column(lambda m: m.torque_coefficient), omega_min=column(lambda m: m.speed_min),
                   omega_max=column(lambda m: math.inf if m.speed_max is None else m.speed_max),
                   accel_max=column(lambda m: math.inf if m.acceleration_max is None else m.acceleration_max),
                   battery=battery, drop=b(lambda x: 1.0 - x.voltage_empty / x.voltage),
                   inv_capacity=b(lambda x: 1.0 / x.capacity), voltage=b(lambda x: x.voltage),
                   inv_power=b(lambda x: 1.0 / (x.efficiency * x.voltage)))


def motor_step(p: MotorParams, cmd: np.ndarray, omega: np.ndarray, charge: np.ndarray | None = None):
    """One evaluation of the motors for S samples: cmd (2, S) the law's rotor thrust commands (N),
    omega (2, S) the rotor speeds (rad/s), charge (S,) the charge drawn (C; with a battery).

    Returns (omega_cmd (2, S), omega_dot (2, S), thrust (2, S) N, torque (2, S) N m, row (k, S)):
    row holds the logged columns (Motor.log_names) in order.
    """
    cmd, omega = np.asarray(cmd, dtype=float), np.asarray(omega, dtype=float)
    omega_cmd = speed_command(cmd, p.k_T, p.omega_min, p.omega_max)
    if p.battery:
        scale = np.fmax(1.0 - p.drop * (np.asarray(charge, dtype=float) * p.inv_capacity), 0.0)
        target = omega_cmd * scale
    else:
        target = omega_cmd
    omega_dot = np.fmin(np.fmax((target - omega) * p.rate, -p.accel_max), p.accel_max)
    square = omega * omega
    thrust, torque = p.k_T * square, p.k_Q * square
    rows = [omega[0], omega[1], omega_cmd[0], omega_cmd[1], torque[0], torque[1], torque[0] - torque[1]]
    if p.battery:
        power = torque[0] * omega[0] + torque[1] * omega[1]
        current = np.where(scale > 0.0, power * p.inv_power / np.where(scale > 0.0, scale, 1.0), 0.0)
        rows += [p.voltage * scale, np.asarray(charge, dtype=float), current]
    S = omega.shape[1]
    row = np.stack([np.broadcast_to(r, (S,)) for r in rows])
    return omega_cmd, omega_dot, thrust, torque, row
