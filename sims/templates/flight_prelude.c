/* ---- hsv-casadi flight prelude (sims/templates/flight_prelude.c), before the CasADi-generated steps ----
 * fmax and fmin as inline functions with glibc's x86-64 results (sysdeps/x86_64/fpu/s_fmax.S, s_fmin.S:
 * maxsd/minsd for ordered operands, so equal operands, +0 and -0 included, give the second one; a quiet
 * NaN operand gives the other; two NaNs give their sum).  The generated code calls fmax/fmin ~45 times a
 * step; as library calls they cost about 200 of the step's ~3500 machine instructions (callgrind).
 * x86-64 only: other targets' libm (e.g. aarch64's fmaxnm) order the zeros differently; they keep the calls. */
#include <math.h>
#if defined(__x86_64__)
static inline double hsv_fmax(double x, double y) {
  if (x != x || y != y) return x != x ? (y != y ? x + y : y) : x;
  return x > y ? x : y;
}
static inline double hsv_fmin(double x, double y) {
  if (x != x || y != y) return x != x ? (y != y ? x + y : y) : x;
  return x < y ? x : y;
}
#define fmax hsv_fmax
#define fmin hsv_fmin
#endif
