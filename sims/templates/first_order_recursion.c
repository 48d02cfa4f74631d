/* hsv-casadi (sims/templates/first_order_recursion.c): y_k = x_k + a y_{k-1}, y_{-1} = 0, down the rows of
 * an n x m C-order array, each column on its own: the same two operations per element, in the same order,
 * as sims.uncertainty._first_order_recursion's NumPy loop (a * y, then x + that), so the same bits. */
void hsv_first_order_recursion(double a, const double* x, long long n, long long m, double* y) {
  long long j, k;
  for (j = 0; j < m; ++j) {
    double prev = 0.0;
    for (k = 0; k < n; ++k) {
      prev = x[k * m + j] + a * prev;
      y[k * m + j] = prev;
    }
  }
}
