/* planquad's aerodynamics once in C: the twin of planquad.sim.aero.wrench for one vehicle.
 *
 * The same operations in the same order as the numpy reference (no fused multiply-add:
 * compiled with -ffp-contract=off; sin, cos and pow from the C library, which the reference
 * calls through Python's math module), so the two agree bit for bit
 * (tests/sim/test_aero.py). Compiled in one unit after law.c, which calls it from both
 * engines (planquad_control at every integrator stage, planquad_batch_step at each step's
 * start); its struct and prototype are in law.h. */

/* The rotor speed of a rotor with thrust T (rad/s): sqrt(max(T, 0)/k_T), NaN -> 0; where a motor
 * model simulates it, its state (omega non-NULL). planquad.sim.aero.rotor_speeds. */
static double rotor_speed(double thrust, double k_t, const double *omega, int i) {
  if (omega) return omega[i];
  return sqrt((thrust > 0.0 ? thrust : 0.0) / k_t);
}

void planquad_aero(const planquad_aero_params *p, const double *x, const double *thrust,
                   const double *air, const double *omega_in, double *out, double *record) {
  const double arm = p->k[0], k_t = p->k[1], cdx = p->k[2], cdz = p->k[3], kd = p->k[4],
               kz = p->k[5], kh = p->k[6], kflap = p->k[7], radius = p->k[8], ground = p->k[9],
               low = p->k[10];
  double s = sin(x[4]), c = cos(x[4]);
  double mean_x = p->mean[0];
  if (p->profile) {
    double h = x[2] - p->wind[4];
    h = h >= p->wind[3] ? h : p->wind[3];
    mean_x = mean_x + p->wind[0] * pow(h / p->wind[1], p->wind[2]);
  }
  double w_x = mean_x + air[0], w_z = p->mean[1] + air[1];
  double v_x = x[1] - w_x, v_z = x[3] - w_z;
  double a1 = c * v_x - s * v_z;
  double a3 = s * v_x + c * v_z;
  double rate = x[5] - air[2];
  double speed = sqrt(a1 * a1 + a3 * a3);
  double f1 = -(speed * (cdx * a1));
  double f3 = -(speed * (cdz * a3));
  double moment = 0.0;
  double lift = kh * (a1 * a1);
  double omega[2];
  for (int i = 0; i < 2; i++) {
    double r = i == 0 ? -arm : arm;
    double w = rotor_speed(thrust[i], k_t, omega_in, i);
    omega[i] = w;
    double a3i = a3 - r * rate;
    double h1 = -(w * (kd * a1));
    double h3 = -(w * (kz * a3i));
    double along = h3 + lift;
    if (p->ground_effect) {
      double z = x[2] - r * s - ground;
      z = z >= low ? z : low;
      double q = radius / (4.0 * z);
      along = along + thrust[i] * (1.0 / (1.0 - q * q) - 1.0);
    }
    f1 = f1 + h1;
    f3 = f3 + along;
    moment = moment + (kflap * (w * a1) - r * along);
  }
  out[0] = c * f1 + s * f3;
  out[1] = c * f3 - s * f1;
  out[2] = moment;
  if (record) {
    double values[10] = {w_x, w_z, air[2], a1, a3, out[0], out[1], out[2], omega[0], omega[1]};
    for (int k = 0; k < 10; k++) record[k] = values[k];
  }
}
