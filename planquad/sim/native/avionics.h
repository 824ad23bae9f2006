/* The flight computer's loop in the sampled engine (planquad.avionics.flight_computer.
 * RunningFlightComputer without an estimator), the C twin of its step: the sensors, the
 * state the law is given, the law at the control rate, the delay line and the logged signals.
 *
 * cffi reads this file after law.h as its cdef, and avionics.c includes it: plain C
 * declarations only (no #include, no macros, no MuJoCo types). */

/* One sensor channel of S samples (planquad.avionics.sensors.SensorBank, one name). */
typedef struct {
  int divisor;              /* physics steps per measurement */
  int n;                    /* components measured: 2 (position) or 1 (attitude, rate) */
  int index[2];             /* which entries of x they are */
  double sqrt_dt;           /* sqrt(divisor h), as math.sqrt gives it */
  const double *std;        /* (n, S) white noise sigma */
  const double *walk;       /* (n, S) bias walk, units per sqrt(s) */
  double *bias;             /* (n, S) the bias now (walks between measurements) */
  double *latest;           /* (n, S) the last measurement (NaN before the first) */
  double *previous;         /* (n, S) the one before it */
  const unsigned long long *seed;   /* (S,) each sample's seed: measurement m's standard normals
                               (2 noise, 2 bias walk) are planquad.avionics.sensors._normals' Philox
                               draws of key (seed, key_channel), counter m, drawn here as needed */
  unsigned long long key_channel;   /* the channel's index in the sensors' order */
  const double *r;          /* (S, c) the filter's R diagonal for this channel (sigma^2), with an EKF */
  int bias_row;             /* the gyro bias's index in the filter where this channel reads it, or -1 */
} planquad_channel;

/* The loop. `base` holds the law's constants, the batch's columns, the records, verdicts and
 * metrics as for the built-in law (planquad_batch_law): its x_ref is the block's reference
 * (n, 6) at t_k and u_ff (n, 2) the feedforward where each command lands (t_k + delay). */
typedef struct {
  planquad_batch_law base;
  int divisor;              /* physics steps per control update */
  int delay;                /* physics steps from a measurement to its command acting */
  int n_channel;            /* channels present, in the sensors' order */
  planquad_channel channel[3];
  int position;             /* which channel measures position (its finite differences give
                               Xdot, Zdot to the law), or -1 */
  double period;            /* that channel's period, divisor h (s) */
  const double *noise;      /* (n, 6, S) what the disturbances' sensor noise adds, or NULL */
  const double *t;          /* (n,) the block's step times (a command's time) */
  /* The commands in flight, a ring of `capacity` entries from `head` (`count` of them): the
   * step each lands at, the time it was computed for, its rotor commands and [F, M]. */
  int capacity, head, count;
  long long *flight_step;   /* (capacity,) */
  double *flight_time;      /* (capacity,) */
  double *flight_cmd;       /* (capacity, S, 2) */
  double *flight_u;         /* (capacity, S, 2) */
  double *applied_cmd;      /* (S, 2) the command acting now */
  double *applied_u;        /* (S, 2) */
  double applied_time;      /* when it was computed (-1: the initial command) */
  double *zdot;             /* (S, n_state) the law's state rates, held between updates */
  int n_signal;             /* the logged signals: command_time, command_computed, measured_*, and
                               with an EKF estimate_*, variance_*, nees (and the bias, model error) */
  double *rec_signals;      /* (n, S, n_signal) with base.record */
  /* The estimator (ekf.h), or ekf NULL: x_hat (S, n_ekf) and P (S, n_ekf, n_ekf) of every sample,
   * predicted over each step with the command held (clamped to the rotors' range; with the
   * rotors' lag, the thrust's exact mean: rotor_thrust moves toward it by `decay` a step), then
   * updated with each channel measured. */
  const planquad_ekf *ekf;  /* (S,) each sample's filter constants */
  int n_ekf;
  double *ekf_x, *ekf_P;
  double arm;               /* the nominal arm: [F, M] = [T1 + T2, (T1 - T2) arm] */
  int lag;                  /* the filter models the rotors' lag */
  double decay, mean_scale; /* exp(-h/T1) and T1/h (1 - exp(-h/T1)) */
  double *rotor_thrust;     /* (S, 2) the rotors' thrust as the filter models it */
  long long failed;         /* -1, or the step where a filter's state or covariance went non-finite */
  int nthread;              /* threads over the samples (each sample's work is its own: the same
                               bits at any count), used where every thread gets >= per_thread */
  long per_thread;
  /* A law called in Python at the control steps (the MPC: planquad.sim.native.held), the steps
   * between held here. external 1: at a control step s the step first stops after its sensors and
   * filters (pending = s, seen filled, planquad_flight_step returns 2); Python computes the command
   * into ext_cmd, ext_u (and zdot, inner_signals); the step called again at s goes on from there
   * with it. external 0: the built-in law, as above. */
  int external;
  long long pending;        /* the control step waiting for its command, or -1 */
  double *seen;             /* (S, 6) the state each sample's law is given at `pending` */
  double *ext_cmd, *ext_u;  /* (S, 2) the command Python computed for `pending` and its [F, M] */
  int n_inner;              /* the law's own signals (after the flight computer's in rec_signals) */
  double *inner_signals;    /* (S, n_inner) as its last call returned them (held between calls) */
} planquad_flight;

/* Step k of the block (physics step base.start + k) for every sample. Returns 1, or 0 without
 * writing any sample's commands or records where a filter is not finite (`failed` says where):
 * the run fails there, as the Python loop raises; with external, 2 at a control step not yet
 * pending (planquad_flight_prepare done: Python's turn; called again, the step goes on). */
int planquad_flight_step(planquad_flight *c, long k);

/* With external: step k's sensors and filters and the state the law is given (into seen, pending
 * = its step), as planquad_flight_step does them at a control step before it returns 2. Returns 1,
 * or 0 where a filter is not finite (`failed` says where; pending stays -1). */
int planquad_flight_prepare(planquad_flight *c, long k);

/* Measurement m's four standard normals of a channel (seed, channel) as planquad.avionics.sensors.
 * _normals(seed, channel, m, 1) gives them: [2 noise, 2 bias walk] into out (4). */
void planquad_sensor_normals(unsigned long long seed, unsigned long long channel, long long m, double *out);

/* The loop over S Gymnasium environments (planquad.gym.native), each at its own step of its
 * own episode: the twin of S running flight computers of one sample each (RunningFlightComputer
 * with S = 1, the gym's action joined to the command when it is computed). `f` holds the
 * constants and the arrays as for the sampled engine (its channels' bias, latest, previous;
 * seed; zdot, applied_cmd, applied_u, flight_cmd and flight_u, whose ring slots are per sample
 * here; the filters' x_hat, P, rotor thrust); its own schedule (head, count, flight_step, t)
 * is unused: every sample has its own below. Rows r of the gathered tables are each sample's
 * steps step[i] + r of its law's tables. */
typedef struct {
  planquad_flight f;
  const long long *step;     /* (S,) each sample's physics step in its episode */
  const unsigned char *live; /* (S,) the samples that step */
  int *head, *count;         /* (S,) each sample's ring of commands in flight */
  long long *ring_step;      /* (S, capacity) the step each lands at */
  double *ring_time;         /* (S, capacity) the time it was computed for */
  double *applied_time;      /* (S,) when the command acting now was computed (-1: initial) */
  long S;
  const double *x_ref;       /* (rows, S, 6) the reference at each sample's step */
  const double *u_ff;        /* (rows, S, 2) the feedforward where its command lands */
  const double *K;           /* (rows, S, 2, n_gain) */
  const double *t;           /* (rows, S) the step's time */
  const double *action;      /* (S, 2) in [-1, 1] */
  const double *hover;       /* (S,) m g / 2 of each env's nominal model */
  double scale;              /* the residual's full scale (a fraction of hover) */
  int residual;              /* 1: cmd = cmd_law + scale hover a; 0: cmd = hover (1 + a) */
  double *out_cmd, *out_u;   /* (S, 2) the command acting over the step and its [F, M] */
  double *out_signals;       /* (S, n_signal) the logged signals, or NULL */
  long long failed;          /* -1, or the sample whose filter went non-finite */
} planquad_flight_each;

/* Row r of the gathered tables for every live sample. Returns 1, or 0 where a sample's filter is
 * not finite (`failed` says which; the samples before it have stepped). */
int planquad_flight_each_step(planquad_flight_each *c, long r);
