/* planquad's extended Kalman filter in C: the twin of planquad.avionics.estimator's
 * ExtendedKalmanFilter for one sample a call (ekf.c).
 *
 * The same operations in the same order as the numpy reference, bit for bit (compiled as
 * law.c is, with -ffp-contract=off: no fused multiply-add; sin and cos from the C library,
 * as numpy's float64 loops call them on the CPUs planquad supports):
 * tests/avionics/test_ekf_native.py. cffi reads this file as a cdef: plain C declarations
 * only (no #include, no macros, no MuJoCo types). ekf.c compiles on its own or in one unit
 * with law.c (its helpers are static and named ekf_*).
 *
 * State (n <= 11, PLANQUAD_EKF_MAX in ekf.c): x = [X, Xdot, Z, Zdot, theta, thetadot] (6),
 * then the gyro's bias b (where a rate channel's bias is estimated), then the model error
 * rho_F, a_X, a_Z, rho_M (model_error): n = 6, 7, 10 or 11. P is (n, n) row-major; x (n).
 * x and P are updated in place; nothing is allocated; no state is kept between calls.
 */

/* One sample's filter constants (ExtendedKalmanFilter's nominal, h, indices and Q_d). */
typedef struct {
  int n;                    /* 6, 7, 10 or 11 */
  int bias;                 /* the gyro bias's index (6), or -1: none */
  int accel;                /* rho_F's index (6 or 7; a_X, a_Z, rho_M at +1, +2, +3), or -1 */
  double h;                 /* the filter's step (s): the physics step */
  double mass, gravity, inertia;   /* the nominal model (m, g, J_y) */
  double Qd[121];           /* the process noise over one step, (n, n) row-major in its first n*n */
} planquad_ekf;

/* Predict over one step with u (2) = [F, M] held (planquad.avionics.estimator's predict for one
 * sample): the mean by one RK4 step of eq. (5) (with the model error's scales and acceleration),
 * P <- F P F' + Q_d with F = exp(A h) to fourth order, every product over A's structural
 * non-zeros only (estimator.predict_rows), F itself only at its structural entries (the only
 * ones F P F' reads). x (n), P (n x n) in place. */
void planquad_ekf_predict(const planquad_ekf *f, const double *u, double *x, double *P);

/* The Joseph-form update with one channel's measurement (update for one sample): c (1 or 2)
 * rows measured, rows (c) their state indices (position: 0, 2; attitude: 4; rate: 5);
 * bias_row: the gyro bias's index where this channel reads thetadot + b (a rate channel with
 * the bias estimated; c must be 1), else -1; z (c) the measurement; r (c) R's diagonal (the
 * channel's variances sigma^2). x (n), P (n x n) in place. Returns the number of the innovation
 * covariance's pivots given no weight (planquad_ekf_solve): 0 normally. */
int planquad_ekf_update(const planquad_ekf *f, int c, const int *rows, int bias_row, const double *z,
                        const double *r, double *x, double *P);

/* (x_true - x)' P6^-1 (x_true - x) over the vehicle's six states, P6 P's leading 6 x 6 block:
 * x (n) the estimate, P (n x n), x_true (6). A pivot that is not > 0 adds nothing
 * (planquad_ekf_solve's rule). */
double planquad_ekf_nees(int n, const double *x, const double *P, const double *x_true);

/* a^-1 b by the fixed-order LDL' factorisation planquad.avionics.estimator._solve writes out:
 * a (k x k, k <= 11) read from its lower triangle, row stride lda; b (k x m) row-major, row
 * stride ldb; out (k x m), row stride m. A pivot d_j that is not > 0 (zero, negative or NaN:
 * an exactly known component, or rounding's) gives its component no weight (its column of L
 * and its 1/d_j are taken as 0), as a pseudo-inverse does for an exactly known component.
 * Returns the number of such pivots; -1 (nothing written) for k outside 1 .. 11 or m < 0. */
int planquad_ekf_solve(int k, const double *a, int lda, int m, const double *b, int ldb, double *out);

/* The same over S samples, sample i with filter f[i] (its own Q_d) and its rows of the arrays:
 * u (S, 2), x (S, n), P (S, n, n), z (S, c), r (S, c), x_true (S, 6), nees (S,). For the
 * benchmark and the tests; the flight computer's native loop calls the one-sample functions. */
void planquad_ekf_predict_batch(const planquad_ekf *f, long S, const double *u, double *x, double *P);
void planquad_ekf_update_batch(const planquad_ekf *f, long S, int c, const int *rows, int bias_row,
                               const double *z, const double *r, double *x, double *P);
void planquad_ekf_nees_batch(const planquad_ekf *f, long S, const double *x, const double *P,
                             const double *x_true, double *nees);
