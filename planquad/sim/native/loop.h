/* The C loop over physics steps (loop.c): K steps of the sampled engine without returning to
 * Python, each the native per-step work of every sample (the built-in law's, a flight
 * computer's or a user's compiled controller's: planquad_batch_step, planquad_flight_step,
 * planquad_user_batch_step) and then mj_step of every sample's simulation, as
 * mujoco.batch.Batch.step does it: the sample's mjSTATE_INTEGRATION row and warnings into an
 * mjData, mj_step with the sample's own mjModel, the row and warnings back.
 *
 * cffi reads this file after avionics.h as its cdef: plain C declarations only (no #include,
 * no macros, no MuJoCo types: the models and datas are void pointers here, mjModel and mjData
 * in loop.c). */
typedef struct {
  /* MuJoCo's functions, resolved from the libmujoco the mujoco Python module has loaded */
  void *mj_step, *mj_setState, *mj_getState;
  int spec;                 /* mjSTATE_INTEGRATION: the batch's state rows */
  long S, nstate;
  double *state;            /* batch.state (S, nstate) */
  int *warning;             /* batch.warning (S, nwarn, 2): [last info, count] (mjWarningStat) */
  int nwarn;
  const void **model;       /* (S,) each sample's mjModel (the batch's caller models) */
  void **data;              /* (nthread,) an mjData of the first model for each thread */
  int kind;                 /* the per-step work: 0 the built-in law, 1 a flight computer, 2 a
                               user's compiled controller (3: the gym's, planquad_gym_env_step) */
  void *law;                /* planquad_batch_law, planquad_flight or planquad_user_batch */
  int nthread;              /* threads over the samples' mj_step (each sample's own: the same
                               bits at any count), used where each gets >= per_thread */
  long per_thread;
  int fuse;                 /* 1: on threads, the built-in law's or the flight computer's per-sample
                               work runs in the threads' chunks with the samples' mj_steps (no
                               barrier between them); 0: on the caller's thread before them */
  const unsigned char *live;   /* (S,) the samples that step, or NULL: all */
  /* MuJoCo raising an error inside mj_step (mju_error: a stack or arena overflow of a user's
   * model_file): caught by a thread-local log handler that jumps back to the loop, never the
   * global handler that ends the process. The first sample that raised (-1: none), at which
   * step of the run, and MuJoCo's message; the loop stops after that step's mj_steps. */
  void *set_log_handler, *mj_resetData, *mju_message;   /* _mjPRIVATE_setTlsLogHandler, ... */
  long error_sample, error_step;
  char error[1024];
} planquad_loop;

/* Steps k0 .. k1 - 1 of the block. Returns the step it stopped at: k1, or the step whose
 * per-step work failed (nothing of that step applied; its mj_step not taken). */
long planquad_loop_run(planquad_loop *c, long k0, long k1);

/* One mj_step of samples [lo, hi) on thread t's data, as Batch.step (for the tests). */
void planquad_loop_physics(planquad_loop *c, int t, long lo, long hi);

/* The gym's environment step (planquad.gym.core.BatchCore.step, every env's flight computer in C,
 * no forces or aerodynamics in Python, no per-physics-step hook): up to `repeat` rows of
 * planquad_flight_each_step, each followed by the live envs' mj_steps and, per env, its step
 * counter, the error to the reference at its next step (each->x_ref row r + 1), the integral,
 * whether it ended (not finite, a MuJoCo warning, beyond its bound) and the reward
 * (planquad.gym.shaping.Reward.per_step), as the Python loop computes them. */
typedef struct {
  planquad_loop loop;        /* the mj_steps; its live is `live` */
  planquad_flight_each *each;   /* its live is `live` too */
  long long n_steps;         /* an episode's physics steps */
  double h;
  double *integral;          /* (S, 2) the position error's integrals */
  const double *bound;       /* (S,) abort.position_error */
  double position_scale, action_weight, diverged;
  unsigned char *live;       /* (S,) in: the envs to step; out: those still going */
  double *reward;            /* (S,) summed over the env step (zero it before) */
  long long *steps;          /* (S,) physics steps taken (zero it before) */
  unsigned char *terminated, *truncated;   /* (S,) */
  int failed;                /* a computer's filter went non-finite (each->failed: which env) */
} planquad_gym_loop;

/* One environment step: 1, or 0 where a filter was not finite (each->failed says which env; the
 * rows before stand). */
int planquad_gym_env_step(planquad_gym_loop *g, long repeat);
