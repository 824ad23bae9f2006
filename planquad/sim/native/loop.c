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

/* The threads' shared schedule: a phase is one pass over the samples, handed out in chunks to
 * whichever thread asks next (the caller's too), so that a thread the machine does not schedule
 * in time holds up nothing but a chunk it took. A phase is a generation: a thread woken late
 * finds the current phase's chunks (whatever the caller does between phases is done before the
 * next generation starts) or none. A chunk's work is `work(arg, thread, lo, hi)`: 1, or 0 (a
 * failure the caller looks at); the phase's answer is the AND of its chunks' (the same in any
 * order). */
typedef int (*loop_chunk_fn)(void *arg, int t, long lo, long hi);

typedef struct {
  pthread_mutex_t mu;
  pthread_cond_t wake, finished;
  long generation, next, total, chunk, pending;
  int stop, ok;
  loop_chunk_fn work;
  void *arg;
} loop_pool;

typedef struct {
  loop_pool *pool;
  int t;
} loop_worker;

/* Take and do chunks of the current phase until none is left; called with the lock held. */
static void pool_drain(loop_pool *p, int t) {
  while (p->next < p->total) {
    const long lo = p->next, hi = lo + p->chunk < p->total ? lo + p->chunk : p->total;
    const loop_chunk_fn work = p->work;
    void *arg = p->arg;
    p->next = hi;
    p->pending++;
    pthread_mutex_unlock(&p->mu);
    const int ok = work(arg, t, lo, hi);
    pthread_mutex_lock(&p->mu);
    p->ok &= ok;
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

/* One phase over samples [0, S): every chunk done (by any thread) when it returns. */
static int pool_phase(loop_pool *p, long S, loop_chunk_fn work, void *arg) {
  pthread_mutex_lock(&p->mu);
  p->generation++;
  p->next = 0;
  p->total = S;
  p->work = work;
  p->arg = arg;
  p->ok = 1;
  pthread_cond_broadcast(&p->wake);
  pool_drain(p, 0);
  while (p->pending > 0) pthread_cond_wait(&p->finished, &p->mu);
  const int ok = p->ok;
  pthread_mutex_unlock(&p->mu);
  return ok;
}

/* The threads a block's steps use: nthread (at most 16), fewer where one would get fewer than
 * per_thread samples. */
static long loop_threads(const planquad_loop *c) {
  long threads = c->nthread > 1 ? c->nthread : 1;
  if (threads > 16) threads = 16;
  while (threads > 1 && c->S / threads < (c->per_thread > 0 ? c->per_thread : 1)) threads--;
  return threads;
}

/* The pool's threads (thread 0 is the caller): `threads` asked, returns how many there are. */
static long pool_start(loop_pool *p, long S, long threads, loop_worker *work, pthread_t *id) {
  *p = (loop_pool){PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, PTHREAD_COND_INITIALIZER,
                   0, 0, 0, 1, 0, 0, 1, 0, 0};
  p->chunk = S / (4 * threads) > 1 ? S / (4 * threads) : 1;     /* four chunks a thread */
  long started = 1;
  for (; started < threads; started++) {
    work[started] = (loop_worker){p, (int)started};
    if (pthread_create(&id[started], 0, loop_work, &work[started]) != 0) break;   /* fewer, then */
  }
  return started;
}

static void pool_stop(loop_pool *p, long started, pthread_t *id) {
  pthread_mutex_lock(&p->mu);
  p->stop = 1;
  pthread_cond_broadcast(&p->wake);
  pthread_mutex_unlock(&p->mu);
  for (long t = 1; t < started; t++) pthread_join(id[t], 0);
}

static int physics_chunk(void *arg, int t, long lo, long hi) {
  planquad_loop_physics((planquad_loop *)arg, t, lo, hi);
  return 1;
}

static long loop_steps(planquad_loop *c, long k0, long k1, loop_before_fn before, loop_after_fn after,
                       void *arg) {
  const long S = c->S, threads = loop_threads(c);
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
  loop_pool pool;
  loop_worker work[16];
  pthread_t id[16];
  const long started = pool_start(&pool, S, threads, work, id);
  for (; k < k1; k++) {
    if (before(arg, k) != 1) break;
    pool_phase(&pool, S, physics_chunk, c);
    if (c->error_sample >= 0) { c->error_step = k; break; }
    if (after) after(arg, k);
  }
  pool_stop(&pool, started, id);
  return k;
}

/* The built-in law fused with the physics: a chunk takes step k of its samples, the law's
 * (law.c's batch_range: a sample's law, records, verdict and metrics are its own) and then
 * their mj_steps, with no barrier between them; one barrier a step. */
typedef struct {
  planquad_loop *c;
  long k;
} law_fused;

static int law_chunk(void *arg, int t, long lo, long hi) {
  law_fused *w = (law_fused *)arg;
  batch_range((const planquad_batch_law *)w->c->law, w->k, lo, hi);
  planquad_loop_physics(w->c, t, lo, hi);
  return 1;
}

static long law_steps(planquad_loop *c, long k0, long k1, long threads) {
  loop_pool pool;
  loop_worker work[16];
  pthread_t id[16];
  const long started = pool_start(&pool, c->S, threads, work, id);
  law_fused w = {c, k0};
  for (; w.k < k1; w.k++) {
    pool_phase(&pool, c->S, law_chunk, &w);
    if (c->error_sample >= 0) { c->error_step = w.k; break; }     /* MuJoCo raised: stop after this step */
  }
  pool_stop(&pool, started, id);
  return w.k;
}

/* The flight computer fused with the physics. Its step has two passes (avionics.c): the sensors
 * and filters of every sample, then, if every filter is finite, the schedule of the commands in
 * flight (shared: once, on the caller's thread) and each sample's law, commands, records and
 * verdict. A chunk takes, for its samples, pass 2 of step k, their mj_steps and pass 1 of step
 * k + 1 (which reads nothing but the sample's own state after its mj_step): one barrier a step,
 * after which the caller checks the filters and schedules step k + 1. The block's first pass 1
 * is a phase of its own; its last step takes no pass 1 of the next (the next block's tables are
 * not loaded yet). A filter not finite at step k + 1 stops the block there as
 * planquad_flight_step does: every sample's step k done, nothing of k + 1 applied. */
typedef struct {
  planquad_loop *c;
  flight_range now, next;     /* pass 2 of step k, pass 1 of step k + 1 (next.k < 0: none) */
} flight_fused;

static int flight_sense_chunk(void *arg, int t, long lo, long hi) {
  (void)t;
  return flight_sense(&((flight_fused *)arg)->now, lo, hi);
}

static int flight_chunk(void *arg, int t, long lo, long hi) {
  flight_fused *w = (flight_fused *)arg;
  flight_act(&w->now, lo, hi);
  planquad_loop_physics(w->c, t, lo, hi);
  return w->next.k < 0 ? 1 : flight_sense(&w->next, lo, hi);
}

/* With a law called in Python at the control steps (f->external): a control step k0 not yet
 * pending is prepared (planquad_flight_prepare: its pass 1 and the state seen) and the call returns
 * k0, Python's turn; a pending one skips its pass 1 (done), and the steps go on as far as the next
 * control step, which is prepared after the pool's last phase and returned. */
static long flight_steps(planquad_loop *c, long k0, long k1, long threads) {
  planquad_flight *f = (planquad_flight *)c->law;
  int due[2][3];
  long long m[2][3];
  int at = 0;       /* which of due, m the step now uses */
  flight_fused w = {.c = c};
  w.now = flight_begin(f, k0, due[at], m[at]);
  const int external = f->external;
  if (external && w.now.computed && f->pending != w.now.s) {
    planquad_flight_prepare(f, k0);
    return k0;
  }
  loop_pool pool;
  loop_worker work[16];
  pthread_t id[16];
  const long started = pool_start(&pool, c->S, threads, work, id);
  long k = k0, turn = -1;
  if (!(external && w.now.computed) && !pool_phase(&pool, c->S, flight_sense_chunk, &w)) {
    f->failed = w.now.s;
  } else {
    for (; k < k1; k++) {
      flight_schedule(&w.now);
      if (external && w.now.computed) f->pending = -1;
      if (k + 1 < k1) w.next = flight_begin(f, k + 1, due[1 - at], m[1 - at]);
      else w.next.k = -1;
      if (external && w.next.k >= 0 && w.next.computed) {     /* Python's turn after this step */
        turn = k + 1;
        w.next.k = -1;
      }
      const int ok = pool_phase(&pool, c->S, flight_chunk, &w);
      if (c->error_sample >= 0) { c->error_step = k; turn = -1; break; }     /* MuJoCo raised: stop after this step */
      if (turn >= 0) { k++; break; }
      if (k + 1 == k1) continue;
      if (!ok) {
        f->failed = w.next.s;
        k++;
        break;
      }
      w.now = w.next;
      at = 1 - at;
    }
  }
  pool_stop(&pool, started, id);
  if (turn >= 0) planquad_flight_prepare(f, turn);      /* a filter not finite: failed, not pending */
  return k;
}

long planquad_loop_run(planquad_loop *c, long k0, long k1) {
  c->error_sample = c->error_step = -1;
  const long threads = loop_threads(c);
  if (k0 < k1 && threads > 1 && c->fuse && !c->live) {
    if (c->kind == 0) return law_steps(c, k0, k1, threads);
    if (c->kind == 1) return flight_steps(c, k0, k1, threads);
  }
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
