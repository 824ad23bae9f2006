/* The C loop over physics steps (loop.h): compiled in one unit after law.c, avionics.c and
 * user.c, whose per-step functions it calls; with their flags (-O2 -ffp-contract=off). MuJoCo's
 * functions come as addresses from the library the mujoco module loaded (planquad.sim.native.
 * loop), so this unit links against no copy of its own. */

#include <setjmp.h>
#include <stdio.h>
#include <string.h>

#include "loop.h"

typedef void (*loop_step_fn)(const mjModel *, mjData *);
typedef void (*loop_set_fn)(const mjModel *, mjData *, const mjtNum *, int);
typedef void (*loop_get_fn)(const mjModel *, const mjData *, mjtNum *, int);

typedef mjfLogHandler (*loop_handler_fn)(mjfLogHandler);
typedef void (*loop_reset_fn)(const mjModel *, mjData *);
typedef void (*loop_message_fn)(const mjLogMessage *);

/* The calling thread's way back from an mju_error inside mj_step (setjmp in loop_guarded_step):
 * MuJoCo's global handler would print "ERROR: ..." and exit the process, and the mujoco module's
 * handlers are C++ exceptions that must not cross these C frames. */
static pthread_mutex_t loop_error_mu = PTHREAD_MUTEX_INITIALIZER;
static __thread jmp_buf *loop_jump;
static __thread char *loop_message;
static __thread mjfLogHandler loop_previous;
static __thread loop_handler_fn loop_set_handler;
static __thread loop_message_fn loop_forward;

static void loop_log(const mjLogMessage *msg) {
  if (msg->level == mjLOG_ERROR && loop_jump) {
    jmp_buf *back = loop_jump;
    loop_jump = 0;
    snprintf(loop_message, 1024, "%s", msg->subject);
    for (char *p = loop_message; *p; p++) if (*p == '\n' || *p == '\r' || *p == '\t') *p = ' ';
    longjmp(*back, 1);
  }
  /* anything else (a warning's first report) as it would have gone without this handler */
  loop_set_handler(loop_previous);
  loop_forward(msg);
  loop_set_handler(loop_log);
}

/* mj_step(m, d), 1; or 0 where MuJoCo raised an error (its subject in message, d reset). */
static int loop_guarded_step(planquad_loop *c, const mjModel *m, mjData *d, char *message) {
  const loop_step_fn step = (loop_step_fn)c->mj_step;
  if (!c->set_log_handler) { step(m, d); return 1; }
  jmp_buf back;
  volatile int ok = 1;
  loop_set_handler = (loop_handler_fn)c->set_log_handler;
  loop_forward = (loop_message_fn)c->mju_message;
  loop_message = message;
  loop_previous = loop_set_handler(loop_log);
  if (setjmp(back) == 0) {
    loop_jump = &back;
    step(m, d);
  } else {
    ok = 0;
  }
  loop_jump = 0;
  loop_set_handler(loop_previous);
  if (!ok) ((loop_reset_fn)c->mj_resetData)(m, d);    /* its stack marks are left mid-step */
  return ok;
}

/* What Batch.step does for one simulation: its row and warnings into the data, mj_step, and
 * back. The batch keeps each warning kind as mjWarningStat is laid out: [last info, count]. */
void planquad_loop_physics(planquad_loop *c, int t, long lo, long hi) {
  const loop_set_fn set = (loop_set_fn)c->mj_setState;
  const loop_get_fn get = (loop_get_fn)c->mj_getState;
  mjData *d = (mjData *)c->data[t];
  char message[1024];
  for (long i = lo; i < hi; i++) {
    if (c->live && !c->live[i]) continue;
    const mjModel *m = (const mjModel *)c->model[i];
    double *row = c->state + i * c->nstate;
    int *warn = c->warning + i * c->nwarn * 2;
    set(m, d, row, c->spec);
    for (int w = 0; w < c->nwarn; w++) {
      d->warning[w].lastinfo = warn[2 * w];
      d->warning[w].number = warn[2 * w + 1];
    }
    if (!loop_guarded_step(c, m, d, message)) {
      /* the lowest sample that raised is kept: the same one at any thread count */
      pthread_mutex_lock(&loop_error_mu);
      if (c->error_sample < 0 || i < c->error_sample) {
        c->error_sample = i;
        memcpy(c->error, message, sizeof c->error);
      }
      pthread_mutex_unlock(&loop_error_mu);
      continue;       /* its row stays the state before the step */
    }
    get(m, d, row, c->spec);
    for (int w = 0; w < c->nwarn; w++) {
      warn[2 * w] = d->warning[w].lastinfo;
      warn[2 * w + 1] = d->warning[w].number;
    }
  }
}

/* The per-step work before step k's mj_steps: 1 go on, 0 failed (stop there), -1 nothing left
 * to step (stop there). `after` (or NULL) runs once the mj_steps are done. */
typedef int (*loop_before_fn)(void *arg, long k);
typedef void (*loop_after_fn)(void *arg, long k);

static int loop_law(void *arg, long k) {
  planquad_loop *c = (planquad_loop *)arg;
  switch (c->kind) {
    case 0: planquad_batch_step((const planquad_batch_law *)c->law, k); return 1;
    case 1: return planquad_flight_step((planquad_flight *)c->law, k);
    case 2: return planquad_user_batch_step((planquad_user_batch *)c->law, k);
    default: return 0;     /* the gym's env step is planquad_gym_env_step */
  }
}

/* The threads' shared schedule: per step, the per-step work on the caller's thread, then the
 * step's mj_steps handed out in chunks of samples to whichever thread asks next (the caller's
 * too), so that a thread the machine does not schedule in time holds up nothing but a chunk it
 * took. A step is a generation: a thread woken late finds the current step's chunks (the
 * per-step work of that step is done before its generation starts) or none. */
typedef struct {
  planquad_loop *c;
  pthread_mutex_t mu;
  pthread_cond_t wake, finished;
  long generation, next, total, chunk, pending;
  int stop;
} loop_pool;

typedef struct {
  loop_pool *pool;
  int t;
} loop_worker;

/* Take and step chunks of the current step until none is left; called with the lock held. */
static void pool_drain(loop_pool *p, int t) {
  while (p->next < p->total) {
    const long lo = p->next, hi = lo + p->chunk < p->total ? lo + p->chunk : p->total;
    p->next = hi;
    p->pending++;
    pthread_mutex_unlock(&p->mu);
    planquad_loop_physics(p->c, t, lo, hi);
    pthread_mutex_lock(&p->mu);
    if (--p->pending == 0 && p->next >= p->total) pthread_cond_signal(&p->finished);
  }
}

static void *loop_work(void *arg) {
  loop_worker *w = (loop_worker *)arg;
  loop_pool *p = w->pool;
  long seen = 0;
  pthread_mutex_lock(&p->mu);
  for (;;) {
    while (p->generation == seen && !p->stop) pthread_cond_wait(&p->wake, &p->mu);
    if (p->stop) break;
    seen = p->generation;
    pool_drain(p, w->t);
  }
  pthread_mutex_unlock(&p->mu);
  return 0;
}

static long loop_steps(planquad_loop *c, long k0, long k1, loop_before_fn before, loop_after_fn after,
                       void *arg) {
  const long S = c->S;
  long threads = c->nthread > 1 ? c->nthread : 1;
  if (threads > 16) threads = 16;
  while (threads > 1 && S / threads < (c->per_thread > 0 ? c->per_thread : 1)) threads--;
  long k = k0;
  if (threads == 1) {
    for (; k < k1; k++) {
      if (before(arg, k) != 1) return k;
      planquad_loop_physics(c, 0, 0, S);
      if (c->error_sample >= 0) { c->error_step = k; return k; }
      if (after) after(arg, k);
    }
    return k;
  }
  loop_pool pool = {c, PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, PTHREAD_COND_INITIALIZER,
                    0, 0, 0, 1, 0, 0};
  pool.chunk = S / (4 * threads) > 1 ? S / (4 * threads) : 1;     /* four chunks a thread */
  loop_worker work[16];
  pthread_t id[16];
  long started = 1;
  for (; started < threads; started++) {
    work[started] = (loop_worker){&pool, (int)started};
    if (pthread_create(&id[started], 0, loop_work, &work[started]) != 0) break;   /* fewer, then */
  }
  for (; k < k1; k++) {
    if (before(arg, k) != 1) break;
    pthread_mutex_lock(&pool.mu);
    pool.generation++;
    pool.next = 0;
    pool.total = S;
    pthread_cond_broadcast(&pool.wake);
    pool_drain(&pool, 0);
    while (pool.pending > 0) pthread_cond_wait(&pool.finished, &pool.mu);
    pthread_mutex_unlock(&pool.mu);
    if (c->error_sample >= 0) { c->error_step = k; break; }
    if (after) after(arg, k);
  }
  pthread_mutex_lock(&pool.mu);
  pool.stop = 1;
  pthread_cond_broadcast(&pool.wake);
  pthread_mutex_unlock(&pool.mu);
  for (long t = 1; t < started; t++) pthread_join(id[t], 0);
  return k;
}

long planquad_loop_run(planquad_loop *c, long k0, long k1) {
  c->error_sample = c->error_step = -1;
  return loop_steps(c, k0, k1, loop_law, 0, c);
}

/* The gym's environment step (planquad.gym.core.BatchCore.step with every computer in C): row r's
 * computers, the live envs' mj_steps, then as the Python loop after each physics step: the error
 * to the reference at the env's next step, the integral, the termination and the reward. */
static int gym_before(void *arg, long r) {
  planquad_gym_loop *g = (planquad_gym_loop *)arg;
  const long S = g->loop.S;
  int any = 0;
  for (long i = 0; i < S; i++) any |= g->live[i];
  if (!any) return -1;
  if (planquad_flight_each_step(g->each, r)) return 1;
  g->failed = 1;
  return 0;
}

static void gym_after(void *arg, long r) {
  planquad_gym_loop *g = (planquad_gym_loop *)arg;
  const planquad_batch_law *b = &g->each->f.base;
  const long S = g->loop.S;
  long long *k = (long long *)g->each->step;
  const double *ref = g->each->x_ref + (r + 1) * S * 6;
  for (long i = 0; i < S; i++) {
    if (!g->live[i]) continue;
    k[i] += 1;
    const double *row = b->state + i * b->nstate;
    double e[6];
    int finite = 1;
    for (int j = 0; j < 6; j++) {
      const double x = row[b->x_col[j]];
      finite &= isfinite(x) != 0;
      e[j] = x - ref[6 * i + j];
    }
    g->integral[2 * i] = g->integral[2 * i] + g->h * e[0];
    g->integral[2 * i + 1] = g->integral[2 * i + 1] + g->h * e[2];
    const double position = hypot(e[0], e[2]);
    int warned = 0;     /* as the Python loop reads batch.warning (planquad.sim.sampled.warned_rows) */
    for (int w = 0; w < b->nwarn; w++) warned |= b->warning[(i * b->nwarn + w) * 2 + b->warning_field] != 0;
    const int ended = !finite || warned || !(position <= g->bound[i]);
    double step_reward = g->diverged;
    if (!ended) {
      const double p = isnan(position) || position == INFINITY ? 1e6 : position;   /* np.nan_to_num */
      const double q = p / g->position_scale, *a = g->each->action + 2 * i;
      step_reward = -(q * q) - g->action_weight * (a[0] * a[0] + a[1] * a[1]);
    }
    g->reward[i] = g->reward[i] + step_reward;
    g->steps[i] += 1;
    g->terminated[i] = (unsigned char)ended;
    g->truncated[i] = (unsigned char)(k[i] >= g->n_steps && !ended);
    g->live[i] = !(g->terminated[i] || g->truncated[i]);
  }
}

int planquad_gym_env_step(planquad_gym_loop *g, long repeat) {
  g->loop.live = g->live;
  g->failed = 0;
  g->loop.error_sample = g->loop.error_step = -1;
  loop_steps(&g->loop, 0, repeat, gym_before, gym_after, g);
  return !g->failed && g->loop.error_sample < 0;
}
