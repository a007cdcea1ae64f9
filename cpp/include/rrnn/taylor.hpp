#pragma once
// Truncated power-series (Taylor-mode) arithmetic, one coefficient at a time.
//
// A series is an array x[0..M] with x(t + tau) = sum_m x[m] tau^m, so x[m] = x^(m)(t) / m!.
// Every function here computes coefficient m of its result from coefficients 0..m of its
// arguments (and 0..m-1 of its own result), which is what an ODE solved by Taylor series needs:
// coefficient m + 1 of the state is only known once coefficient m of the right-hand side is.
// Plain loops on raw arrays: no allocation, usable inside a real-time step.
#include <math.h>

#include <cmath>

namespace rrnn::taylor {

/// Coefficient m of the product a b: sum_{j=0..m} a[j] b[m-j].
inline double product(const double* a, const double* b, int m) noexcept {
  double sum = 0.0;
  for (int j = 0; j <= m; ++j) sum += a[j] * b[m - j];
  return sum;
}

/// Coefficient m of sin(x) and cos(x) into s[m], c[m], given x[0..m], s[0..m-1], c[0..m-1].
/// From s' = x' c and c' = -x' s: m s[m] = sum_{j=1..m} j x[j] c[m-j] (and likewise c[m]).
/// Exact in real arithmetic; m = 0 evaluates sin and cos of x[0].
inline void sincos(const double* x, double* s, double* c, int m) noexcept {
  if (m == 0) {
#if defined(__GLIBC__)
    ::sincos(x[0], &s[0], &c[0]);  // one argument reduction for both (GCC fuses only sometimes)
#else
    s[0] = std::sin(x[0]);
    c[0] = std::cos(x[0]);
#endif
    return;
  }
  double ds = 0.0;
  double dc = 0.0;
  for (int j = 1; j <= m; ++j) {
    const double jx = j * x[j];
    ds += jx * c[m - j];
    dc -= jx * s[m - j];
  }
  const double inv = 1.0 / m;
  s[m] = ds * inv;
  c[m] = dc * inv;
}

/// Partial Bell polynomials B_{k,l}(x_1, x_2, ...) for k, l = 0..N into bell[k][l], from x[k] =
/// d^k g / dt^k (x[0] unused): the Faa di Bruno weights of d^k f(g(t)) / dt^k =
/// sum_l f^(l)(g) B_{k,l}. Recurrence B_{k,l} = sum_m C(k-1, m-1) x_m B_{k-m,l-1}.
template <int Size>
inline void partial_bell(const double* x, int N, double (&bell)[Size][Size]) noexcept {
  for (int k = 0; k <= N; ++k)
    for (int l = 0; l <= N; ++l) bell[k][l] = 0;
  bell[0][0] = 1;
  for (int k = 1; k <= N; ++k) {
    for (int l = 1; l <= k; ++l) {
      double sum = 0, binom = 1;  // C(k-1, m-1)
      for (int m = 1; m <= k - l + 1; ++m) {
        sum += binom * x[m] * bell[k - m][l - 1];
        binom = binom * (k - m) / m;
      }
      bell[k][l] = sum;
    }
  }
}

}  // namespace rrnn::taylor
