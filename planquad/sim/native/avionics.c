/* The flight computer's loop in C: the twin of planquad.avionics.flight_computer.
 * RunningFlightComputer.step (without an estimator) and of the sampled engine's Python step
 * around it (planquad.sim.sampled.SampledLoop._python_steps). Compiled in one unit after
 * law.c (its static law, drive_rotors, apply and judge), with -ffp-contract=off: every sum in the
 * Python reference's order, no fused multiply-add, so the two agree bit for bit
 * (tests/sim/test_flight_native.py).
 *
 * Per physics step s, for each sample:
 *   sensed   = x + noise                      (the disturbances' sensor noise, if any)
 *   each channel due (s % divisor == 0), measurement m = s / divisor:
 *     bias   = bias + walk * sqrt(dt) * n_walk    (m > 0: the bias walks between measurements)
 *     value  = sensed[index] + bias + std * n_noise
 *   every `divisor` steps: the law from the state seen (each measured component as last
 *     measured, Xdot and Zdot by the last two positions; the reference's before there are two),
 *     its command queued to land `delay` steps later
 *   with an estimator: predict over the last step (s > 0) with the command held, then update
 *     with each channel measured, in the sensors' order; the law is given its estimate
 *   the commands landed by now: the last one acts (before the first, the initial command).
 * With `external` (a law called in Python at the control steps: the MPC, planquad.sim.native.held)
 * a control step stops after its sensors and filters with the state seen (planquad_flight_prepare)
 * and goes on, called again, with the command Python computed from it; every other step as above.
 * The normals n are planquad.avionics.sensors._normals' counter-based Philox4x64-10 draws with
 * the Box-Muller transform (planquad.randoms.box_muller), computed here per measurement (no
 * table: a measurement's four words depend on its seed, channel and number only). */
#include <pthread.h>

#include "avionics.h"

/* numpy's Philox (numpy.random.Philox: Philox4x64-10) at counter (c, 0, 0, 0) with key k: the
 * four words of the block its random_raw gives after advance(c - 1). */
static void philox4x64(unsigned long long c, const unsigned long long *key, unsigned long long *out) {
  unsigned long long x[4] = {c, 0, 0, 0}, k0 = key[0], k1 = key[1];
  for (int r = 0; r < 10; r++) {
    __uint128_t p0 = (__uint128_t)0xD2E7470EE14C6C93ULL * x[0], p1 = (__uint128_t)0xCA5A826395121157ULL * x[2];
    unsigned long long hi0 = (unsigned long long)(p0 >> 64), lo0 = (unsigned long long)p0;
    unsigned long long hi1 = (unsigned long long)(p1 >> 64), lo1 = (unsigned long long)p1;
    x[0] = hi1 ^ x[1] ^ k0;
    x[1] = lo1;
    x[2] = hi0 ^ x[3] ^ k1;
    x[3] = lo0;
    k0 += 0x9E3779B97F4A7C15ULL;
    k1 += 0xBB67AE8584CAA73BULL;
  }
  for (int j = 0; j < 4; j++) out[j] = x[j];
}

/* Measurement m's standard normals (sensors._normals: 2 noise, 2 bias walk) for seed and channel:
 * words (w0, w1), (w2, w3) are Box-Muller pairs, u = ((w >> 11) + 0.5) 2^-53, radius
 * sqrt(-2 log u0), angle 2 pi u1 (planquad.randoms.box_muller, its operations in its order);
 * the normals are [r0 cos a0, r1 cos a1, r0 sin a0, r1 sin a1]. */
static void normals(unsigned long long seed, unsigned long long channel, long long m, double *out) {
  const unsigned long long key[2] = {seed, channel};
  unsigned long long w[4];
  philox4x64((unsigned long long)m + 1ULL, key, w);
  double radius[2], angle[2];
  for (int p = 0; p < 2; p++) {
    double u0 = ((double)(w[2 * p] >> 11) + 0.5) * 0x1p-53, u1 = ((double)(w[2 * p + 1] >> 11) + 0.5) * 0x1p-53;
    radius[p] = sqrt(-2.0 * log(u0));
    angle[p] = 6.283185307179586 * u1;      /* 2 * math.pi, one float64 */
  }
  out[0] = radius[0] * cos(angle[0]);
  out[1] = radius[1] * cos(angle[1]);
  out[2] = radius[0] * sin(angle[0]);
  out[3] = radius[1] * sin(angle[1]);
}

void planquad_sensor_normals(unsigned long long seed, unsigned long long channel, long long m, double *out) {
  normals(seed, channel, m, out);
}

/* np.clip(v, lo, hi) as numpy computes it for float64: max then min, NaN kept, and a tie
 * taking the bound (np.clip(-0.0, 0.0, 1.0) is 0.0). */
static double np_clip(double v, double lo, double hi) {
  double t = isnan(v) ? v : (v > lo ? v : lo);
  return isnan(t) ? t : (t < hi ? t : hi);
}

/* Sample i's measurements at step s (the sensors' state), and its filter's predict and updates.
 * Returns 0 where the filter's state or covariance is not finite. */
static int sense(planquad_flight *c, long i, long long s, const int *due, const long long *m,
                 const double *sensed, const double *low, const double *high) {
  const long S = c->base.S;
  for (int ch = 0; ch < c->n_channel; ch++) {
    const planquad_channel *q = &c->channel[ch];
    if (!due[ch]) continue;
    double draw[4];
    normals(q->seed[i], q->key_channel, m[ch], draw);
    for (int r = 0; r < q->n; r++) {
      long at = r * S + i;
      if (m[ch] > 0) q->bias[at] = q->bias[at] + q->walk[at] * q->sqrt_dt * draw[2 + r];
      q->previous[at] = q->latest[at];
      q->latest[at] = sensed[q->index[r]] + q->bias[at] + q->std[at] * draw[r];
    }
  }
  if (!c->ekf) return 1;
  const int n = c->n_ekf;
  double *xh = c->ekf_x + i * n, *P = c->ekf_P + i * n * n;
  const planquad_ekf *f = c->ekf + i;
  if (s > 0) {      /* over the last step, with the command that was held over it */
    double held[2], u[2];
    for (int r = 0; r < 2; r++) held[r] = np_clip(c->applied_cmd[2 * i + r], low[r], high[r]);
    if (c->lag) {
      double *rotor = c->rotor_thrust + 2 * i;
      for (int r = 0; r < 2; r++) {
        double start = rotor[r], cmd = held[r];
        held[r] = cmd + (start - cmd) * c->mean_scale;
        rotor[r] = cmd + (start - cmd) * c->decay;
      }
    }
    u[0] = held[0] + held[1];
    u[1] = (held[0] - held[1]) * c->arm;
    planquad_ekf_predict(f, u, xh, P);
  }
  for (int ch = 0; ch < c->n_channel; ch++) {
    const planquad_channel *q = &c->channel[ch];
    if (!due[ch]) continue;
    double z[2], r[2];
    for (int j = 0; j < q->n; j++) {
      z[j] = q->latest[j * S + i];
      r[j] = q->r[i * q->n + j];
    }
    planquad_ekf_update(f, q->n, q->index, q->bias_row, z, r, xh, P);
  }
  int finite = 1;
  for (int j = 0; j < n; j++) finite &= isfinite(xh[j]) != 0;
  for (int j = 0; j < n * n; j++) finite &= isfinite(P[j]) != 0;
  return finite;
}

/* The state sample i's law is given (6): its filter's estimate xh; or each measured component
 * as last measured (Xdot, Zdot from the last two positions; ref's before there are two), the
 * rest as sensed. */
static void seen_state(const planquad_flight *c, long i, const double *ref, const double *sensed,
                       const double *xh, double *seen) {
  const long S = c->base.S;
  if (c->ekf) {
    for (int j = 0; j < 6; j++) seen[j] = xh[j];
    return;
  }
  for (int j = 0; j < 6; j++) seen[j] = sensed[j];
  for (int ch = 0; ch < c->n_channel; ch++) {
    const planquad_channel *q = &c->channel[ch];
    for (int r = 0; r < q->n; r++) seen[q->index[r]] = q->latest[r * S + i];
  }
  if (c->position >= 0) {
    const planquad_channel *q = &c->channel[c->position];
    double p0 = q->previous[i], p1 = q->previous[S + i];
    if (isnan(p0) || isnan(p1)) {
      seen[1] = ref[1];
      seen[3] = ref[3];
    } else {
      seen[1] = (q->latest[i] - p0) / c->period;
      seen[3] = (q->latest[S + i] - p1) / c->period;
    }
  }
}

/* Sample i's own logged signals into sig (n_signal): when the acting command was computed,
 * whether one was computed now, the measurements held and, with a filter, its estimate,
 * variances, NEES against the truth x, and its bias and model-error states. */
static void record_signals(const planquad_flight *c, long i, double applied_time, int computed,
                           const double *x, double *sig) {
  const long S = c->base.S;
  const int n = c->n_ekf;
  int at = 0;
  sig[at++] = applied_time;
  sig[at++] = computed ? 1.0 : 0.0;
  for (int ch = 0; ch < c->n_channel; ch++)
    for (int r = 0; r < c->channel[ch].n; r++) sig[at++] = c->channel[ch].latest[r * S + i];
  if (c->ekf) {
    const planquad_ekf *f = c->ekf + i;
    const double *xh = c->ekf_x + i * n, *P = c->ekf_P + i * n * n;
    for (int j = 0; j < 6; j++) sig[at++] = xh[j];
    for (int j = 0; j < 6; j++) sig[at++] = P[j * n + j];
    sig[at++] = planquad_ekf_nees(n, xh, P, x);
    if (f->bias >= 0) {
      sig[at++] = xh[f->bias];
      sig[at++] = P[f->bias * n + f->bias];
    }
    if (f->accel >= 0) {
      for (int j = 0; j < 4; j++) sig[at++] = xh[f->accel + j];
      for (int j = 0; j < 4; j++) sig[at++] = P[(f->accel + j) * n + f->accel + j];
    }
  }
  for (int j = 0; j < c->n_inner; j++) sig[at++] = c->inner_signals[i * c->n_inner + j];
}

/* One step's work over samples [lo, hi): pass 1 the sensors and filters, pass 2 the rest. */
typedef struct {
  planquad_flight *c;
  long k, lo, hi;
  long long s;
  int pass, computed, slot, land, finite;
  const int *due;
  const long long *m;
} flight_range;

static void sense_range(flight_range *w) {
  planquad_flight *c = w->c;
  const planquad_batch_law *b = &c->base;
  const long S = b->S, k = w->k;
  int finite = 1;
  for (long i = w->lo; i < w->hi; i++) {
    const double *row = b->state + i * b->nstate;
    double sensed[6], low[2] = {b->low[i], b->low[S + i]}, high[2] = {b->high[i], b->high[S + i]};
    for (int j = 0; j < 6; j++) {
      double x = row[b->x_col[j]];
      sensed[j] = c->noise ? x + c->noise[(k * 6 + j) * S + i] : x;
    }
    finite &= sense(c, i, w->s, w->due, w->m, sensed, low, high);
  }
  w->finite = finite;
}

static void act_range(flight_range *w);

static void *flight_work(void *arg) {
  flight_range *w = (flight_range *)arg;
  if (w->pass == 1) sense_range(w);
  else act_range(w);
  return 0;
}

/* Run pass `pass` over every sample, split over the threads where it pays. */
static int run_pass(planquad_flight *c, flight_range *proto) {
  const long S = c->base.S;
  long threads = c->nthread > 1 ? c->nthread : 1;
  if (threads > 16) threads = 16;
  while (threads > 1 && S / threads < (c->per_thread > 0 ? c->per_thread : 1)) threads--;
  flight_range work[16];
  pthread_t id[16];
  int started[16] = {0};
  for (long t = 0; t < threads; t++) {
    work[t] = *proto;
    work[t].lo = S * t / threads;
    work[t].hi = S * (t + 1) / threads;
  }
  for (long t = 1; t < threads; t++) started[t] = pthread_create(&id[t], 0, flight_work, &work[t]) == 0;
  flight_work(&work[0]);
  for (long t = 1; t < threads; t++) {
    if (started[t]) pthread_join(id[t], 0);
    else flight_work(&work[t]);        /* no thread to be had: this one does it */
  }
  int finite = 1;
  for (long t = 0; t < threads; t++) finite &= work[t].finite;
  return finite;
}

/* Step k's plan, the same for every sample: its physics step, whether a command is computed,
 * each channel's due flag and measurement number (into due, m: 3 each, which the plan points to). */
static flight_range flight_begin(planquad_flight *c, long k, int *due, long long *m) {
  const long long s = c->base.start + k;
  for (int ch = 0; ch < c->n_channel; ch++) {
    due[ch] = s % c->channel[ch].divisor == 0;
    m[ch] = s / c->channel[ch].divisor;
  }
  flight_range plan = {c, k, 0, 0, s, 1, s % c->divisor == 0, -1, -1, 1, due, m};
  return plan;
}

/* Pass 1 (the sensors and filters) of plan's step over samples [lo, hi): 1, or 0 where a
 * sample's filter is not finite. */
static int flight_sense(const flight_range *plan, long lo, long hi) {
  flight_range w = *plan;
  w.pass = 1, w.lo = lo, w.hi = hi;
  sense_range(&w);
  return w.finite;
}

/* Between the passes, once: where this step's command goes and which command (if any) lands
 * now (the ring's schedule is the same for every sample), into plan for pass 2. */
static void flight_schedule(flight_range *plan) {
  planquad_flight *c = plan->c;
  int slot = -1, land = -1;
  if (plan->computed) {
    slot = (c->head + c->count) % c->capacity;
    c->flight_step[slot] = plan->s + c->delay;
    c->flight_time[slot] = c->t[plan->k];
    c->count++;
  }
  while (c->count > 0 && c->flight_step[c->head] <= plan->s) {
    land = c->head;
    c->head = (c->head + 1) % c->capacity;
    c->count--;
  }
  if (land >= 0) c->applied_time = c->flight_time[land];
  plan->pass = 2;
  plan->slot = slot;
  plan->land = land;
}

/* Pass 2 (the law, the commands, the records, the verdicts) of a scheduled plan over [lo, hi). */
static void flight_act(const flight_range *plan, long lo, long hi) {
  flight_range w = *plan;
  w.pass = 2, w.lo = lo, w.hi = hi;
  act_range(&w);
}

/* With external, at a control step: the state each sample's law is given, into seen (S, 6), once
 * pass 1 is done (as act_range computes it before the built-in law). */
static void flight_seen(planquad_flight *c, long k) {
  const planquad_batch_law *b = &c->base;
  const long S = b->S;
  const double *ref = b->x_ref + 6 * k;
  for (long i = 0; i < S; i++) {
    const double *row = b->state + i * b->nstate;
    double sensed[6];
    for (int j = 0; j < 6; j++) {
      const double x = row[b->x_col[j]];
      sensed[j] = c->noise ? x + c->noise[(k * 6 + j) * S + i] : x;
    }
    seen_state(c, i, ref, sensed, c->ekf ? c->ekf_x + i * c->n_ekf : 0, c->seen + 6 * i);
  }
}

int planquad_flight_prepare(planquad_flight *c, long k) {
  int due[3];
  long long m[3];
  flight_range plan = flight_begin(c, k, due, m);
  if (!run_pass(c, &plan)) {
    c->failed = plan.s;
    return 0;
  }
  flight_seen(c, k);
  c->pending = plan.s;
  return 1;
}

int planquad_flight_step(planquad_flight *c, long k) {
  int due[3];
  long long m[3];
  flight_range plan = flight_begin(c, k, due, m);
  const int turn = c->external && plan.computed;     /* the law's command comes from Python */
  if (turn && c->pending != plan.s) return planquad_flight_prepare(c, k) ? 2 : 0;
  /* First every sample's sensors and filter: a filter that is not finite stops the run before
   * any sample's step is applied (the Python loop raises there). At a pending step, done. */
  if (!turn && !run_pass(c, &plan)) {
    c->failed = plan.s;
    return 0;
  }
  flight_schedule(&plan);
  run_pass(c, &plan);
  if (turn) c->pending = -1;
  return 1;
}

static void act_range(flight_range *w) {
  planquad_flight *c = w->c;
  const planquad_batch_law *b = &c->base;
  const long S = b->S, k = w->k;
  const int ng = b->law.n_gain, adaptive = b->law.adaptive;
  const int computed = w->computed, slot = w->slot, land = w->land, external = c->external;
  const double *Kk = external ? 0 : b->K + k * 2 * ng;
  const double *ref = b->x_ref + 6 * k;
  const int n = c->n_ekf;
  w->finite = 1;
  for (long i = w->lo; i < w->hi; i++) {
    double *row = b->state + i * b->nstate;
    double x[6], sensed[6];
    for (int j = 0; j < 6; j++) {
      x[j] = row[b->x_col[j]];
      sensed[j] = c->noise ? x[j] + c->noise[(k * 6 + j) * S + i] : x[j];
    }
    double low[2] = {b->low[i], b->low[S + i]}, high[2] = {b->high[i], b->high[S + i]};
    double *zdot = c->zdot + i * b->n_state;
    const double *xh = c->ekf ? c->ekf_x + i * n : 0;
    if (computed && external) {         /* Python's command for this step (planquad_flight_prepare) */
      for (int r = 0; r < 2; r++) {
        c->flight_cmd[(slot * S + i) * 2 + r] = c->ext_cmd[2 * i + r];
        c->flight_u[(slot * S + i) * 2 + r] = c->ext_u[2 * i + r];
      }
    } else if (computed) {
      double seen[6], z[8], u[2], cmd[2];
      seen_state(c, i, ref, sensed, xh, seen);
      for (int j = 0; j < b->n_state; j++) z[j] = row[b->state_col[j]];
      law(&b->law, seen, ref, b->u_ff + 2 * k, Kk, z, low, high,
          adaptive ? b->dx_ref_dg + 6 * k : 0, adaptive ? b->du_ff_dg + 2 * k : 0,
          adaptive ? b->p_zdot + 6 * k : 0, u, cmd, zdot);
      for (int r = 0; r < 2; r++) {
        c->flight_cmd[(slot * S + i) * 2 + r] = cmd[r];
        c->flight_u[(slot * S + i) * 2 + r] = u[r];
      }
    }
    if (land >= 0)
      for (int r = 0; r < 2; r++) {
        c->applied_cmd[2 * i + r] = c->flight_cmd[(land * S + i) * 2 + r];
        c->applied_u[2 * i + r] = c->flight_u[(land * S + i) * 2 + r];
      }
    const double *cmd = c->applied_cmd + 2 * i, *u = c->applied_u + 2 * i;
    for (int j = 0; j < b->n_state; j++) row[b->state_ctrl_col[j]] = zdot[j];
    double drive[2];
    drive_rotors(b, k, i, row, cmd, drive);
    unsigned char any = apply(b, k, i, row, x, u, cmd, drive);
    if (b->record) {
      record_signals(c, i, c->applied_time, computed, x, c->rec_signals + (k * S + i) * c->n_signal);
    }
    int saturated = 0;
    for (int r = 0; r < 2; r++) saturated |= cmd[r] < low[r] || cmd[r] > high[r];
    judge(b, k, i, x, cmd, low, high, saturated, row, any);
  }
}

/* The Gymnasium environments' loop (planquad.gym.native): sample i at its own step s = step[i],
 * the same work as planquad_flight_step's for a sample, in one pass (RunningFlightComputer.step
 * with S = 1), the action joined to the law's command where one is computed (as
 * planquad.gym.core._Corrected: residual, cmd + c and [F, M] + [c1 + c2, (c1 - c2) arm] with
 * c = (scale hover) a; else cmd = hover (1 + a), [F, M] from it). */
int planquad_flight_each_step(planquad_flight_each *e, long r) {
  planquad_flight *c = &e->f;
  const planquad_batch_law *b = &c->base;
  const long S = b->S;
  const int ng = b->law.n_gain, n = c->n_ekf, cap = c->capacity;
  for (long i = 0; i < S; i++) {
    if (!e->live[i]) continue;
    const long long s = e->step[i];
    double *row = b->state + i * b->nstate;
    double x[6], low[2] = {b->low[i], b->low[S + i]}, high[2] = {b->high[i], b->high[S + i]};
    for (int j = 0; j < 6; j++) x[j] = row[b->x_col[j]];
    int due[3];
    long long m[3];
    for (int ch = 0; ch < c->n_channel; ch++) {
      const int divisor = c->channel[ch].divisor;
      due[ch] = s % divisor == 0;
      m[ch] = s / divisor;
    }
    if (!sense(c, i, s, due, m, x, low, high)) {
      e->failed = i;
      return 0;
    }
    const long at = r * S + i;
    const int computed = s % c->divisor == 0;
    double *zdot = c->zdot + i * b->n_state;
    if (computed) {
      double seen[6], z[8], u[2], cmd[2];
      const double *ref = e->x_ref + 6 * at, *xh = c->ekf ? c->ekf_x + i * n : 0;
      seen_state(c, i, ref, x, xh, seen);
      for (int j = 0; j < b->n_state; j++) z[j] = row[b->state_col[j]];
      law(&b->law, seen, ref, e->u_ff + 2 * at, e->K + 2 * ng * at, z, low, high, 0, 0, 0, u, cmd, zdot);
      const double *a = e->action + 2 * i;
      if (e->residual) {
        const double gain = e->scale * e->hover[i];
        double corr[2] = {gain * a[0], gain * a[1]};
        u[0] = u[0] + (corr[0] + corr[1]);
        u[1] = u[1] + (corr[0] - corr[1]) * c->arm;
        cmd[0] = cmd[0] + corr[0];
        cmd[1] = cmd[1] + corr[1];
      } else {
        for (int q = 0; q < 2; q++) cmd[q] = e->hover[i] * (1.0 + a[q]);
        u[0] = cmd[0] + cmd[1];
        u[1] = (cmd[0] - cmd[1]) * c->arm;
      }
      int slot = (e->head[i] + e->count[i]) % cap;
      e->ring_step[i * cap + slot] = s + c->delay;
      e->ring_time[i * cap + slot] = e->t[at];
      e->count[i]++;
      for (int q = 0; q < 2; q++) {
        c->flight_cmd[(slot * S + i) * 2 + q] = cmd[q];
        c->flight_u[(slot * S + i) * 2 + q] = u[q];
      }
    }
    while (e->count[i] > 0 && e->ring_step[i * cap + e->head[i]] <= s) {
      const int land = e->head[i];
      e->applied_time[i] = e->ring_time[i * cap + land];
      for (int q = 0; q < 2; q++) {
        c->applied_cmd[2 * i + q] = c->flight_cmd[(land * S + i) * 2 + q];
        c->applied_u[2 * i + q] = c->flight_u[(land * S + i) * 2 + q];
      }
      e->head[i] = (land + 1) % cap;
      e->count[i]--;
    }
    for (int q = 0; q < 2; q++) {
      row[b->ctrl_col[q]] = c->applied_cmd[2 * i + q];
      e->out_cmd[2 * i + q] = c->applied_cmd[2 * i + q];
      e->out_u[2 * i + q] = c->applied_u[2 * i + q];
    }
    for (int j = 0; j < b->n_state; j++) row[b->state_ctrl_col[j]] = zdot[j];
    if (e->out_signals) record_signals(c, i, e->applied_time[i], computed, x, e->out_signals + i * c->n_signal);
  }
  return 1;
}
