/* The tabulated control law of planquad.sim.StageCallback, as a native MuJoCo
 * control callback: MuJoCo calls it without the GIL or Python's call overhead.
 * It must compute what the Python callback computes (tests hold them to 1e-12).
 * One process-global context, as mjcb_control itself is process-global. */
#include <math.h>
#include <mujoco/mujoco.h>

typedef struct {
  double t0, inv_dt;       /* table grid: t0 + j / inv_dt */
  long n;                  /* grid points in the table */
  const double *x_ref;     /* (n, 6) */
  const double *u_ff;      /* (n, 2) */
  const double *K;         /* (n, 2, n_gain): state error, then the integral states */
  int state_index[6];      /* x[k] = concat(qpos, qvel)[state_index[k]] */
  int actuator[2];         /* actuator ids of rotor 1, rotor 2 */
  int act_index[2];        /* act addresses, or -1 without lag */
  double mix[4];           /* eq. (6), row-major 2x2 */
  int n_gain;              /* 6, or 8 with integral action on the X and Z errors */
  int integral_act[2];     /* act addresses of the two error integrators */
  int integral_actuator[2];/* their actuator ids: ctrl = the error they integrate */
  double low[2], high[2];  /* rotor command range, for anti-windup (+-inf: unlimited) */
  int adaptive;            /* adapt the thrust scale rho and the gravity offset dg */
  int adapt_act[3];        /* act addresses of rho, dg and sigma */
  int adapt_actuator[3];   /* their integrator actuator ids: ctrl = the adaptation rates */
  double gamma[3];         /* adaptation gains of rho, dg and sigma */
  double r0, r1, m_nom;    /* R's diagonal and the nominal mass */
  double rho_min, rho_max; /* projection bounds of rho */
  const double *dx_ref_dg; /* (n, 6) the reference's and feedforward's sensitivities to */
  const double *du_ff_dg;  /* (n, 2) gravity, and P's Zdot row (n, 6): for adapting g   */
  const double *p_zdot;
  long capacity;           /* rows of the record buffers */
  double *rec_x, *rec_u, *rec_cmd, *rec_act;   /* (capacity, 6), (capacity, 2) x3 */
  long out_of_range;       /* stages whose time fell outside the table */
  const double *force;     /* (n, 2) external force [F_X, F_Z] on the vehicle, or NULL */
  int body;                /* the vehicle's body id, for xfrc_applied */
} planquad_law;

planquad_law planquad_ctx;

void planquad_control(const mjModel *m, mjData *d) {
  planquad_law *c = &planquad_ctx;
  long j = lround((d->time - c->t0) * c->inv_dt);
  if (j < 0 || j >= c->n) {
    c->out_of_range++;
    j = j < 0 ? 0 : c->n - 1;
  }
  if (c->force) {
    d->xfrc_applied[6 * c->body + 0] = c->force[2 * j];
    d->xfrc_applied[6 * c->body + 2] = c->force[2 * j + 1];
  }
  double x[6], e[8], u[2], cmd[2];
  /* With adaptation, the reference and feedforward for the estimated gravity (first order). */
  double dg = c->adaptive ? d->act[c->adapt_act[1]] : 0.0;
  for (int k = 0; k < 6; k++) {
    int i = c->state_index[k];
    x[k] = i < m->nq ? d->qpos[i] : d->qvel[i - m->nq];
    e[k] = x[k] - c->x_ref[6 * j + k];
    if (c->adaptive) e[k] -= dg * c->dx_ref_dg[6 * j + k];
  }
  int ng = c->n_gain;
  if (ng == 8) {
    e[6] = d->act[c->integral_act[0]];
    e[7] = d->act[c->integral_act[1]];
  }
  for (int r = 0; r < 2; r++) {
    const double *K = c->K + 2 * ng * j + ng * r;
    double fb = 0.0;
    for (int k = 0; k < ng; k++) fb += K[k] * e[k];
    u[r] = c->u_ff[2 * j + r] - fb;
    if (c->adaptive) u[r] += dg * c->du_ff_dg[2 * j + r];
  }
  if (c->adaptive) {
    /* MRAC (docs/controllers.md): F = rho F_law, M = sigma M_law; rates -gamma w s_i with
     * s_i = b_i' P e = R_ii K[i,:] e (K = R^-1 B' P) and, for gravity, -gamma P[3,:] e. */
    const double *K0 = c->K + 2 * ng * j, *K1 = K0 + ng, *P3 = c->p_zdot + 6 * j;
    double s_thrust = 0.0, s_torque = 0.0, s_gravity = 0.0;
    for (int k = 0; k < 6; k++) {
      s_thrust += K0[k] * e[k];
      s_torque += K1[k] * e[k];
      s_gravity += P3[k] * e[k];
    }
    s_thrust *= c->r0;
    s_torque *= c->r1;
    double rho = d->act[c->adapt_act[0]], sigma = d->act[c->adapt_act[2]];
    double rate = -c->gamma[0] * u[0] * s_thrust;
    if ((rho <= c->rho_min && rate < 0) || (rho >= c->rho_max && rate > 0)) rate = 0.0;
    double srate = -c->gamma[2] * u[1] * s_torque;
    if ((sigma <= c->rho_min && srate < 0) || (sigma >= c->rho_max && srate > 0)) srate = 0.0;
    d->ctrl[c->adapt_actuator[0]] = rate;
    d->ctrl[c->adapt_actuator[1]] = -c->gamma[1] * s_gravity;
    d->ctrl[c->adapt_actuator[2]] = srate;
    u[0] = rho * u[0];
    u[1] = sigma * u[1];
  }
  int saturated = 0;
  for (int r = 0; r < 2; r++) {
    cmd[r] = c->mix[2 * r] * u[0] + c->mix[2 * r + 1] * u[1];
    d->ctrl[c->actuator[r]] = cmd[r];
    saturated |= cmd[r] < c->low[r] || cmd[r] > c->high[r];
  }
  if (ng == 8) {
    /* Anti-windup by conditional integration: hold the integrals while a rotor saturates. */
    d->ctrl[c->integral_actuator[0]] = saturated ? 0.0 : e[0];
    d->ctrl[c->integral_actuator[1]] = saturated ? 0.0 : e[2];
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
      c->rec_act[2 * row + r] = c->act_index[r] >= 0 ? d->act[c->act_index[r]] : 0.0;
    }
  }
}


/* The sampled-data law of planquad.sampled.SampledLoop, for S simulations of a
 * mujoco.batch.Batch at grid point k of a block: reads each state row, writes the
 * commands into it, records. It must compute exactly what the Python loop
 * computes, bit for bit: the same operations in the same order (the sums of
 * gain times error term by term, no fused multiply-add: -ffp-contract=off). */
typedef struct {
  long S, nstate;            /* samples; doubles per state row */
  double *state;             /* batch.state (S, nstate) */
  const int *warning;        /* batch.warning (S, nwarn, 2): [count, last info] */
  int nwarn;
  int x_col[6];              /* x[j] = row[x_col[j]] */
  int act_col[2];            /* the rotor filters' act, -1 without lag */
  int integral_col[2];       /* the error integrators' act (n_gain 8) */
  int ctrl_col[2];           /* the rotors' ctrl */
  int integrator_ctrl_col[2];/* the integrators' ctrl: the error they integrate */
  int force_col[2];          /* xfrc_applied of the vehicle, X and Z force */
  int n_gain;                /* 6, or 8 with integral action */
  double mix[4];             /* eq. (6), row-major 2x2 */
  const double *low, *high;  /* (2, S) rotor command range (+-inf: unlimited) */
  const double *x_ref;       /* the block: (n, 6), or (n, 6, S) with ref_per_sample */
  int ref_per_sample;
  const double *u_ff;        /* (n, 2) */
  const double *K;           /* (n, 2, n_gain) */
  const double *force;       /* (n, 2, S), or NULL */
  double *rec_x, *rec_u, *rec_cmd, *rec_act;   /* (n, S, 6), (n, S, 2) x3 */
  unsigned char *warned;     /* (n, S): a warning was raised before step k */
  int adaptive;              /* adapt rho, dg, sigma (see planquad_control) */
  int adapt_col[3];          /* their act */
  int adapt_ctrl_col[3];     /* their ctrl: the adaptation rates */
  double gamma[3], r[2], rho_min, rho_max;
  const double *dx_ref_dg;   /* (n, 6) */
  const double *du_ff_dg;    /* (n, 2) */
  const double *p_zdot;      /* (n, 6) */
  /* Each sample's verdict and metrics, updated in place (the arrays of a
   * planquad.metrics.TrackingStats and SampledLoop.diverged_step): what
   * TrackingStats.update_arrays and SampledLoop._judge compute from the records. */
  const double *true_ref;    /* (n, 6) the reference itself (x_ref may carry noise) */
  double bound;              /* abort.position_error */
  long start;                /* the block's first step */
  const double *gains;       /* (S, 2) rotor gains (thrust = gain * act, or * clamped cmd) */
  int lagged;
  long long *diverged;       /* (S,) the step a sample diverged at, or -1 */
  double *sum_sq, *max_abs, *final;   /* (S, 3) over e_X, e_Z, e_theta */
  double *max_position, *peak;        /* (S,) */
  long long *saturated, *steps;       /* (S,) */
  int record;                /* write rec_* and warned (a logged run); 0: metrics only (a sweep) */
  double *x_diverged;        /* (S, 6) the state at the step a sample diverged, for the reason */
  unsigned char *warned_diverged;     /* (S,) whether a MuJoCo warning made it diverge */
} planquad_batch_law;

void planquad_batch_step(const planquad_batch_law *c, long k) {
  const long S = c->S;
  const int ng = c->n_gain;
  const double *Kk = c->K + k * 2 * ng;
  for (long i = 0; i < S; i++) {
    double *row = c->state + i * c->nstate;
    double x[6], e[8], u[2], cmd[2];
    double ff[2] = {c->u_ff[2 * k], c->u_ff[2 * k + 1]};
    double dg = c->adaptive ? row[c->adapt_col[1]] : 0.0;
    for (int j = 0; j < 6; j++) {
      x[j] = row[c->x_col[j]];
      double ref = c->ref_per_sample ? c->x_ref[(k * 6 + j) * S + i] : c->x_ref[k * 6 + j];
      if (c->adaptive) ref = ref + dg * c->dx_ref_dg[6 * k + j];   /* for g_nom + dg */
      e[j] = x[j] - ref;
    }
    if (c->adaptive)
      for (int r = 0; r < 2; r++) ff[r] = ff[r] + dg * c->du_ff_dg[2 * k + r];
    if (ng == 8) {
      e[6] = row[c->integral_col[0]];
      e[7] = row[c->integral_col[1]];
    }
    for (int r = 0; r < 2; r++) {
      double total = Kk[r * ng] * e[0];
      for (int j = 1; j < ng; j++) total = total + Kk[r * ng + j] * e[j];
      u[r] = ff[r] - total;
    }
    if (c->adaptive) {
      double s[2];
      for (int r = 0; r < 2; r++) {
        double total = Kk[r * ng] * e[0];
        for (int j = 1; j < 6; j++) total = total + Kk[r * ng + j] * e[j];
        s[r] = c->r[r] * total;
      }
      double rho = row[c->adapt_col[0]], sigma = row[c->adapt_col[2]];
      double rate = -c->gamma[0] * u[0] * s[0];
      if ((rho <= c->rho_min && rate < 0) || (rho >= c->rho_max && rate > 0)) rate = 0.0;
      double srate = -c->gamma[2] * u[1] * s[1];
      if ((sigma <= c->rho_min && srate < 0) || (sigma >= c->rho_max && srate > 0)) srate = 0.0;
      double drive = c->p_zdot[6 * k] * e[0];
      for (int j = 1; j < 6; j++) drive = drive + c->p_zdot[6 * k + j] * e[j];
      row[c->adapt_ctrl_col[0]] = rate;
      row[c->adapt_ctrl_col[1]] = -c->gamma[1] * drive;
      row[c->adapt_ctrl_col[2]] = srate;
      u[0] = rho * u[0];
      u[1] = sigma * u[1];
    }
    int saturated = 0;
    for (int r = 0; r < 2; r++) {
      cmd[r] = c->mix[2 * r] * u[0] + c->mix[2 * r + 1] * u[1];
      row[c->ctrl_col[r]] = cmd[r];
      saturated |= cmd[r] < c->low[r * S + i] || cmd[r] > c->high[r * S + i];
    }
    if (ng == 8) {   /* anti-windup by conditional integration, as the continuous law */
      row[c->integrator_ctrl_col[0]] = saturated ? 0.0 : e[0];
      row[c->integrator_ctrl_col[1]] = saturated ? 0.0 : e[2];
    }
    if (c->force) {
      row[c->force_col[0]] = c->force[(k * 2) * S + i];
      row[c->force_col[1]] = c->force[(k * 2 + 1) * S + i];
    }
    unsigned char any = 0;
    for (int w = 0; w < c->nwarn; w++) any |= c->warning[(i * c->nwarn + w) * 2] > 0;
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
    if (c->diverged[i] >= 0) continue;      /* its later steps do not count */
    const double *tref = c->true_ref + 6 * k;
    double ex = x[0] - tref[0], ez = x[2] - tref[2], et = x[4] - tref[4];
    double error = hypot(ex, ez);
    int finite = 1;
    for (int j = 0; j < 6; j++) finite &= isfinite(x[j]) != 0;
    if (!finite || !(error <= c->bound) || any) {
      c->diverged[i] = c->start + k;
      for (int j = 0; j < 6; j++) c->x_diverged[6 * i + j] = x[j];
      c->warned_diverged[i] = any;
      continue;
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
      double low = c->low[r * S + i], high = c->high[r * S + i];
      double applied = c->lagged ? row[c->act_col[r]] : (cmd[r] < low ? low : cmd[r] > high ? high : cmd[r]);
      double thrust = c->gains[2 * i + r] * applied;
      if (thrust > c->peak[i]) c->peak[i] = thrust;
    }
    c->steps[i] += 1;
  }
}
