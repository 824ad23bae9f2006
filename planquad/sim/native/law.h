/* planquad's native law: the one header of its structs and functions.
 *
 * cffi reads this file as its cdef (planquad/sim/native/__init__.py), and law.c
 * includes it, so C and Python share one description of every struct. Keep it
 * plain C declarations: no #include, no macros, no MuJoCo types (cffi parses it).
 */

/* The law's constants (planquad.controllers.law.LawParams). */
typedef struct {
  double mix[4];            /* eq. (6), row-major 2x2 */
  int n_gain;               /* columns of K: 6, or 8 with integral action */
  int integral;             /* z[0], z[1] = the error integrals */
  int adaptive;             /* z[adapt_at .. adapt_at+2] = rho, dg, sigma */
  int adapt_at;
  double gamma[3];          /* adaptation gains of rho, dg and sigma */
  double r[2];              /* R's diagonal: b_i' P = R_ii K[i] */
  double rho_min, rho_max;  /* projection bounds of rho and sigma */
  double dg_max;            /* dg projected on [-dg_max, dg_max] */
} planquad_law_params;

/* A rotor's motor (planquad.vehicle.motor.MotorParams for one sample). */
typedef struct {
  double rate;              /* 1/tau_m, or (1 - exp(-h/tau_m))/h held over a step */
  double k_T, k_Q;          /* thrust and torque coefficients */
  double omega_min, omega_max, accel_max;   /* speed and acceleration limits (inf: none) */
  int battery;              /* a battery: the targets scale by V/V0 */
  double drop, inv_capacity, voltage, inv_power;   /* 1 - V_empty/V0, 1/Q, V0, 1/(eta V0) */
} planquad_motor;

/* The motors for one sample (planquad.vehicle.motor.motor_step): returns the logged row's length. */
int planquad_motor_step(const planquad_motor *p, const double *cmd, const double *omega, double charge,
                        double *omega_cmd, double *omega_dot, double *thrust, double *row);

/* One evaluation of the law (planquad.controllers.law.law_step for one sample):
 * x (6), x_ref (6), u_ff (2), K (2 x n_gain, row-major), z (the law's states),
 * low, high (2, the rotor range), dx_ref_dg (6), du_ff_dg (2), p_zdot (6) (with
 * adaptation, else NULL) -> u (2), cmd (2), zdot (the states' rates), and whether
 * a rotor command lies outside its range. */
int planquad_law(const planquad_law_params *p, const double *x, const double *x_ref,
                 const double *u_ff, const double *K, const double *z,
                 const double *low, const double *high, const double *dx_ref_dg,
                 const double *du_ff_dg, const double *p_zdot,
                 double *u, double *cmd, double *zdot);

/* The aerodynamics of one vehicle (planquad.sim.aero.AeroParams and MeanWind; aero.c).
 * k: arm, k_T, c_Dx, c_Dz, k_d, k_z, k_h, k_flap, R, ground height, lowest hub height for
 * ground effect; mean (w_X, w_Z); with profile, wind: speed, reference height, exponent,
 * lowest height, ground height. */
typedef struct {
  double k[11];
  int ground_effect;
  double mean[2];
  int profile;
  double wind[5];
} planquad_aero_params;

/* The wrench [F_X, F_Z, M_y] (out, 3) on a vehicle in state x (6) with rotor thrusts (2) in
 * the wind's time-dependent part air (3: w_X, w_Z, q_g); omega (2) the rotor speeds of a motor
 * model, or NULL (from the thrusts); record (10, planquad.sim.aero.RECORD_NAMES) or NULL. */
void planquad_aero(const planquad_aero_params *p, const double *x, const double *thrust,
                   const double *air, const double *omega, double *out, double *record);

/* The continuous engine: a MuJoCo control callback at every integrator stage,
 * reading the block's tables at the stage time (planquad.sim.continuous). */
typedef struct {
  planquad_law_params law;
  double t0, inv_dt;        /* table grid: t0 + j / inv_dt */
  long n;                   /* grid points in the table */
  const double *x_ref;      /* (n, 6) */
  const double *u_ff;       /* (n, 2) */
  const double *K;          /* (n, 2, n_gain) */
  const double *dx_ref_dg;  /* (n, 6) } with adaptation */
  const double *du_ff_dg;   /* (n, 2) } */
  const double *p_zdot;     /* (n, 6) } */
  const double *force;      /* (n, 2) external force [F_X, F_Z] on the vehicle, or NULL */
  const double *force_end;  /* (n, 2) the force as the step ending there had it, or NULL */
  long previous;            /* the grid point of the last stage (-2 at a block's start) */
  int body;                 /* the vehicle's body id, for xfrc_applied */
  int state_index[6];       /* x[k] = concat(qpos, qvel)[state_index[k]] */
  const planquad_aero_params *aero;   /* the aerodynamics, or NULL */
  const double *air;        /* (n, 3) the wind's time-dependent part at the stage times */
  double *rec_aero;         /* (capacity, 10) with aero */
  int actuator[2];          /* actuator ids of rotor 1, rotor 2 */
  int act_index[2];         /* their act addresses, or -1 without lag */
  int n_state;              /* the law's own states */
  int state_act[8];         /* their act addresses */
  int state_actuator[8];    /* their integrator actuator ids: ctrl = the rate */
  double low[2], high[2];   /* rotor command range (+-inf: unlimited) */
  long capacity;            /* rows of the record buffers */
  double *rec_x, *rec_u, *rec_cmd, *rec_act;   /* (capacity, 6), (capacity, 2) x3 */
  long out_of_range;        /* stages whose time fell outside the table */
  int motor_on;             /* motors with a speed: the rotors' ctrl is k_T omega^2 of the stage */
  planquad_motor motor;
  int motor_act[2];         /* act of the rotor speeds */
  int motor_actuator[2];    /* their integrator actuators: ctrl = omega_dot */
  int battery_act, battery_actuator;   /* the charge drawn and its integrator (with a battery) */
  int n_motor;              /* columns of rec_motor */
  double *rec_motor;        /* (capacity, n_motor) */
} planquad_stage_law;

extern planquad_stage_law planquad_ctx;
void planquad_control(const void *m, void *d);

/* The sampled engine: S simulations of a mujoco.batch.Batch at grid point k of a
 * block (planquad.sim.sampled). Reads each state row, writes its commands,
 * records, and judges and measures the step (the twins of
 * planquad.sim.verdict.first_bad and planquad.sim.metrics.TrackingStats). */
typedef struct {
  planquad_law_params law;
  long S, nstate;            /* samples; doubles per state row */
  double *state;             /* batch.state (S, nstate) */
  const int *warning;        /* batch.warning (S, nwarn, 2): [last info, count] (mjWarningStat) */
  int nwarn;
  int warning_field;         /* the column read as "warned": 1 the count; 0 last info, as planquad
                                0.7.0 and earlier read it (their logs: planquad.version.BEFORE_WARNING_COUNT) */
  int x_col[6];              /* x[j] = row[x_col[j]] */
  int act_col[2];            /* the rotor filters' act, -1 without lag */
  int ctrl_col[2];           /* the rotors' ctrl */
  int n_state;               /* the law's own states */
  int state_col[8];          /* their act */
  int state_ctrl_col[8];     /* their ctrl: the rates */
  int force_col[2];          /* xfrc_applied of the vehicle, X and Z force */
  const double *low, *high;  /* (2, S) rotor command range (+-inf: unlimited) */
  const double *x_ref;       /* the block: (n, 6), or (n, 6, S) with ref_per_sample */
  int ref_per_sample;
  const double *u_ff;        /* (n, 2) */
  const double *K;           /* (n, 2, n_gain) */
  const double *dx_ref_dg;   /* (n, 6) } with adaptation */
  const double *du_ff_dg;    /* (n, 2) } */
  const double *p_zdot;      /* (n, 6) } */
  const double *force;       /* (n, 2, S), or NULL */
  const planquad_aero_params *aero;   /* (S,) each sample's aerodynamics, or NULL */
  const double *air;         /* (n, 3, S) the wind's time-dependent part at the step starts */
  int torque_col;            /* xfrc_applied of the vehicle, torque about y */
  double *rec_aero;          /* (n, S, 10) with aero and record */
  int record;                /* write rec_* and warned (a logged run); 0: metrics only (a sweep) */
  double *rec_x, *rec_u, *rec_cmd, *rec_act;   /* (n, S, 6), (n, S, 2) x3 */
  unsigned char *warned;     /* (n, S): a warning was raised before step k */
  const double *true_ref;    /* (n, 6) the reference itself (x_ref may carry noise) */
  double bound;              /* abort.position_error */
  long start;                /* the block's first step */
  const double *gains;       /* (S, 2) rotor gains (thrust = gain * act, or * clamped cmd) */
  int lagged;
  long long *diverged;       /* (S,) the step a sample diverged at, or -1 */
  double *x_diverged;        /* (S, 6) the state at that step, for the reason */
  unsigned char *warned_diverged;     /* (S,) whether a MuJoCo warning made it diverge */
  int *warnings_diverged;             /* (S, nwarn) each warning's entry at warning_field then (the reason's names) */
  double *sum_sq, *max_abs, *final;   /* (S, 3) over e_X, e_Z, e_theta */
  double *max_position, *peak;        /* (S,) */
  long long *saturated, *steps;       /* (S,) */
  const planquad_motor *motor;        /* (S,) each sample's motors, or NULL (no motors) */
  int motor_col[2];                   /* the rotor speeds' act */
  int motor_ctrl_col[2];              /* their ctrl: omega_dot, held over the step */
  int battery_col, battery_ctrl_col;  /* the charge drawn and its ctrl (with a battery) */
  int n_motor;                        /* columns of rec_motor */
  double *rec_motor;                  /* (n, S, n_motor) with record */
} planquad_batch_law;

void planquad_batch_step(const planquad_batch_law *c, long k);

/* A user's compiled controller (planquad.controllers.compiled, docs/api.md): one vehicle a
 * call. t (s); x (6) the state it sees; z (m) its own states; flat (2 x 5, row-major: X_d,
 * Z_d and derivatives 0..4); x_ref (6); u_ff (2) [F_z, M_y]; c its constants -> thrust (2)
 * rotor commands [F1, F2], zdot (m) its states' rates, signals (k) the values it logs.
 * Returns 0, or 1 where it raised (numba's entry catches the exception): the run fails there.
 * user.c runs it in both engines (compiled in one unit after law.c). */
typedef int (*planquad_user_fn)(double t, const double *x, const double *z, const double *flat,
                                 const double *x_ref, const double *u_ff, const double *c,
                                 double *thrust, double *zdot, double *signals);

typedef struct {
  planquad_user_fn fn;
  const double *c;          /* its constants */
  int m, k;                 /* its states and signals, each at most 64 */
  double arm;               /* the nominal arm: u = [F1 + F2, (F1 - F2) arm] (eq. 1) */
  long failed;              /* -1, or where it first returned a non-finite value: the grid
                               point (continuous) or the sample (batch) */
  int failed_field;         /* 0 thrust, 1 state rates, 2 signals, 3 it raised */
  int failed_index;         /* its entry */
  double failed_value;
} planquad_user;

/* The continuous engine with a user's controller: a MuJoCo control callback at every
 * integrator stage, as planquad_control, on the reference's tables at the stage time. */
typedef struct {
  planquad_user user;
  double t0, inv_dt;        /* table grid: t0 + j / inv_dt */
  long n;
  const double *t;          /* (n,) the grid's times, as the Python controller is given them */
  const double *flat;       /* (n, 2, 5) */
  const double *x_ref;      /* (n, 6) */
  const double *u_ff;       /* (n, 2) */
  const double *noise;      /* (n, 6) what the sensors add to the state it sees, or NULL */
  const double *force;      /* (n, 2) external force [F_X, F_Z], or NULL */
  const double *force_end;  /* (n, 2) the force as the step ending there had it, or NULL */
  long previous;            /* the grid point of the last stage (-2 at a block's start) */
  int body;
  int state_index[6];
  int actuator[2];
  int act_index[2];         /* the rotor filters' act, -1 without lag */
  int state_act[64];        /* its states' act addresses */
  int state_actuator[64];   /* their integrator actuators: ctrl = the rate */
  long capacity;
  double *rec_x, *rec_u, *rec_cmd, *rec_act;   /* (capacity, 6), (capacity, 2) x3 */
  double *rec_signals;      /* (capacity, k) */
  double *rec_states;       /* (capacity, m): its states at each step's start */
  long out_of_range;
} planquad_user_stage;

extern planquad_user_stage planquad_user_ctx;
void planquad_user_control(const void *m, void *d);

/* The sampled engine with a user's controller: grid point k of a block for S simulations.
 * `base` holds the columns, records, verdicts and metrics as for the built-in law (its law,
 * x_ref, u_ff, K and adaptation tables unused). Returns 0, without writing anything, when
 * the controller returned a non-finite value for a sample (user.failed says which). */
typedef struct {
  planquad_batch_law base;
  planquad_user user;
  const double *t;          /* (n,) the block's step times */
  const double *flat;       /* (n, 2, 5) */
  const double *x_ref;      /* (n, 6) the reference it is given */
  const double *u_ff;       /* (n, 2) */
  const double *noise;      /* (n, 6, S), or NULL */
  int state_col[64];        /* its states' act */
  int state_ctrl_col[64];   /* their ctrl */
  double *out;              /* (S, 2 + m + k) scratch: every sample's answer before any is used */
  double *rec_signals;      /* (n, S, k) with base.record */
  double *rec_states;       /* (n, S, m) with base.record: its states at the step's start */
} planquad_user_batch;

int planquad_user_batch_step(planquad_user_batch *c, long k);
