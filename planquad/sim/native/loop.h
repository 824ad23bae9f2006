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
                               user's compiled controller */
  void *law;                /* planquad_batch_law, planquad_flight or planquad_user_batch */
  int nthread;              /* threads over the samples' mj_step (each sample's own: the same
                               bits at any count), used where each gets >= per_thread */
  long per_thread;
} planquad_loop;

/* Steps k0 .. k1 - 1 of the block. Returns the step it stopped at: k1, or the step whose
 * per-step work failed (nothing of that step applied; its mj_step not taken). */
long planquad_loop_run(planquad_loop *c, long k0, long k1);

/* One mj_step of samples [lo, hi) on thread t's data, as Batch.step (for the tests). */
void planquad_loop_physics(planquad_loop *c, int t, long lo, long hi);
