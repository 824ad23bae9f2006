/* The C loop over physics steps (loop.h): compiled in one unit after law.c, avionics.c and
 * user.c, whose per-step functions it calls; with their flags (-O2 -ffp-contract=off). MuJoCo's
 * functions come as addresses from the library the mujoco module loaded (planquad.sim.native.
 * loop), so this unit links against no copy of its own. */

#include "loop.h"

typedef void (*loop_step_fn)(const mjModel *, mjData *);
typedef void (*loop_set_fn)(const mjModel *, mjData *, const mjtNum *, int);
typedef void (*loop_get_fn)(const mjModel *, const mjData *, mjtNum *, int);

/* What Batch.step does for one simulation: its row and warnings into the data, mj_step, and
 * back. The batch keeps each warning kind as mjWarningStat is laid out: [last info, count]. */
void planquad_loop_physics(planquad_loop *c, int t, long lo, long hi) {
  const loop_step_fn step = (loop_step_fn)c->mj_step;
  const loop_set_fn set = (loop_set_fn)c->mj_setState;
  const loop_get_fn get = (loop_get_fn)c->mj_getState;
  mjData *d = (mjData *)c->data[t];
  for (long i = lo; i < hi; i++) {
    const mjModel *m = (const mjModel *)c->model[i];
    double *row = c->state + i * c->nstate;
    int *warn = c->warning + i * c->nwarn * 2;
    set(m, d, row, c->spec);
    for (int w = 0; w < c->nwarn; w++) {
      d->warning[w].lastinfo = warn[2 * w];
      d->warning[w].number = warn[2 * w + 1];
    }
    step(m, d);
    get(m, d, row, c->spec);
    for (int w = 0; w < c->nwarn; w++) {
      warn[2 * w] = d->warning[w].lastinfo;
      warn[2 * w + 1] = d->warning[w].number;
    }
  }
}

static int loop_law(planquad_loop *c, long k) {
  switch (c->kind) {
    case 0: planquad_batch_step((const planquad_batch_law *)c->law, k); return 1;
    case 1: return planquad_flight_step((planquad_flight *)c->law, k);
    default: return planquad_user_batch_step((planquad_user_batch *)c->law, k);
  }
}

/* A barrier whose size can shrink before its first use: threads are started one by one, and
 * where one cannot be had the caller's thread does its slice. */
typedef struct {
  pthread_mutex_t mu;
  pthread_cond_t cv;
  int n, count;
  unsigned generation;
} loop_barrier;

static void barrier_wait(loop_barrier *b) {
  pthread_mutex_lock(&b->mu);
  unsigned generation = b->generation;
  if (++b->count >= b->n) {
    b->count = 0;
    b->generation++;
    pthread_cond_broadcast(&b->cv);
  } else {
    while (generation == b->generation) pthread_cond_wait(&b->cv, &b->mu);
  }
  pthread_mutex_unlock(&b->mu);
}

/* The threads' shared schedule: per step, the per-step work on the caller's thread, then every
 * thread's slice of mj_steps, between two barriers. */
typedef struct {
  planquad_loop *c;
  long k0, k1, lo, hi;
  int t;
  loop_barrier *go, *done;
  volatile int *stop;
} loop_worker;

static void *loop_work(void *arg) {
  loop_worker *w = (loop_worker *)arg;
  for (long k = w->k0; k < w->k1; k++) {
    barrier_wait(w->go);
    if (*w->stop) break;
    planquad_loop_physics(w->c, w->t, w->lo, w->hi);
    barrier_wait(w->done);
  }
  return 0;
}

long planquad_loop_run(planquad_loop *c, long k0, long k1) {
  const long S = c->S;
  long threads = c->nthread > 1 ? c->nthread : 1;
  if (threads > 16) threads = 16;
  while (threads > 1 && S / threads < (c->per_thread > 0 ? c->per_thread : 1)) threads--;
  long k = k0;
  if (threads == 1) {
    for (; k < k1; k++) {
      if (!loop_law(c, k)) return k;
      planquad_loop_physics(c, 0, 0, S);
    }
    return k;
  }
  loop_barrier go = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, (int)threads, 0, 0};
  loop_barrier done = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, (int)threads, 0, 0};
  volatile int stop = 0;
  loop_worker work[16];
  pthread_t id[16];
  for (long t = 0; t < threads; t++)
    work[t] = (loop_worker){c, k0, k1, S * t / threads, S * (t + 1) / threads, (int)t, &go, &done, &stop};
  long started = 1;
  while (started < threads && pthread_create(&id[started], 0, loop_work, &work[started]) == 0) started++;
  pthread_mutex_lock(&go.mu);     /* no thread has passed a barrier yet: the caller has not waited */
  go.n = (int)started;
  pthread_mutex_unlock(&go.mu);
  pthread_mutex_lock(&done.mu);
  done.n = (int)started;
  pthread_mutex_unlock(&done.mu);
  for (; k < k1; k++) {
    if (!loop_law(c, k)) {
      stop = 1;
      barrier_wait(&go);
      break;
    }
    barrier_wait(&go);
    planquad_loop_physics(c, 0, work[0].lo, work[0].hi);
    for (long t = started; t < threads; t++)     /* the slices of threads that could not start */
      planquad_loop_physics(c, 0, work[t].lo, work[t].hi);
    barrier_wait(&done);
  }
  for (long t = 1; t < started; t++) pthread_join(id[t], 0);
  return k;
}
