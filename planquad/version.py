"""The package version, importable from every layer without importing the public API."""

__version__ = "0.8.0"

# Every version that has shipped: a log naming any other writer misstates where it came from,
# and replay --verify refuses it rather than excuse its differences as another version's numerics.
RELEASES = ("0.1.0", "0.2.0", "0.3.0", "0.4.0", "0.5.0", "0.6.0", "0.7.0", __version__)
BEFORE_BRYSON = ("0.1.0", "0.2.0")     # omitted Q and R meant Q = 10·I, R = I
# white_force in the continuous engine: a step's last RK4 stage read the next step's draw; the
# EKF's `process_noise` was a random acceleration σ held per physics step, with no gyro bias state.
BEFORE_HELD_NOISE = ("0.1.0", "0.2.0", "0.3.0", "0.4.0", "0.5.0")
# The EKF's gain and NEES: numpy's LAPACK solve (np.linalg.solve, pinv where singular), which no C
# twin can match; since 0.7.0 a fixed-order LDLᵀ written out (planquad.avionics.estimator._solve).
BEFORE_FIXED_SOLVE = BEFORE_HELD_NOISE + ("0.6.0",)
# The MPC's terminal cost was scipy's solve_discrete_are stage by stage (0.7.0: the batched
# doubling iteration, planquad.controllers.doubling; the last bits of P_N, so of every command, moved).
BEFORE_MPC_DOUBLING = BEFORE_FIXED_SOLVE
# The MPC's QP: states and commands as variables (sparse, 8N + 6 of them); 0.7.0 condenses it onto
# the 2N commands (planquad.controllers.mpc_condensed): the same minimiser to OSQP's tolerance, other bits.
BEFORE_MPC_CONDENSED = BEFORE_MPC_DOUBLING
# The MPC's QP solved by OSQP on the commands, its stage data in chunks of 32 control steps; 0.8.0
# solves it by DAQP on the rotor thrusts (planquad.controllers.mpc_fast; controller.solver: osqp keeps
# 0.7.0's): a log of these releases re-simulates with OSQP, and its summary has no `solver`.
BEFORE_MPC_FAST = BEFORE_MPC_CONDENSED + ("0.7.0",)
# mujoco.batch.Batch.warning is (S, mjNWARNING, 2) of mjWarningStat's (lastinfo, number); the sampled
# engine and the gym read column 0, lastinfo, as if it were the count, so a warning whose lastinfo
# is 0 (BADQACC at DOF 0, BADCTRL on actuator 0) went unseen. 0.8.0 reads the count (column 1): a
# log of these releases re-simulates reading column 0 (Scenario.warning_field).
BEFORE_WARNING_COUNT = BEFORE_MPC_FAST
# planquad.gym (0.3.0 on) worded an episode's MuJoCo warning without its names ("MuJoCo warning in
# the step before t = …"); 0.8.0's gym names them as the sampled engine, which verify re-simulates,
# does ("MuJoCo warning: mjWARN_BADQACC in the step before t = …"): a log of these releases may hold
# either (0.1.0 and 0.2.0, which had no gym, only the engine's).
BEFORE_NAMED_GYM_WARNINGS = tuple(v for v in BEFORE_WARNING_COUNT if v not in ("0.1.0", "0.2.0"))
