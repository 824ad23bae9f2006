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
