/* A user's compiled controller in both engines: the twins of planquad_control and
 * planquad_batch_step for a function of law.h's planquad_user_fn (a numba cfunc, or any C
 * function of that signature), and of what planquad.controllers.python_law.PythonLaw does
 * around a Python controller: the state it sees (x + noise), u from the thrusts by eq. (1),
 * the records, and a non-finite answer turned into a failure instead of a command.
 *
 * Compiled in one unit after law.c (planquad/sim/native/__init__.py): it shares law.c's
 * verdict and metrics (judge, warned_before) rather than holding a copy of them. */

#define PLANQUAD_USER_MAX 64

/* The controller's answer for one vehicle into out (2 + m + k); 1 if it returned and every entry
 * is finite, else 0 with the exception or the first non-finite entry noted in u->failed*
 * (`where`: grid point or sample). */
static int ask(planquad_user *u, long where, double t, const double *x, const double *z,
               const double *flat, const double *x_ref, const double *u_ff, double *out) {
  int width = 2 + u->m + u->k;
  for (int i = 0; i < width; i++) out[i] = 0.0;    /* an entry it does not write is 0, as in Python */
  if (u->fn(t, x, z, flat, x_ref, u_ff, u->c, out, out + 2, out + 2 + u->m)) {
    /* It raised (numba's entry catches the exception and returns 1): a failure, not a command
     * of whatever it had written. */
    if (u->failed < 0) {
      u->failed = where;
      u->failed_field = 3;
      u->failed_index = 0;
      u->failed_value = 0.0;
    }
    return 0;
  }
  int sizes[3] = {2, u->m, u->k}, at = 0;
  for (int field = 0; field < 3; field++)
    for (int i = 0; i < sizes[field]; i++, at++)
      if (!isfinite(out[at])) {
        if (u->failed < 0) {
          u->failed = where;
          u->failed_field = field;
          u->failed_index = i;
          u->failed_value = out[at];
        }
        return 0;
      }
  return 1;
}

planquad_user_stage planquad_user_ctx;

void planquad_user_control(const void *model, void *data) {
  const mjModel *m = (const mjModel *)model;
  mjData *d = (mjData *)data;
  planquad_user_stage *c = &planquad_user_ctx;
  planquad_user *user = &c->user;
  long j = lround((d->time - c->t0) * c->inv_dt);
  if (j < 0 || j >= c->n) {
    c->out_of_range++;
    j = j < 0 ? 0 : c->n - 1;
  }
  if (c->force) {
    /* A step's last stage (an even point right after the odd mid-step ones) lands on the
     * point the next step starts on: it takes the force the step had (a held white force's
     * draw of this step, not the next one's). */
    const double *f = c->force_end && !(j & 1) && c->previous == j - 1 ? c->force_end : c->force;
    d->xfrc_applied[6 * c->body + 0] = f[2 * j];
    d->xfrc_applied[6 * c->body + 2] = f[2 * j + 1];
  }
  c->previous = j;
  double x[6], seen[6], z[PLANQUAD_USER_MAX], out[2 + 2 * PLANQUAD_USER_MAX], u[2];
  for (int k = 0; k < 6; k++) {
    int i = c->state_index[k];
    x[k] = i < m->nq ? d->qpos[i] : d->qvel[i - m->nq];
    seen[k] = c->noise ? x[k] + c->noise[6 * j + k] : x[k];
  }
  for (int k = 0; k < user->m; k++) z[k] = d->act[c->state_act[k]];
  /* After a failure MjData is only stepped to the end of the call: hold everything at zero
   * (the engine keeps the steps before it and raises). */
  if (user->failed >= 0 ||
      !ask(user, j, c->t[j], seen, z, c->flat + 10 * j, c->x_ref + 6 * j, c->u_ff + 2 * j, out)) {
    for (int r = 0; r < 2; r++) d->ctrl[c->actuator[r]] = 0.0;
    for (int k = 0; k < user->m; k++) d->ctrl[c->state_actuator[k]] = 0.0;
    return;
  }
  u[0] = out[0] + out[1];               /* planquad.vehicle.mixer.input_from_thrust */
  u[1] = (out[0] - out[1]) * user->arm;
  for (int r = 0; r < 2; r++) d->ctrl[c->actuator[r]] = out[r];
  for (int k = 0; k < user->m; k++) d->ctrl[c->state_actuator[k]] = out[2 + k];
  long row = j >> 1;                    /* even grid points are step starts (planquad_control) */
  if (!(j & 1) && row < c->capacity) {
    for (int k = 0; k < 6; k++) c->rec_x[6 * row + k] = x[k];
    for (int r = 0; r < 2; r++) {
      c->rec_u[2 * row + r] = u[r];
      c->rec_cmd[2 * row + r] = out[r];
      c->rec_act[2 * row + r] = c->act_index[r] >= 0 ? d->act[c->act_index[r]] : 0.0;
    }
    for (int s = 0; s < user->k; s++) c->rec_signals[user->k * row + s] = out[2 + user->m + s];
    for (int s = 0; s < user->m; s++) c->rec_states[user->m * row + s] = z[s];
  }
}

int planquad_user_batch_step(planquad_user_batch *c, long k) {
  const planquad_batch_law *b = &c->base;
  planquad_user *user = &c->user;
  const long S = b->S;
  const int width = 2 + user->m + user->k;
  /* Every sample's answer first: a failure leaves the step untouched, as the Python engine's
   * exception does. */
  for (long i = 0; i < S; i++) {
    const double *row = b->state + i * b->nstate;
    double seen[6], z[PLANQUAD_USER_MAX];
    for (int j = 0; j < 6; j++) {
      seen[j] = row[b->x_col[j]];
      if (c->noise) seen[j] = seen[j] + c->noise[(k * 6 + j) * S + i];
    }
    for (int j = 0; j < user->m; j++) z[j] = row[c->state_col[j]];
    if (!ask(user, i, c->t[k], seen, z, c->flat + 10 * k, c->x_ref + 6 * k, c->u_ff + 2 * k,
             c->out + width * i))
      return 0;
  }
  for (long i = 0; i < S; i++) {
    double *row = b->state + i * b->nstate;
    const double *out = c->out + width * i;
    double x[6], u[2];
    double low[2] = {b->low[i], b->low[S + i]}, high[2] = {b->high[i], b->high[S + i]};
    for (int j = 0; j < 6; j++) x[j] = row[b->x_col[j]];
    u[0] = out[0] + out[1];
    u[1] = (out[0] - out[1]) * user->arm;
    int saturated = 0;
    for (int r = 0; r < 2; r++) saturated |= out[r] < low[r] || out[r] > high[r];
    for (int j = 0; j < user->m; j++) row[c->state_ctrl_col[j]] = out[2 + j];
    unsigned char any = apply(b, k, i, row, x, u, out, out);
    if (b->record) {      /* its own records beside the vehicle's */
      long at = k * S + i;
      for (int s = 0; s < user->k; s++) c->rec_signals[user->k * at + s] = out[2 + user->m + s];
      for (int s = 0; s < user->m; s++) c->rec_states[user->m * at + s] = row[c->state_col[s]];
    }
    judge(b, k, i, x, out, low, high, saturated, row, any);
  }
  return 1;
}
