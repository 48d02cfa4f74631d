/* ---- hsv-casadi flight prelude (sims/templates/flight_prelude.c), before the CasADi-generated steps ----
 * fmax and fmin as inline functions with glibc's x86-64 results (sysdeps/x86_64/fpu/s_fmax.S, s_fmin.S:
 * maxsd/minsd for ordered operands, so equal operands, +0 and -0 included, give the second one; a quiet
 * NaN operand gives the other; two NaNs give their sum).  The generated code calls fmax/fmin ~45 times a
 * step; as library calls they cost about 200 of the step's ~3500 machine instructions (callgrind).
 * x86-64 with glibc only: other targets' or C libraries' fmax (aarch64's fmaxnm, musl, Apple's) order the
 * zeros differently; they keep the calls.  (A signaling NaN, which no arithmetic produces, would come back
 * as the other operand here and quieted from glibc.)  string.h: the driver copies states with memcpy. */
#include <math.h>
#include <string.h>
#if defined(__x86_64__) && defined(__GLIBC__)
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
