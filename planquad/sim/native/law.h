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
  int actuator[2];          /* actuator ids of rotor 1, rotor 2 */
  int act_index[2];         /* their act addresses, or -1 without lag */
  int n_state;              /* the law's own states */
  int state_act[8];         /* their act addresses */
  int state_actuator[8];    /* their integrator actuator ids: ctrl = the rate */
  double low[2], high[2];   /* rotor command range (+-inf: unlimited) */
  long capacity;            /* rows of the record buffers */
  double *rec_x, *rec_u, *rec_cmd, *rec_act;   /* (capacity, 6), (capacity, 2) x3 */
  long out_of_range;        /* stages whose time fell outside the table */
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
  const int *warning;        /* batch.warning (S, nwarn, 2): [count, last info] */
  int nwarn;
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
  double *sum_sq, *max_abs, *final;   /* (S, 3) over e_X, e_Z, e_theta */
  double *max_position, *peak;        /* (S,) */
  long long *saturated, *steps;       /* (S,) */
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
