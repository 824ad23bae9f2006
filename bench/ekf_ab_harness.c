/* Two ekf.c versions in one process (bench/bench_ekf_ab.sh builds it): old_* (a git revision's, its
 * entry points renamed) and planquad_ekf_* (this tree's). Random filters at n = 6, 7, 10, 11 with
 * special values (-0, 1e300, subnormals, inf, NaN of several payloads) must give equal bits, or NaN
 * on both sides (which NaN comes out where two NaNs meet is the compiler's operand order); then the
 * predict, the updates and a flight's predict + updates per step timed by per-thread CPU time,
 * best of 9, old and new in turn. Asserts nothing but the bits (exit 1 if any differ). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdint.h>
#include <math.h>
#include <time.h>
#include "ekf.h"
void old_predict(const planquad_ekf *f, const double *u, double *x, double *P);
int old_update(const planquad_ekf *f, int c, const int *rows, int bias_row, const double *z, const double *r, double *x, double *P);
static uint64_t s = 88172645463325252ull;
static double rnd(void) { s ^= s << 13; s ^= s >> 7; s ^= s << 17; return (double)(s >> 11) / 9007199254740992.0; }
static double weird(void) {
  double r = rnd();
  if (r < 0.05) return -0.0; if (r < 0.08) return 0.0; if (r < 0.10) return 1e300 * (rnd() - 0.5);
  if (r < 0.105) return NAN; if (r < 0.11) { uint64_t b = 0x7ff0000000000001ull | (s & 0x800fffffffffffffull); double v; memcpy(&v, &b, 8); return v; } if (r < 0.12) return INFINITY; if (r < 0.13) return -INFINITY; if (r < 0.14) return 1e-310;
  return 4 * (rnd() - 0.5);
}
static double now(void) { struct timespec t; clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
static void make(planquad_ekf *f, int cfg, int edge) {
  static const int ns[4] = {6, 7, 10, 11};
  int n = ns[cfg];
  f->n = n; f->bias = (cfg == 1 || cfg == 3) ? 6 : -1; f->accel = cfg == 2 ? 6 : cfg == 3 ? 7 : -1;
  f->h = edge && rnd() < 0.2 ? weird() : 1e-3 * (0.1 + 5 * rnd());
  f->mass = edge && rnd() < 0.2 ? weird() : 0.03 + 3 * rnd();
  f->gravity = 9.81; f->inertia = edge && rnd() < 0.2 ? weird() : 1e-4 + 2 * rnd();
  for (int i = 0; i < 121; i++) f->Qd[i] = i < n * n ? (edge ? weird() : 1e-6 * rnd()) : 0.0;
}
/* equal bits, or both NaN (which NaN a NaN meeting another NaN gives is the compiler's choice of operand order) */
static int differ(const double *a, const double *b, int k) {
  for (int i = 0; i < k; i++) if (memcmp(a + i, b + i, 8) && !(isnan(a[i]) && isnan(b[i]))) return 1;
  return 0;
}
static long nan_payload = 0;
int main(int argc, char **argv) {
  int trials = argc > 1 ? atoi(argv[1]) : 200000, bad = 0;
  for (int t = 0; t < trials; t++) {
    planquad_ekf f; int cfg = t % 4, edge = (t / 4) % 2;
    make(&f, cfg, edge);
    int n = f.n; double x[11], P[121], x2[11], P2[121], u[2];
    for (int i = 0; i < n; i++) x[i] = edge ? weird() : rnd() - 0.5;
    for (int i = 0; i < n * n; i++) P[i] = edge ? weird() : rnd();
    u[0] = edge ? weird() : 20 * rnd(); u[1] = edge ? weird() : rnd() - 0.5;
    memcpy(x2, x, sizeof x); memcpy(P2, P, sizeof P);
    old_predict(&f, u, x, P); planquad_ekf_predict(&f, u, x2, P2);
    if (memcmp(x, x2, n * 8) || memcmp(P, P2, n * n * 8)) nan_payload++;
    if (differ(x, x2, n) || differ(P, P2, n * n)) { if (bad++ < 3) { printf("predict differs: trial %d cfg %d edge %d\n", t, cfg, edge); for (int q = 0; q < n*n; q++) if (memcmp(P+q, P2+q, 8)) printf("  P[%d][%d] old %a new %a %016lx %016lx\n", q/n, q%n, P[q], P2[q], *(uint64_t*)(P+q), *(uint64_t*)(P2+q)); for (int q = 0; q < n; q++) if (memcmp(x+q, x2+q, 8)) printf("  x[%d] old %a new %a\n", q, x[q], x2[q]); } }
    /* updates */
    static const int rows_pos[2] = {0, 2}, rows_att[1] = {4}, rows_rate[1] = {5};
    double z[2] = {edge ? weird() : rnd(), rnd()}, r[2] = {edge ? weird() : 1e-4 * rnd(), 1e-4 * rnd()};
    int ch = t % 3; const int *rows = ch == 0 ? rows_pos : ch == 1 ? rows_att : rows_rate;
    int c = ch == 0 ? 2 : 1, br = (ch == 2 && f.bias >= 0) ? f.bias : -1;
    int d1 = old_update(&f, c, rows, br, z, r, x, P), d2 = planquad_ekf_update(&f, c, rows, br, z, r, x2, P2);
    if (d1 != d2 || differ(x, x2, n) || differ(P, P2, n * n)) { if (bad++ < 5) printf("update differs: trial %d cfg %d edge %d ch %d\n", t, cfg, edge, ch); }
  }
  printf("%d trials, %d differ (beyond NaN payloads; %ld predicts differ in a NaN's payload only)\n", trials, bad, nan_payload);
  if (bad) return 1;
  /* timing: per config, interleaved; a flight's pattern: predict each step, attitude and rate
   * every 2nd, position every 10th (Case B's 1 kHz, sensors at 500 and 100 Hz) */
  for (int cfg = 0; cfg < 4; cfg++) {
    planquad_ekf f; make(&f, cfg, 0); int n = f.n;
    double x[11], P[121], u[2] = {5.0, 0.01}, best[4] = {1e9, 1e9, 1e9, 1e9};
    static const int rows_pos[2] = {0, 2}, rows_att[1] = {4}, rows_rate[1] = {5};
    for (int rep = 0; rep < 9; rep++) for (int w = 0; w < 4; w++) {
      s = 12345;
      for (int i = 0; i < n; i++) x[i] = 0.1 * (rnd() - 0.5);
      for (int i = 0; i < n; i++) for (int j = 0; j < n; j++) P[i * n + j] = (i == j) ? 1e-2 : 1e-4;
      const int N = 20000; double r[2] = {1e-4, 1e-4};
      double t0 = now();
      for (int k = 0; k < N; k++) {
        double z[2] = {0.01 * rnd(), 0.01 * rnd()};
        if (w == 0 || w == 2) old_predict(&f, u, x, P); else planquad_ekf_predict(&f, u, x, P);
        if (w < 2) continue;
        int br = f.bias >= 0 ? f.bias : -1;
        if (k % 2 == 0) {
          if (w == 2) { old_update(&f, 1, rows_att, -1, z, r, x, P); old_update(&f, 1, rows_rate, br, z, r, x, P); }
          else { planquad_ekf_update(&f, 1, rows_att, -1, z, r, x, P); planquad_ekf_update(&f, 1, rows_rate, br, z, r, x, P); }
        }
        if (k % 10 == 0) { if (w == 2) old_update(&f, 2, rows_pos, -1, z, r, x, P); else planquad_ekf_update(&f, 2, rows_pos, -1, z, r, x, P); }
      }
      double dt = (now() - t0) / N * 1e9; if (dt < best[w]) best[w] = dt;
    }
    /* the updates alone, each from the same P (a filter's after N steps of the pattern above) */
    double P0[121], x0[11], ub[2] = {1e9, 1e9};
    memcpy(P0, P, sizeof P); memcpy(x0, x, sizeof x);
    for (int rep = 0; rep < 9; rep++) for (int w = 0; w < 2; w++) {
      const int N = 20000; double r[2] = {1e-4, 1e-4}, z[2] = {0.01, 0.02};
      int br = f.bias >= 0 ? f.bias : -1;
      double t0 = now();
      for (int k = 0; k < N; k++) {
        memcpy(P, P0, n * n * 8); memcpy(x, x0, n * 8);
        int ch = k % 3; const int *rows = ch == 0 ? rows_pos : ch == 1 ? rows_att : rows_rate;
        int c = ch == 0 ? 2 : 1, b = ch == 2 ? br : -1;
        if (w == 0) old_update(&f, c, rows, b, z, r, x, P); else planquad_ekf_update(&f, c, rows, b, z, r, x, P);
      }
      double dt = (now() - t0) / N * 1e9; if (dt < ub[w]) ub[w] = dt;
    }
    printf("n=%2d update alone old %6.1f new %6.1f ns (%.2fx)\n", n, ub[0], ub[1], ub[0] / ub[1]);
    printf("n=%2d predict alone old %6.1f new %6.1f ns (%.2fx); predict + updates a step old %6.1f new %6.1f ns (%.2fx)\n", n, best[0], best[1], best[0] / best[1], best[2], best[3], best[2] / best[3]);
  }
  return 0;
}
