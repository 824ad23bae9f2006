/* The all-pole IIR of planquad.sim.turbulence (iir.c): cffi's cdef, and iir.c's own header. */
void planquad_iir_all_pole(const double *a, int na, const double *x, long n, double *y, double *z);
