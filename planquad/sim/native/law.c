/* planquad's native law: the tracking law once in C, and the two engines that call it.
 *
 * planquad_law is the C twin of planquad.controllers.law.law_step: the same
 * operations in the same order (every sum of gain times error term by term from
 * the first term, no fused multiply-add: compiled with -ffp-contract=off), so the
 * two agree bit for bit (tests/controllers/test_law.py, without MuJoCo).
 * planquad_control (the continuous stage callback) and planquad_batch_step (the
 * sampled engine over a mujoco.batch.Batch) only move data in and out of it. */
#include <math.h>
#include <mujoco/mujoco.h>

#include "law.h"
#include "motor.c"   /* the motors, inlined into both engines (one unit) */

/* Sum of a[j] * b[j] for j < n, from the first term on. */
static double dot(const double *a, const double *b, int n) {
  double total = a[0] * b[0];
  for (int j = 1; j < n; j++) total = total + a[j] * b[j];
  return total;
}

/* The law itself; static inline so that both engines get it compiled into their loops
 * (a call per integrator stage and sample would cost a tenth of a bare step). */
static inline int law(const planquad_law_params *p, const double *x, const double *x_ref,
                      const double *u_ff, const double *K, const double *z,
                      const double *low, const double *high, const double *dx_ref_dg,
                      const double *du_ff_dg, const double *p_zdot,
                      double *u, double *cmd, double *zdot) {
  const int ng = p->n_gain, a = p->adapt_at;
  double e[8], ff[2] = {u_ff[0], u_ff[1]};
  double dg = p->adaptive ? z[a + 1] : 0.0;
  for (int j = 0; j < 6; j++) {
    double ref = x_ref[j];
    if (p->adaptive) ref = ref + dg * dx_ref_dg[j];     /* the reference for g_nom + dg */
    e[j] = x[j] - ref;
  }
  if (p->adaptive)
    for (int r = 0; r < 2; r++) ff[r] = ff[r] + dg * du_ff_dg[r];
  if (p->integral) {
    e[6] = z[0];
    e[7] = z[1];
  }
  for (int r = 0; r < 2; r++) u[r] = ff[r] - dot(K + r * ng, e, ng);
  if (p->adaptive) {
    /* MRAC (docs/controllers.md): F = rho F_law, M = sigma M_law; rates -gamma u_i s_i with
     * s_i = b_i' P e = R_ii K[i, :6] e (K = R^-1 B' P) and, for gravity, -gamma P[3, :6] e. */
    double s[2];
    for (int r = 0; r < 2; r++) s[r] = p->r[r] * dot(K + r * ng, e, 6);
    double rho = z[a], sigma = z[a + 2];
    double rate = -p->gamma[0] * u[0] * s[0];
    if ((rho <= p->rho_min && rate < 0) || (rho >= p->rho_max && rate > 0)) rate = 0.0;
    double srate = -p->gamma[2] * u[1] * s[1];
    if ((sigma <= p->rho_min && srate < 0) || (sigma >= p->rho_max && srate > 0)) srate = 0.0;
    zdot[a] = rate;
    double grate = -p->gamma[1] * dot(p_zdot, e, 6);
    if ((dg <= -p->dg_max && grate < 0) || (dg >= p->dg_max && grate > 0)) grate = 0.0;
    zdot[a + 1] = grate;
    zdot[a + 2] = srate;
    u[0] = rho * u[0];
    u[1] = sigma * u[1];
  }
  int saturated = 0;
  for (int r = 0; r < 2; r++) {
    cmd[r] = p->mix[2 * r] * u[0] + p->mix[2 * r + 1] * u[1];
    saturated |= cmd[r] < low[r] || cmd[r] > high[r];
  }
  if (p->integral) {
    /* Anti-windup by conditional integration: hold the integrals while a rotor saturates. */
    zdot[0] = saturated ? 0.0 : e[0];
    zdot[1] = saturated ? 0.0 : e[2];
  }
  if (p->adaptive && saturated)  /* no adapting on a command the rotors do not give */
    for (int k = a; k < a + 3; k++) zdot[k] = 0.0;
  return saturated;
}

int planquad_law(const planquad_law_params *p, const double *x, const double *x_ref,
                 const double *u_ff, const double *K, const double *z,
                 const double *low, const double *high, const double *dx_ref_dg,
                 const double *du_ff_dg, const double *p_zdot,
                 double *u, double *cmd, double *zdot) {
  return law(p, x, x_ref, u_ff, K, z, low, high, dx_ref_dg, du_ff_dg, p_zdot, u, cmd, zdot);
}

planquad_stage_law planquad_ctx;

void planquad_control(const void *model, void *data) {
  const mjModel *m = (const mjModel *)model;
  mjData *d = (mjData *)data;
  planquad_stage_law *c = &planquad_ctx;
  long j = lround((d->time - c->t0) * c->inv_dt);
  if (j < 0 || j >= c->n) {
    c->out_of_range++;
    j = j < 0 ? 0 : c->n - 1;
  }
  /* A step's last stage (an even point right after the odd mid-step ones) lands on the
   * point the next step starts on: it takes the force the step had (a held white force's
   * draw of this step, not the next one's). */
  const double *force = !c->force ? 0
      : c->force_end && !(j & 1) && c->previous == j - 1 ? c->force_end : c->force;
  if (force && !c->aero) {
    d->xfrc_applied[6 * c->body + 0] = force[2 * j];
    d->xfrc_applied[6 * c->body + 2] = force[2 * j + 1];
  }
  c->previous = j;
  const int ng = c->law.n_gain, adaptive = c->law.adaptive;
  double x[6], z[8], u[2], cmd[2], zdot[8];
  for (int k = 0; k < 6; k++) {
    int i = c->state_index[k];
    x[k] = i < m->nq ? d->qpos[i] : d->qvel[i - m->nq];
  }
  for (int k = 0; k < c->n_state; k++) z[k] = d->act[c->state_act[k]];
  law(&c->law, x, c->x_ref + 6 * j, c->u_ff + 2 * j, c->K + 2 * ng * j, z, c->low, c->high,
               adaptive ? c->dx_ref_dg + 6 * j : 0, adaptive ? c->du_ff_dg + 2 * j : 0,
               adaptive ? c->p_zdot + 6 * j : 0, u, cmd, zdot);
  double drive[2] = {cmd[0], cmd[1]}, mrow[10];   /* what the rotors' actuators get */
  if (c->motor_on) {   /* the thrust of this stage's speeds: exact at every RK4 stage */
    double omega[2] = {d->act[c->motor_act[0]], d->act[c->motor_act[1]]}, wc[2], wd[2];
    motor(&c->motor, cmd, omega, c->motor.battery ? d->act[c->battery_act] : 0.0, wc, wd, drive, mrow);
    for (int r = 0; r < 2; r++) d->ctrl[c->motor_actuator[r]] = wd[r];
    if (c->motor.battery) d->ctrl[c->battery_actuator] = mrow[9];
  }
  for (int r = 0; r < 2; r++) d->ctrl[c->actuator[r]] = drive[r];
  for (int k = 0; k < c->n_state; k++) d->ctrl[c->state_actuator[k]] = zdot[k];
  double aero[10];
  if (c->aero) {
    /* The wrench from the stage's state and the thrust the rotors give at this stage (the
     * motors' k_T omega^2 with motors, the filter's act with lag, else the command clamped), at
     * the actuators' gains now; with motors the rotor speeds are their state. */
    double thrust[2], w[3], omega[2];
    for (int r = 0; r < 2; r++) {
      double applied = c->motor_on ? drive[r] : c->act_index[r] >= 0 ? d->act[c->act_index[r]]
                       : (cmd[r] < c->low[r] ? c->low[r] : cmd[r] > c->high[r] ? c->high[r] : cmd[r]);
      thrust[r] = m->actuator_gainprm[mjNGAIN * c->actuator[r]] * applied;
      omega[r] = c->motor_on ? d->act[c->motor_act[r]] : 0.0;
    }
    planquad_aero(c->aero, x, thrust, c->air + 3 * j, c->motor_on ? omega : 0, w, aero);
    double *xfrc = d->xfrc_applied + 6 * c->body;
    xfrc[0] = force ? force[2 * j] + w[0] : w[0];
    xfrc[2] = force ? force[2 * j + 1] + w[1] : w[1];
    xfrc[4] = w[2];
  }
  /* Even grid points are step starts. The last stage of step i-1 lands on the
   * same point as the first stage of step i and comes first, so the row ends
   * up holding the step start's own state and command. */
  long row = j >> 1;
  if (!(j & 1) && row < c->capacity) {
    for (int k = 0; k < 6; k++) c->rec_x[6 * row + k] = x[k];
    for (int r = 0; r < 2; r++) {
      c->rec_u[2 * row + r] = u[r];
      c->rec_cmd[2 * row + r] = cmd[r];
      c->rec_act[2 * row + r] = c->motor_on ? drive[r] : c->act_index[r] >= 0 ? d->act[c->act_index[r]] : 0.0;
    }
    if (c->aero)
      for (int k = 0; k < 10; k++) c->rec_aero[10 * row + k] = aero[k];
    for (int k = 0; k < c->n_motor; k++) c->rec_motor[c->n_motor * row + k] = mrow[k];
  }
}

/* Whether sample i's simulation raised a MuJoCo warning before this step: a warning's entry at
 * c->warning_field nonzero (planquad.sim.sampled.warned_rows). */
static unsigned char warned_before(const planquad_batch_law *c, long i) {
  unsigned char any = 0;
  for (int w = 0; w < c->nwarn; w++) any |= c->warning[(i * c->nwarn + w) * 2 + c->warning_field] != 0;
  return any;
}

/* The verdict (planquad.sim.verdict.first_bad) and the metrics
 * (planquad.sim.metrics.TrackingStats.update_arrays) of sample i at step k of the block:
 * x (6) its state, cmd (2) the rotor commands sent, row its batch state row. Shared by the
 * built-in law's batch step and a user's compiled controller's (user.c). */
static void judge(const planquad_batch_law *c, long k, long i, const double *x, const double *cmd,
                  const double *low, const double *high, int saturated, const double *row,
                  unsigned char any) {
  if (c->diverged[i] >= 0) return;      /* its later steps do not count */
  const double *tref = c->true_ref + 6 * k;
  double ex = x[0] - tref[0], ez = x[2] - tref[2], et = x[4] - tref[4];
  double error = hypot(ex, ez);
  int finite = 1;
  for (int j = 0; j < 6; j++) finite &= isfinite(x[j]) != 0;
  if (!finite || !(error <= c->bound) || any) {
    c->diverged[i] = c->start + k;
    for (int j = 0; j < 6; j++) c->x_diverged[6 * i + j] = x[j];
    c->warned_diverged[i] = any;
    for (int w = 0; w < c->nwarn; w++)
      c->warnings_diverged[i * c->nwarn + w] = c->warning[(i * c->nwarn + w) * 2 + c->warning_field];
    return;
  }
  double e3[3] = {ex, ez, et};
  for (int j = 0; j < 3; j++) {
    c->sum_sq[3 * i + j] = c->sum_sq[3 * i + j] + e3[j] * e3[j];   /* in time order */
    double magnitude = fabs(e3[j]);
    if (magnitude > c->max_abs[3 * i + j]) c->max_abs[3 * i + j] = magnitude;
    c->final[3 * i + j] = e3[j];
  }
  if (error > c->max_position[i]) c->max_position[i] = error;
  c->saturated[i] += saturated;
  for (int r = 0; r < 2; r++) {
    double applied = c->lagged ? row[c->act_col[r]]
                               : (cmd[r] < low[r] ? low[r] : cmd[r] > high[r] ? high[r] : cmd[r]);
    double thrust = c->gains[2 * i + r] * applied;
    if (thrust > c->peak[i]) c->peak[i] = thrust;
  }
  c->steps[i] += 1;
}

/* Sample i at step k of the block: what drives its rotors (drive (2): the commands cmd, or with
 * motors their thrust k_T omega^2) into the batch's ctrl, the
 * external force, and, logged, its records (x (6), u (2), cmd, the rotors' act). Returns
 * whether it warned before this step. Shared with a user's compiled controller (user.c). */
static unsigned char apply(const planquad_batch_law *c, long k, long i, double *row, const double *x,
                           const double *u, const double *cmd, const double *drive) {
  const long S = c->S;
  for (int r = 0; r < 2; r++) row[c->ctrl_col[r]] = drive[r];   /* cmd, or the motors' thrust */
  if (c->force && !c->aero) {
    row[c->force_col[0]] = c->force[(k * 2) * S + i];
    row[c->force_col[1]] = c->force[(k * 2 + 1) * S + i];
  }
  if (c->aero) {
    /* The wrench at the step's start, held over the step as the command is: from the state,
     * the thrust the rotors give now (the motors' k_T omega^2, act with lag, else the command
     * clamped) and the air; with motors the rotor speeds are their state. */
    double thrust[2], air[3], w[3], record[10], omega[2];
    for (int r = 0; r < 2; r++) {
      double low = c->low[r * S + i], high = c->high[r * S + i];
      double applied = c->motor ? drive[r] : c->act_col[r] >= 0 ? row[c->act_col[r]]
                       : (cmd[r] < low ? low : cmd[r] > high ? high : cmd[r]);
      thrust[r] = c->gains[2 * i + r] * applied;
      omega[r] = c->motor ? row[c->motor_col[r]] : 0.0;
    }
    for (int j = 0; j < 3; j++) air[j] = c->air[(k * 3 + j) * S + i];
    planquad_aero(c->aero + i, x, thrust, air, c->motor ? omega : 0, w, record);
    row[c->force_col[0]] = c->force ? c->force[(k * 2) * S + i] + w[0] : w[0];
    row[c->force_col[1]] = c->force ? c->force[(k * 2 + 1) * S + i] + w[1] : w[1];
    row[c->torque_col] = w[2];
    if (c->record)
      for (int j = 0; j < 10; j++) c->rec_aero[10 * (k * S + i) + j] = record[j];
  }
  unsigned char any = warned_before(c, i);
  if (c->record) {
    long at = k * S + i;
    for (int j = 0; j < 6; j++) c->rec_x[6 * at + j] = x[j];
    for (int r = 0; r < 2; r++) {
      c->rec_u[2 * at + r] = u[r];
      c->rec_cmd[2 * at + r] = cmd[r];
      c->rec_act[2 * at + r] = c->act_col[r] >= 0 ? row[c->act_col[r]] : 0.0;
    }
    c->warned[at] = any;
  }
  return any;
}

/* What drives sample i's rotors at step k of the block, into drive (2): the commands cmd (2), or
 * with motors their thrust k_T omega^2 at the step's start, held over the step, as their
 * omega_dot (and the battery's current) are, written into the batch row; logged, the motors'
 * row. Shared by the built-in law's batch step and the flight computer's loop (avionics.c). */
static void drive_rotors(const planquad_batch_law *c, long k, long i, double *row, const double *cmd,
                         double *drive) {
  drive[0] = cmd[0];
  drive[1] = cmd[1];
  if (!c->motor) return;
  double omega[2] = {row[c->motor_col[0]], row[c->motor_col[1]]}, wc[2], wd[2], mrow[10];
  const planquad_motor *mp = c->motor + i;
  motor(mp, cmd, omega, mp->battery ? row[c->battery_col] : 0.0, wc, wd, drive, mrow);
  for (int r = 0; r < 2; r++) row[c->motor_ctrl_col[r]] = wd[r];
  if (mp->battery) row[c->battery_ctrl_col] = mrow[9];
  if (c->record)
    for (int j = 0; j < c->n_motor; j++) c->rec_motor[(k * c->S + i) * c->n_motor + j] = mrow[j];
}

/* Step k of the block for samples [lo, hi): each sample's law, command, records, verdict and
 * metrics are its own (planquad_batch_step over all of them; loop.c's threads take chunks). */
static void batch_range(const planquad_batch_law *c, long k, long lo, long hi) {
  const long S = c->S;
  const int ng = c->law.n_gain, adaptive = c->law.adaptive;
  const double *Kk = c->K + k * 2 * ng;
  for (long i = lo; i < hi; i++) {
    double *row = c->state + i * c->nstate;
    double x[6], ref[6], z[8], u[2], cmd[2], zdot[8];
    double low[2] = {c->low[i], c->low[S + i]}, high[2] = {c->high[i], c->high[S + i]};
    for (int j = 0; j < 6; j++) {
      x[j] = row[c->x_col[j]];
      ref[j] = c->ref_per_sample ? c->x_ref[(k * 6 + j) * S + i] : c->x_ref[k * 6 + j];
    }
    for (int j = 0; j < c->n_state; j++) z[j] = row[c->state_col[j]];
    int saturated = law(&c->law, x, ref, c->u_ff + 2 * k, Kk, z, low, high,
                                 adaptive ? c->dx_ref_dg + 6 * k : 0, adaptive ? c->du_ff_dg + 2 * k : 0,
                                 adaptive ? c->p_zdot + 6 * k : 0, u, cmd, zdot);
    for (int j = 0; j < c->n_state; j++) row[c->state_ctrl_col[j]] = zdot[j];
    double drive[2];
    drive_rotors(c, k, i, row, cmd, drive);
    unsigned char any = apply(c, k, i, row, x, u, cmd, drive);
    judge(c, k, i, x, cmd, low, high, saturated, row, any);
  }
}

void planquad_batch_step(const planquad_batch_law *c, long k) {
  batch_range(c, k, 0, c->S);
}
