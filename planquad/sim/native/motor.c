/* planquad's motors once in C: the twin of planquad.vehicle.motor.motor_step for one sample.
 *
 * Included by law.c (after law.h), so both engines get it inlined. The same operations in the
 * same order as the numpy reference: sqrt (IEEE, exactly rounded) is the only libm call, fmin
 * and fmax are np.fmin and np.fmax (a NaN operand gives the other one), no fused multiply-add
 * (-ffp-contract=off). */

/* cmd (2) the law's rotor thrust commands, omega (2) the rotor speeds, charge the charge drawn
 * -> omega_cmd (2), omega_dot (2), thrust (2) k_T omega^2, row (MOTOR_COLUMNS: omega, omega_cmd,
 * torque, yaw torque, then with a battery voltage, charge, current). Returns the row's length. */
static inline int motor(const planquad_motor *p, const double *cmd, const double *omega, double charge,
                        double *omega_cmd, double *omega_dot, double *thrust, double *row) {
  double scale = 1.0, torque[2];
  if (p->battery) scale = fmax(1.0 - p->drop * (charge * p->inv_capacity), 0.0);
  for (int r = 0; r < 2; r++) {
    double wc = fmin(fmax(sqrt(fmax(cmd[r], 0.0) / p->k_T), p->omega_min), p->omega_max);
    double target = p->battery ? wc * scale : wc;
    omega_cmd[r] = wc;
    omega_dot[r] = fmin(fmax((target - omega[r]) * p->rate, -p->accel_max), p->accel_max);
    double square = omega[r] * omega[r];
    thrust[r] = p->k_T * square;
    torque[r] = p->k_Q * square;
  }
  row[0] = omega[0];
  row[1] = omega[1];
  row[2] = omega_cmd[0];
  row[3] = omega_cmd[1];
  row[4] = torque[0];
  row[5] = torque[1];
  row[6] = torque[0] - torque[1];
  if (!p->battery) return 7;
  double power = torque[0] * omega[0] + torque[1] * omega[1];
  row[7] = p->voltage * scale;
  row[8] = charge;
  row[9] = scale > 0.0 ? power * p->inv_power / scale : 0.0;
  return 10;
}

int planquad_motor_step(const planquad_motor *p, const double *cmd, const double *omega, double charge,
                        double *omega_cmd, double *omega_dot, double *thrust, double *row) {
  return motor(p, cmd, omega, charge, omega_cmd, omega_dot, thrust, row);
}
