/* planquad's extended Kalman filter once in C: the twin of planquad.avionics.estimator's
 * ExtendedKalmanFilter (predict, update, nees) for one sample a call; its API is ekf.h.
 *
 * Every operation is the numpy reference's, in its order, so that the two agree bit for bit
 * (tests/avionics/test_ekf_native.py): products as estimator._matmul writes them (each sum
 * from its first term, a[i][0] b[0][j] + a[i][1] b[1][j] + ...), the terms numpy adds even
 * where they are zero (x + 0.0 turns -0.0 into 0.0; where a term is left out it is one that
 * cannot change the sum: F's entries outside its structure are never read, and the Joseph
 * products sum a zero total again in full, ekf_joseph), divisions where numpy divides, and
 * sin, cos from the C library (numpy's float64 sin and cos under planquad's pinned dispatch
 * are the same bits: planquad/numerics.py). Compiled with -ffp-contract=off (no fused
 * multiply-add), as law.c is. Its helpers are static and named ekf_*, so it compiles alone or
 * in one unit with law.c. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "ekf.h"

#define PLANQUAD_EKF_MAX 11

/* out[i][j] for one row i and columns j (the reference's order: the sum from its first term). */
static void ekf_row(int j, int k, int m, const double *ai, const double *b, int ldb, double *oi) {
  for (; j < m; j++) {
    double total = ai[0] * b[j];
    for (int l = 1; l < k; l++) total = total + ai[l] * b[l * ldb + j];
    oi[j] = total;
  }
}

/* out (n x m, row stride ldo) = a (n x k, lda) b (k x m, ldb), each sum from its first term
 * (estimator._matmul). Two rows by four columns at a time: each of the eight sums is still its
 * own chain in its own order (the same bits), but they overlap in the pipeline instead of each
 * waiting on its previous addition. */
static void ekf_matmul(int n, int k, int m, const double *a, int lda, const double *b, int ldb,
                       double *out, int ldo) {
  int i = 0;
  for (; i + 2 <= n; i += 2) {
    const double *a0 = a + i * lda, *a1 = a0 + lda;
    double *o0 = out + i * ldo, *o1 = o0 + ldo;
    int j = 0;
    for (; j + 4 <= m; j += 4) {
      double s0 = a0[0] * b[j], s1 = a0[0] * b[j + 1], s2 = a0[0] * b[j + 2], s3 = a0[0] * b[j + 3];
      double t0 = a1[0] * b[j], t1 = a1[0] * b[j + 1], t2 = a1[0] * b[j + 2], t3 = a1[0] * b[j + 3];
      for (int l = 1; l < k; l++) {
        const double p = a0[l], q = a1[l], *bl = b + l * ldb + j;
        s0 = s0 + p * bl[0];
        s1 = s1 + p * bl[1];
        s2 = s2 + p * bl[2];
        s3 = s3 + p * bl[3];
        t0 = t0 + q * bl[0];
        t1 = t1 + q * bl[1];
        t2 = t2 + q * bl[2];
        t3 = t3 + q * bl[3];
      }
      o0[j] = s0, o0[j + 1] = s1, o0[j + 2] = s2, o0[j + 3] = s3;
      o1[j] = t0, o1[j + 1] = t1, o1[j + 2] = t2, o1[j + 3] = t3;
    }
    ekf_row(j, k, m, a0, b, ldb, o0);
    ekf_row(j, k, m, a1, b, ldb, o1);
  }
  for (; i < n; i++) ekf_row(0, k, m, a + i * lda, b, ldb, out + i * ldo);
}

/* The columns each row of the predict's A can be non-zero in, as bit masks (estimator.
 * jacobian_structure): Xdot, Zdot, thetadot; dXddot/dtheta, dZddot/dtheta; with the model error
 * its columns rho_F (rows 1, 3), a_X (1), a_Z (3), rho_M (5). The bias's and the model error's
 * rows are zero. Then A^2's (A^3's and A^4's within F's) and F's masks: the boolean powers. */
static void ekf_structure(int n, int a, unsigned *mA, unsigned *mA2, unsigned *mF) {
  for (int i = 0; i < n; i++) mA[i] = 0u;
  mA[0] = 1u << 1;
  mA[1] = 1u << 4;
  mA[2] = 1u << 3;
  mA[3] = 1u << 4;
  mA[4] = 1u << 5;
  if (a >= 0) {
    mA[1] |= (1u << a) | (1u << (a + 1));
    mA[3] |= (1u << a) | (1u << (a + 2));
    mA[5] |= 1u << (a + 3);
  }
  for (int i = 0; i < n; i++) {   /* row i of a product X Y has the columns of Y's rows in X's row i */
    unsigned m2 = 0u;
    for (unsigned m = mA[i]; m; m &= m - 1) m2 |= mA[__builtin_ctz(m)];
    mA2[i] = m2;
  }
  for (int i = 0; i < n; i++) {
    unsigned m3 = 0u, m4 = 0u;
    for (unsigned m = mA2[i]; m; m &= m - 1) {
      m3 |= mA[__builtin_ctz(m)];
      m4 |= mA2[__builtin_ctz(m)];
    }
    mF[i] = (1u << i) | mA[i] | mA2[i] | m3 | m4;
  }
}

/* out (n x m) = a (n x k) b (k x m), row strides k and m, where a's row i is zero outside the
 * columns of mask[i]: out_ij = sum over those l, ascending, from the first term (estimator.
 * _matmul_rows); a row with none is +0. */
static void ekf_matmul_rows(int n, int k, int m, const double *a, const unsigned *mask, const double *b,
                            double *out) {
  for (int i = 0; i < n; i++) {
    double *o = out + i * m;
    unsigned bits = mask[i];
    if (!bits) {
      for (int j = 0; j < m; j++) o[j] = 0.0;
      continue;
    }
    int l = __builtin_ctz(bits);
    double p = a[i * k + l];
    for (int j = 0; j < m; j++) o[j] = p * b[l * m + j];
    for (bits &= bits - 1; bits; bits &= bits - 1) {
      l = __builtin_ctz(bits);
      p = a[i * k + l];
      for (int j = 0; j < m; j++) o[j] = o[j] + p * b[l * m + j];
    }
  }
}

/* out (m x n) = a' for a (n x m). */
static void ekf_transpose(int n, int m, const double *a, double *out) {
  for (int i = 0; i < n; i++)
    for (int j = 0; j < m; j++) out[j * n + i] = a[i * m + j];
}

/* outT (n x n) = (a b')' for b's row j zero outside mask[j] (which is never empty), from aT = a'
 * (n x n): outT_ji = sum over l in mask[j], ascending, of a_il b_jl, from the first term (the
 * products a_il b_jl in this operand order), each row j of outT summed along aT's contiguous
 * rows. Inlined into both its callers (predict's F P F', the Joseph form's M IKH'), as the loop
 * was when written out in each: inlining changes no operation or its order. */
static inline __attribute__((always_inline)) void ekf_matmul_rows_t(int n, const double *aT, const double *b,
                                                                    const unsigned *mask, double *outT) {
  for (int j = 0; j < n; j++) {
    double *o = outT + j * n;
    unsigned bits = mask[j];
    int l = __builtin_ctz(bits);
    double q = b[j * n + l];
    for (int i = 0; i < n; i++) o[i] = aT[l * n + i] * q;
    for (bits &= bits - 1; bits; bits &= bits - 1) {
      l = __builtin_ctz(bits);
      q = b[j * n + l];
      for (int i = 0; i < n; i++) o[i] = o[i] + aT[l * n + i] * q;
    }
  }
}

/* out (n x n) = a b', the same sums as ekf_matmul_rows_t, transposed into out. */
static void ekf_matmul_rows_tt(int n, const double *aT, const double *b, const unsigned *mask, double *out) {
  double Ot[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX];
  ekf_matmul_rows_t(n, aT, b, mask, Ot);
  ekf_transpose(n, n, Ot, out);
}

/* a = L D L' from a's lower triangle (estimator._ldl): L (k x k, its diagonal and upper
 * triangle 0), d (k), good (k) whether d_j > 0. Returns the number of pivots not > 0. */
static int ekf_ldl(int k, const double *a, int lda, double *L, double *d, int *good) {
  double c[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX], t[PLANQUAD_EKF_MAX];
  int dropped = 0;
  for (int i = 0; i < k * k; i++) L[i] = c[i] = 0.0;
  for (int j = 0; j < k; j++) {
    for (int r = j; r < k; r++) {
      double v = a[r * lda + j];
      for (int i = 0; i < j; i++) v = v - L[r * k + i] * c[j * k + i];
      t[r] = v;
    }
    d[j] = t[j];
    good[j] = t[j] > 0.0;
    dropped += !good[j];
    for (int r = j + 1; r < k; r++) {
      c[r * k + j] = good[j] ? t[r] : 0.0;
      L[r * k + j] = good[j] ? t[r] / t[j] : 0.0;
    }
  }
  return dropped;
}

/* y (k x m) = L^-1 b (estimator._forward): column by column, y_r - L_ri y_i for i = 0, 1, .... */
static void ekf_forward(int k, int m, const double *L, const double *b, int ldb, double *y) {
  for (int r = 0; r < k; r++)
    for (int j = 0; j < m; j++) y[r * m + j] = b[r * ldb + j];
  for (int i = 0; i < k - 1; i++)
    for (int r = i + 1; r < k; r++)
      for (int j = 0; j < m; j++) y[r * m + j] = y[r * m + j] - L[r * k + i] * y[i * m + j];
}

int planquad_ekf_solve(int k, const double *a, int lda, int m, const double *b, int ldb, double *out) {
  double L[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX], d[PLANQUAD_EKF_MAX];
  int good[PLANQUAD_EKF_MAX];
  if (k < 1 || k > PLANQUAD_EKF_MAX || m < 0) return -1;   /* its work arrays hold k <= 11 */
  int dropped = ekf_ldl(k, a, lda, L, d, good);
  ekf_forward(k, m, L, b, ldb, out);
  for (int r = 0; r < k; r++)
    for (int j = 0; j < m; j++) out[r * m + j] = good[r] ? out[r * m + j] / d[r] : 0.0;
  for (int i = k - 1; i > 0; i--)     /* back substitution with L', the last row first */
    for (int r = 0; r < i; r++)
      for (int j = 0; j < m; j++) out[r * m + j] = out[r * m + j] - L[i * k + r] * out[i * m + j];
  return dropped;
}

double planquad_ekf_nees(int n, const double *x, const double *P, const double *x_true) {
  double e[6], y[6], L[36], d[6];
  int good[6];
  for (int j = 0; j < 6; j++) e[j] = x_true[j] - x[j];
  ekf_ldl(6, P, n, L, d, good);
  ekf_forward(6, 1, L, e, 1, y);
  double total = 0.0;
  for (int j = 0; j < 6; j++) {
    double term = y[j] * (good[j] ? y[j] / d[j] : 0.0);
    total = j == 0 ? term : total + term;
  }
  return total;
}

/* f(state) of the prediction (estimator.predict's f: state_derivative plus the push): u the
 * input with the model error's scales applied, push (a_X, a_Z) or NULL; sn, cs the sine and
 * cosine of s[4] (the caller's: k1's are the Jacobian's too, one call for both, the same bits). */
static inline void ekf_derivative(const planquad_ekf *f, const double *s, double sn, double cs,
                                  const double *u, double angular, const double *push, double *out) {
  out[0] = s[1];
  out[1] = sn * u[0] / f->mass;
  out[2] = s[3];
  out[3] = cs * u[0] / f->mass - f->gravity;
  out[4] = s[5];
  out[5] = angular;   /* u[1] / f->inertia: the same quotient in every stage */
  if (push) {
    out[0] = out[0] + 0.0;
    out[1] = out[1] + push[0];
    out[2] = out[2] + 0.0;
    out[3] = out[3] + push[1];
    out[4] = out[4] + 0.0;
    out[5] = out[5] + 0.0;
  }
}

/* F's entries in row i's columns mF[i] (the only ones F P F' reads: outside them F is never
 * formed): (i == j) + Ah + A2/2 + A3/6 + A4/24, with A3 = A2 Ah and A4 = A2 A2 summed at these
 * columns only, over A2's row mask mA2[i] ascending from the first term, as ekf_matmul_rows sums
 * them for every column (a row of A2 with no column gives +0). */
static void ekf_taylor(int n, const double *Ah, const double *A2, const unsigned *mA2, const unsigned *mF,
                       double *F) {
  for (int i = 0; i < n; i++) {
    const unsigned m2 = mA2[i];
    const double *a2i = A2 + i * n;
    for (unsigned cols = mF[i]; cols; cols &= cols - 1) {
      const int j = __builtin_ctz(cols), at = i * n + j;
      double a3 = 0.0, a4 = 0.0;
      if (m2) {
        unsigned bits = m2;
        int l = __builtin_ctz(bits);
        a3 = a2i[l] * Ah[l * n + j];
        a4 = a2i[l] * A2[l * n + j];
        for (bits &= bits - 1; bits; bits &= bits - 1) {
          l = __builtin_ctz(bits);
          a3 = a3 + a2i[l] * Ah[l * n + j];
          a4 = a4 + a2i[l] * A2[l * n + j];
        }
      }
      F[at] = (i == j ? 1.0 : 0.0) + Ah[at] + A2[at] / 2.0 + a3 / 6.0 + a4 / 24.0;
    }
  }
}

void planquad_ekf_predict(const planquad_ekf *f, const double *given, double *x, double *P) {
  const int n = f->n, a = f->accel;
  const double h = f->h;
  double u[2] = {given[0], given[1]}, push[2];
  if (a >= 0) {
    u[0] = x[a] * given[0];
    u[1] = x[a + 3] * given[1];
    push[0] = x[a + 1];
    push[1] = x[a + 2];
  }
  const double *p = a >= 0 ? push : 0;
  double k1[6], k2[6], k3[6], k4[6], s[6];
  const double half = 0.5 * h, angular = u[1] / f->inertia;
  const double sn = sin(x[4]), cs = cos(x[4]);
  ekf_derivative(f, x, sn, cs, u, angular, p, k1);
  for (int j = 0; j < 6; j++) s[j] = x[j] + half * k1[j];
  ekf_derivative(f, s, sin(s[4]), cos(s[4]), u, angular, p, k2);
  for (int j = 0; j < 6; j++) s[j] = x[j] + half * k2[j];
  ekf_derivative(f, s, sin(s[4]), cos(s[4]), u, angular, p, k3);
  for (int j = 0; j < 6; j++) s[j] = x[j] + h * k3[j];
  ekf_derivative(f, s, sin(s[4]), cos(s[4]), u, angular, p, k4);
  /* The Jacobian at the estimate before the step (planquad.vehicle.dynamics.jacobians). */
  double A[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX];
  for (int i = 0; i < n * n; i++) A[i] = 0.0;
  const double force = u[0] / f->mass;
  A[0 * n + 1] = A[2 * n + 3] = A[4 * n + 5] = 1.0;
  A[1 * n + 4] = cs * force;
  A[3 * n + 4] = -sn * force;
  if (a >= 0) {   /* df/drho_F = B[:, 0] F, df/da = e_Xdot, e_Zdot, df/drho_M = B[:, 1] M */
    double B[12] = {0.0};
    B[1 * 2 + 0] = sn / f->mass;
    B[3 * 2 + 0] = cs / f->mass;
    B[5 * 2 + 1] = 1.0 / f->inertia;
    for (int r = 0; r < 6; r++) {
      A[r * n + a] = B[r * 2] * given[0];
      A[r * n + a + 3] = B[r * 2 + 1] * given[1];
    }
    A[1 * n + a + 1] = A[3 * n + a + 2] = 1.0;
  }
  double Ah[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX], A2[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX],
      F[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX], FP[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX],
      T[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX];
  unsigned mA[PLANQUAD_EKF_MAX], mA2[PLANQUAD_EKF_MAX], mF[PLANQUAD_EKF_MAX];
  /* The products over A's structural non-zeros only (planquad 0.7.0; the full products of 0.6.0
   * and earlier are numpy's only: their filters, numpy_solve, have no C twin). */
  ekf_structure(n, a, mA, mA2, mF);
  for (int i = 0; i < n * n; i++) Ah[i] = A[i] * h;
  ekf_matmul_rows(n, n, n, Ah, mA, Ah, A2);
  ekf_taylor(n, Ah, A2, mA2, mF, F);
  const double step = h / 6.0;
  for (int j = 0; j < 6; j++) x[j] = x[j] + step * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
  /* P <- (F P) F' + Q_d: F P by F's rows, then (F P) F' by F's rows as well (mF[j] holds j) */
  ekf_matmul_rows(n, n, n, F, mF, P, FP);
  ekf_transpose(n, n, FP, T);
  ekf_matmul_rows_tt(n, T, F, mF, FP);
  for (int i = 0; i < n * n; i++) P[i] = FP[i] + f->Qd[i];
}

/* Whether every one of a's k entries is finite: (its exponent bits + 1 in the exponent's last
 * place) reaches the sign bit only for an exponent of all ones (inf, NaN); integer operations,
 * so that the loop vectorises. */
static int ekf_finite(int k, const double *a) {
  uint64_t reach = 0u;
  for (int i = 0; i < k; i++) {
    uint64_t u;
    memcpy(&u, a + i, sizeof u);
    reach |= (u & 0x7ff0000000000000ull) + 0x0010000000000000ull;
  }
  return !(reach >> 63);
}

/* One entry of a b' as ekf_matmul sums a b' (over every l from the first term): a's row ai,
 * b's row bj, k long. */
static double ekf_dot(int k, const double *ai, const double *bj) {
  double total = ai[0] * bj[0];
  for (int l = 1; l < k; l++) total = total + ai[l] * bj[l];
  return total;
}

/* The Joseph form's P <- (I - K H) P (I - K H)' + K R K' from IKH = I - K H (n x n) and
 * KRK = K R K' (n x n): M = IKH P, then J = M IKH', each entry the full sum ekf_matmul forms
 * (over every l from the first term, as estimator._matmul sums it), then P = J + KRK.
 * Where K is finite, row i of I - K H is +0 outside column i and H's columns (0.0 - K_ir 0.0);
 * where P is finite too, the left-out terms (+0) P_lj are +-0, and adding a zero leaves a sum
 * as it is unless the sum is a zero itself (x + +-0 = x for x != 0; a sum of zeros is -0 only
 * if every term is -0): so M is summed over row i's columns only and an entry that comes out
 * 0 is summed again over every l; J the same where M is finite. Non-finite K, P or M (whose
 * 0 inf = NaN would enter the full sums): the full products. */
static void ekf_joseph(int n, int c, const double *H, const double *K, const double *IKH, const double *KRK,
                       double *P) {
  double M[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX], T[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX],
      Jt[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX];
  unsigned columns = 0u, mask[PLANQUAD_EKF_MAX];
  for (int r = 0; r < c; r++)
    for (int j = 0; j < n; j++)
      if (H[r * n + j] != 0.0) columns |= 1u << j;
  for (int i = 0; i < n; i++) mask[i] = columns | (1u << i);
  const int sparse = ekf_finite(n * c, K);
  if (sparse && ekf_finite(n * n, P)) {
    ekf_matmul_rows(n, n, n, IKH, mask, P, M);
    for (int i = 0; i < n; i++)
      for (int j = 0; j < n; j++)
        if (M[i * n + j] == 0.0) {
          double total = IKH[i * n] * P[j];
          for (int l = 1; l < n; l++) total = total + IKH[i * n + l] * P[l * n + j];
          M[i * n + j] = total;
        }
  } else {
    ekf_matmul(n, n, n, IKH, n, P, n, M, n);
  }
  if (sparse && ekf_finite(n * n, M)) {
    ekf_transpose(n, n, M, T);
    ekf_matmul_rows_t(n, T, IKH, mask, Jt);   /* J' = IKH M': M_il IKH_jl over row j's mask, along M' */
    for (int i = 0; i < n; i++)
      for (int j = 0; j < n; j++) {
        double v = Jt[j * n + i];
        if (v == 0.0) v = ekf_dot(n, M + i * n, IKH + j * n);
        P[i * n + j] = v + KRK[i * n + j];
      }
  } else {
    double IKHt[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX];
    ekf_transpose(n, n, IKH, IKHt);
    ekf_matmul(n, n, n, M, n, IKHt, n, T, n);
    for (int i = 0; i < n * n; i++) P[i] = T[i] + KRK[i];
  }
}

int planquad_ekf_update(const planquad_ekf *f, int c, const int *rows, int bias_row, const double *z,
                        const double *r, double *x, double *P) {
  const int n = f->n;
  double H[2 * PLANQUAD_EKF_MAX], Ph[PLANQUAD_EKF_MAX * 2], S[4] = {0.0}, innovation[2];
  for (int i = 0; i < c * n; i++) H[i] = 0.0;
  for (int i = 0; i < c; i++) H[i * n + rows[i]] = 1.0;
  if (bias_row >= 0) {   /* the gyro reads thetadot + b: c == 1, rows[0] == 5 */
    const int q = rows[0], b = bias_row;
    H[b] = 1.0;
    for (int k = 0; k < n; k++) Ph[k] = P[k * n + q] + P[k * n + b];        /* P H' (n x 1) */
    S[0] = Ph[q] + Ph[b] + r[0];
    innovation[0] = z[0] - (x[q] + x[b]);
  } else {
    for (int k = 0; k < n; k++)
      for (int i = 0; i < c; i++) Ph[k * c + i] = P[k * n + rows[i]];     /* P H' (n x c) */
    for (int i = 0; i < c; i++) {
      for (int j = 0; j < c; j++) S[i * c + j] = Ph[rows[i] * c + j] + r[i] * (i == j ? 1.0 : 0.0);
      innovation[i] = z[i] - x[rows[i]];
    }
  }
  /* K' = S^-1 (P H')' (c x n), then K (n x c) */
  double Pht[2 * PLANQUAD_EKF_MAX] = {0.0}, Kt[2 * PLANQUAD_EKF_MAX], K[PLANQUAD_EKF_MAX * 2];
  ekf_transpose(n, c, Ph, Pht);
  int dropped = planquad_ekf_solve(c, S, c, n, Pht, n, Kt);
  ekf_transpose(c, n, Kt, K);
  double dx[PLANQUAD_EKF_MAX];
  ekf_matmul(n, c, 1, K, c, innovation, 1, dx, 1);
  for (int k = 0; k < n; k++) x[k] = x[k] + dx[k];
  /* P = (I - K H) P (I - K H)' + K R K' */
  double KH[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX], IKH[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX], R[4] = {0.0},
      KR[PLANQUAD_EKF_MAX * 2], KRK[PLANQUAD_EKF_MAX * PLANQUAD_EKF_MAX];
  ekf_matmul(n, c, n, K, c, H, n, KH, n);
  for (int i = 0; i < n; i++)
    for (int j = 0; j < n; j++) IKH[i * n + j] = (i == j ? 1.0 : 0.0) - KH[i * n + j];
  for (int i = 0; i < c; i++)
    for (int j = 0; j < c; j++) R[i * c + j] = r[i] * (i == j ? 1.0 : 0.0);
  ekf_matmul(n, c, c, K, c, R, c, KR, c);
  ekf_matmul(n, c, n, KR, c, Kt, n, KRK, n);
  ekf_joseph(n, c, H, K, IKH, KRK, P);
  return dropped;
}

void planquad_ekf_predict_batch(const planquad_ekf *f, long S, const double *u, double *x, double *P) {
  for (long i = 0; i < S; i++) {
    const int n = f[i].n;
    planquad_ekf_predict(f + i, u + 2 * i, x + n * i, P + n * n * i);
  }
}

void planquad_ekf_update_batch(const planquad_ekf *f, long S, int c, const int *rows, int bias_row,
                               const double *z, const double *r, double *x, double *P) {
  for (long i = 0; i < S; i++) {
    const int n = f[i].n;
    planquad_ekf_update(f + i, c, rows, bias_row, z + c * i, r + c * i, x + n * i, P + n * n * i);
  }
}

void planquad_ekf_nees_batch(const planquad_ekf *f, long S, const double *x, const double *P,
                             const double *x_true, double *nees) {
  for (long i = 0; i < S; i++) {
    const int n = f[i].n;
    nees[i] = planquad_ekf_nees(n, x + n * i, P + n * n * i, x_true + 6 * i);
  }
}
