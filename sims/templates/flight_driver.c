
/* ---- hsv-casadi flight driver (sims/templates/flight_driver.c), appended to the CasADi-generated steps ----
 *
 * Rolls the closed loop over whole log intervals: the first step of an interval is the logged step
 * (@LOGGED@, all outputs), the others the lean step (@LEAN@).  The exogenous inputs
 * w = [V_c, gamma_c, kappa_c, p0..p@NP_LAST@] of step k come from W (one row of @NW@ per step) or, if W is
 * NULL, are evaluated here from the run's tables (layout: sims/exogenous.py), exactly as
 * sims.exogenous.RunInputs.evaluate does in NumPy.  Stops after the interval in which the run died. */

typedef struct { long long n; const double* T; const double* L; long long i; } hsv_piecewise_constant;
typedef struct { long long n; const double* t; const double* p; const double* s; long long j; } hsv_piecewise_linear;

static const double* hsv_parse_constant(hsv_piecewise_constant* c, const double* q) {
  c->n = (long long) q[0];
  c->T = q + 1;
  c->L = q + 1 + c->n;
  c->i = 0;
  return q + 2 + 2 * c->n;
}

/* L[i] holds from T[i-1] on (the commands are sums of steps switching on at t >= T). */
static double hsv_constant_value(hsv_piecewise_constant* c, double t) {
  while (c->i < c->n && t >= c->T[c->i]) c->i++;
  return c->L[c->i];
}

static void hsv_parse_linear(hsv_piecewise_linear* c, const double* q) {
  c->n = (long long) q[0];
  c->t = q + 1;
  c->p = c->t + c->n;
  c->s = c->p + c->n * @NP@;
  c->j = 0;
}

/* np.interp(t, t_u, p_u[:, c]) for every channel c: the same branches and the same arithmetic
 * (numpy/_core/src/multiarray/compiled_base.c, arr_interp). */
static void hsv_linear_value(hsv_piecewise_linear* c, double t, double* out) {
  const long long n = c->n;
  long long j, ch;
  if (n == 1 || t < c->t[0]) {  /* one sample (a constant), or before the first: the first value */
    for (ch = 0; ch < @NP@; ++ch) out[ch] = c->p[ch];
    return;
  }
  if (t > c->t[n - 1]) {
    for (ch = 0; ch < @NP@; ++ch) out[ch] = c->p[(n - 1) * @NP@ + ch];
    return;
  }
  while (c->j + 1 < n && c->t[c->j + 1] <= t) c->j++;
  j = c->j;
  if (j == n - 1 || c->t[j] == t) {
    for (ch = 0; ch < @NP@; ++ch) out[ch] = c->p[j * @NP@ + ch];
    return;
  }
  for (ch = 0; ch < @NP@; ++ch) {
    const double slope = c->s[j * @NP@ + ch], y0 = c->p[j * @NP@ + ch], y1 = c->p[(j + 1) * @NP@ + ch];
    double r = slope * (t - c->t[j]) + y0;
    if (isnan(r)) {  /* numpy: if we get nan in one direction, try the other */
      r = slope * (t - c->t[j + 1]) + y1;
      if (isnan(r) && y0 == y1) r = y0;
    }
    out[ch] = r;
  }
}

/* The run's exogenous inputs, parsed from its tables. */
typedef struct { double dt; hsv_piecewise_constant V_c, gamma_c, kappa_c; hsv_piecewise_linear p; } hsv_inputs;

static void hsv_parse_inputs(hsv_inputs* in, const double* tables) {
  const double* q = tables + 1;
  in->dt = tables[0];
  q = hsv_parse_constant(&in->V_c, q);
  q = hsv_parse_constant(&in->gamma_c, q);
  q = hsv_parse_constant(&in->kappa_c, q);
  hsv_parse_linear(&in->p, q);
}

/* w of step k (steps are visited in increasing order after a parse: the cursors only move forward). */
static void hsv_inputs_at(hsv_inputs* in, long long k, double* w) {
  const double t = (double) k * in->dt;  /* as np.arange(start, stop) * dt */
  w[0] = hsv_constant_value(&in->V_c, t);
  w[1] = hsv_constant_value(&in->gamma_c, t);
  w[2] = hsv_constant_value(&in->kappa_c, t);
  hsv_linear_value(&in->p, t, w + 3);
}

/* w of steps k0 .. k0 + n - 1 (rows of @NW@) as the driver evaluates them: for tests and debugging. */
CASADI_SYMBOL_EXPORT void hsv_flight_inputs(const double* tables, long long k0, long long n, double* out) {
  hsv_inputs in;
  long long i;
  hsv_parse_inputs(&in, tables);
  for (i = 0; i < n; ++i) hsv_inputs_at(&in, k0 + i, out + i * @NW@);
}

/* The layout this library was generated for: [NZ, NSAMPLE, NW]; the loader checks it. */
CASADI_SYMBOL_EXPORT void hsv_flight_sizes(long long* sizes) {
  sizes[0] = @NZ@;
  sizes[1] = @NSAMPLE@;
  sizes[2] = @NW@;
}

/* Z (@NZ@ doubles): in, the state at step k0; out, the state after the last interval run.
 * Z_hist: Z after each interval (rows of @NZ@).  samples: per interval, the logged step's sample
 * (@NSAMPLE@) followed by its w (@NW@).  *intervals: how many intervals ran.  Returns nonzero if a
 * generated function failed. */
/* flatten: the steps are inlined, so the compiler sees their argument pointers are never NULL and drops
 * the generated code's per-element NULL tests (measured: a quarter of the lean step's instructions). */
CASADI_SYMBOL_EXPORT __attribute__((flatten)) int hsv_flight_chunk(double* Z, long long k0, long long n_steps, long long log_every,
                                          const double* W, const double* tables,
                                          double* Z_hist, double* samples, long long* intervals) {
  const casadi_real* arg[@SZ_ARG@];
  casadi_real* res[@SZ_RES@];
  casadi_int iw[@SZ_IW@ + 1];
  casadi_real work[@SZ_W@ + 1];
  double state[2][@NZ@], w_k[@NW@];
  hsv_inputs in;
  long long done = 0, i = 0, j;
  int cur = 0;
  if (!W) hsv_parse_inputs(&in, tables);
  memcpy(state[0], Z, sizeof(state[0]));
  while (done < n_steps) {
    const long long m = n_steps - done < log_every ? n_steps - done : log_every;
    double* sample = samples + i * (@NSAMPLE@ + @NW@);
    for (j = 0; j < m; ++j) {
      const double* w;
      if (W) {
        w = W + (done + j) * @NW@;
      } else {
        hsv_inputs_at(&in, k0 + done + j, w_k);
        w = w_k;
      }
      arg[0] = state[cur];
      arg[1] = w;
      res[0] = state[1 - cur];
      if (j == 0) {
        res[1] = sample;
        if (@LOGGED@(arg, res, iw, work, 0)) return 1;
        memcpy(sample + @NSAMPLE@, w, sizeof(w_k));
      } else if (@LEAN@(arg, res, iw, work, 0)) {
        return 1;
      }
      cur = 1 - cur;
    }
    memcpy(Z_hist + i * @NZ@, state[cur], sizeof(state[0]));
    done += m;
    ++i;
    if (state[cur][@ALIVE@] == 0.0) break;  /* died in this interval: Python replays it for the message */
  }
  memcpy(Z, state[cur], sizeof(state[0]));
  *intervals = i;
  return 0;
}
