/* The turbulence filters' all-pole IIR: the C twin of scipy.signal.lfilter([1.0], a, x, zi=z).
 *
 * scipy's lfilter (its _sigtools._linear_filter, _lfilter.cc's filt) pads b = [1.0] with zeros
 * to the length of a, divides b and a by a[0] once, and runs the direct form II transposed
 * recursion; this does the same operations in the same order, the zero taps' products
 * included (x * (0.0 / a0) is -0 or NaN for some x, and it changes the sum's bits), with no
 * fused multiply-add (compiled with -ffp-contract=off, as law.c), so the two agree bit for bit
 * (tests/sim/test_iir_native.py):
 *   y[k]   = z[0] + b[0] x[k]
 *   z[i]   = (z[i+1] + x[k] b[i+1]) - y[k] a[i+1],   i = 0 .. na-3
 *   z[na-2] = x[k] b[na-1] - y[k] a[na-1].
 * a (na >= 2, na <= 64) is read only; z (na - 1) holds the state in and out; y (n) the output. */
#include "iir.h"

void planquad_iir_all_pole(const double *a, int na, const double *x, long n, double *y, double *z) {
  double an[64], bn[64];
  const double a0 = a[0];
  for (int i = 0; i < na; i++) {
    bn[i] = (i == 0 ? 1.0 : 0.0) / a0;   /* b = [1.0] padded with 0.0 to na, over a0 */
    an[i] = a[i] / a0;
  }
  for (long k = 0; k < n; k++) {
    const double xk = x[k];
    const double yk = z[0] + bn[0] * xk;
    for (int i = 0; i < na - 2; i++) z[i] = z[i + 1] + xk * bn[i + 1] - yk * an[i + 1];
    z[na - 2] = xk * bn[na - 1] - yk * an[na - 1];
    y[k] = yk;
  }
}
