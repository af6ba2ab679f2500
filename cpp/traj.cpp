#include "traj.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace armdb::traj {

using Eigen::Matrix3d;
using Eigen::Vector3d;

void Dynamics::finalize() {
  mc.resize(n);
  packed.assign(size_t(n) * PACKED, 0.0);
  for (int i = 0; i < n; ++i) {
    const Vector3d& a = axis[i];
    Matrix3d K;
    K << 0, -a[2], a[1], a[2], 0, -a[0], -a[1], a[0], 0;
    mc[i] = mass[i] * com[i];
    const Matrix3d Io = inertia[i] + mass[i] * (com[i].squaredNorm() * Matrix3d::Identity() - com[i] * com[i].transpose());
    const Matrix3d parts[4] = {R0[i], R0[i] * K, R0[i] * a * a.transpose(), Io};
    for (int b = 0; b < 4; ++b)
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) packed[size_t(i) * PACKED + 9 * b + 3 * r + c] = parts[b](r, c);
  }
}

namespace {

// 3-vectors and row-major 3x3 matrices as plain doubles: the RNEA's hot loop (Eigen's
// two-wide packets do not fit 3-vectors)
struct V3 {
  double x, y, z;
};
inline V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator*(double s, V3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline V3 cross(V3 a, V3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
inline double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 mul(const double* R, V3 v) {   // R v
  return {R[0] * v.x + R[1] * v.y + R[2] * v.z, R[3] * v.x + R[4] * v.y + R[5] * v.z,
          R[6] * v.x + R[7] * v.y + R[8] * v.z};
}
inline V3 mul_t(const double* R, V3 v) {   // R^T v
  return {R[0] * v.x + R[3] * v.y + R[6] * v.z, R[1] * v.x + R[4] * v.y + R[7] * v.z,
          R[2] * v.x + R[5] * v.y + R[8] * v.z};
}
inline V3 v3(const Vector3d& v) { return {v[0], v[1], v[2]}; }

}  // namespace

// Newton-Euler with each body's wrench about its frame origin (first moment m c, inertia
// about the origin): the same torques as about the com, fewer products.
void rnea(const Dynamics& d, const double* q, const double* qd, const double* qdd, bool with_gravity,
          double* tau) {
  const int n = d.n;
  double R[MAX_JOINTS][9];
  V3 F[MAX_JOINTS], N[MAX_JOINTS];
  V3 w{0, 0, 0}, wd{0, 0, 0}, vd{0, 0, 0};
  if (with_gravity) vd = {-d.gravity[0], -d.gravity[1], -d.gravity[2]};
  for (int i = 0; i < n; ++i) {
    const double* k = d.packed.data() + size_t(i) * Dynamics::PACKED;   // R0, R0 K, R0 a a^T, I_o
    const double c = std::cos(q[i]), s = std::sin(q[i]), c1 = 1.0 - c;
    for (int r = 0; r < 9; ++r) R[i][r] = c * k[r] + s * k[9 + r] + c1 * k[18 + r];   // R0 Rot(a, q)
    const V3 a = v3(d.axis[i]), p = v3(d.p[i]), h = v3(d.mc[i]);
    if (i > 0) vd = vd + cross(wd, p) + cross(w, cross(w, p));
    vd = mul_t(R[i], vd);
    const V3 wp = mul_t(R[i], w), wq = qd[i] * a;
    w = wp + wq;
    wd = mul_t(R[i], wd) + qdd[i] * a + cross(wp, wq);
    const double* I = k + 27;
    F[i] = d.mass[i] * vd + cross(wd, h) + cross(w, cross(w, h));
    N[i] = mul(I, wd) + cross(w, mul(I, w)) + cross(h, vd);
  }
  V3 f = F[n - 1], m = N[n - 1];
  tau[n - 1] = dot(v3(d.axis[n - 1]), m);
  for (int i = n - 2; i >= 0; --i) {
    const V3 fc = mul(R[i + 1], f);
    m = N[i] + mul(R[i + 1], m) + cross(v3(d.p[i + 1]), fc);
    f = F[i] + fc;
    tau[i] = dot(v3(d.axis[i]), m);
  }
}

namespace {

// Nonzero basis values of every degree 0..5 at x in span (Cox-de Boor): N[d][r] is the
// degree-d function number span - d + r (bspline.basis_triangle).
struct Basis {
  double N[DEGREE + 1][DEGREE + 1];
};

void basis(const double* knots, int span, double x, Basis& b) {
  double left[DEGREE + 1], right[DEGREE + 1];
  for (int j = 1; j <= DEGREE; ++j) {
    left[j] = x - knots[span + 1 - j];
    right[j] = knots[span + j] - x;
  }
  b.N[0][0] = 1.0;
  for (int j = 1; j <= DEGREE; ++j) {
    double saved = 0.0;
    for (int r = 0; r < j; ++r) {
      const double temp = b.N[j - 1][r] / (right[r + 1] + left[j - r]);
      b.N[j][r] = saved + right[r + 1] * temp;
      saved = left[j - r] * temp;
    }
    b.N[j][j] = saved;
  }
}

// Coefficients T[d][i][k] of the derivative control points d = 0..3, i = 0..3 - d, of the
// spline in its control points i0 + k (bspline.derivative_ctrl on an identity), for the
// rows of C'(0..3) at the ends.
void end_table(const double* knots, int i0, double T[4][4][4]) {
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 4; ++k) T[0][i][k] = i == k ? 1.0 : 0.0;
  for (int d = 1; d <= 3; ++d) {
    const double p = DEGREE - d + 1;
    for (int i = 0; i <= 3 - d; ++i) {
      const double den = knots[i0 + i + DEGREE + 1] - knots[i0 + i + d];
      for (int k = 0; k < 4; ++k) T[d][i][k] = p * (T[d - 1][i + 1][k] - T[d - 1][i][k]) / den;
    }
  }
}

constexpr int BW = 7;   // band width of the interpolation matrix: 3 sub-, 3 super-diagonals

}  // namespace

void knots_from_params(const double* u, int f, double* knots) {
  const double a = f >= 3 ? 0.5 : 1.0 / 3.0;
  for (int i = 0; i <= DEGREE; ++i) {
    knots[i] = u[0];
    knots[f + 6 + i] = u[f - 1];
  }
  knots[6] = u[0] + a * (u[1] - u[0]);
  for (int i = 1; i < f - 1; ++i) knots[6 + i] = u[i];
  knots[f + 5] = u[f - 1] - a * (u[f - 1] - u[f - 2]);
}

bool fit(const double* P, int f, int J, const double* u, double* knots, double* ctrl, std::vector<double>& work) {
  knots_from_params(u, f, knots);
  const int n = f + 6;
  work.assign(size_t(n) * BW, 0.0);
  double* A = work.data();
  auto at = [&](int i, int j) -> double& { return A[i * BW + (j - i + 3)]; };
  double T0[4][4][4], T1[4][4][4];
  end_table(knots, 0, T0);
  end_table(knots, n - 4, T1);
  at(0, 0) = 1.0;
  for (int d = 1; d <= 3; ++d)
    for (int k = 0; k <= d; ++k) at(d, k) = T0[d][0][k];
  Basis b;
  for (int jj = 1; jj < f - 1; ++jj) {
    const int span = DEGREE + 1 + jj;
    basis(knots, span, u[jj], b);
    for (int r = 0; r <= DEGREE; ++r) at(3 + jj, span - DEGREE + r) = b.N[DEGREE][r];
  }
  for (int k = 0; k < 4; ++k) {
    at(n - 4, n - 4 + k) = T1[3][0][k];
    if (k >= 1) at(n - 3, n - 4 + k) = T1[2][1][k];
    if (k >= 2) at(n - 2, n - 4 + k) = T1[1][2][k];
  }
  at(n - 1, n - 1) = 1.0;
  double* x = ctrl;
  std::fill(x, x + size_t(n) * J, 0.0);
  for (int j = 0; j < J; ++j) {
    x[j] = P[j];
    for (int i = 1; i < f - 1; ++i) x[(3 + i) * J + j] = P[i * J + j];
    x[(n - 1) * J + j] = P[(f - 1) * J + j];
  }
  for (int k = 0; k < n - 1; ++k) {
    const double piv = at(k, k);
    if (!(std::isfinite(piv) && piv != 0.0)) return false;
    const int r1 = std::min(n, k + 4);
    for (int i = k + 1; i < r1; ++i) {
      const double fac = at(i, k) / piv;
      for (int c = k; c < r1; ++c) at(i, c) -= fac * at(k, c);
      for (int j = 0; j < J; ++j) x[i * J + j] -= fac * x[k * J + j];
    }
  }
  if (!(std::isfinite(at(n - 1, n - 1)) && at(n - 1, n - 1) != 0.0)) return false;
  for (int k = n - 1; k >= 0; --k) {
    const int c1 = std::min(n, k + 4);
    for (int j = 0; j < J; ++j) {
      double v = x[k * J + j];
      for (int c = k + 1; c < c1; ++c) v -= at(k, c) * x[c * J + j];
      x[k * J + j] = v / at(k, k);
    }
  }
  return true;
}

void span_polynomials(const double* knots, const double* ctrl, int n, int J, double* e, double* a, double* h,
                      std::vector<double>& work) {
  // derivative control points Q_d (n - d, J), d = 0..5, one after another in work
  size_t off[DEGREE + 2] = {0};
  for (int d = 0; d <= DEGREE; ++d) off[d + 1] = off[d] + size_t(n - d) * J;
  work.resize(off[DEGREE + 1]);
  std::copy(ctrl, ctrl + size_t(n) * J, work.begin());
  for (int d = 1; d <= DEGREE; ++d) {
    const double p = DEGREE - d + 1;
    const double* Q = work.data() + off[d - 1];
    double* Qn = work.data() + off[d];
    for (int i = 0; i < n - d; ++i) {
      const double den = knots[i + DEGREE + 1] - knots[i + d];
      for (int j = 0; j < J; ++j) Qn[i * J + j] = p * (Q[(i + 1) * J + j] - Q[i * J + j]) / den;
    }
  }
  static const double fact[DEGREE + 1] = {1.0, 1.0, 2.0, 6.0, 24.0, 120.0};
  Basis b;
  for (int s = DEGREE; s < n; ++s) {
    const int si = s - DEGREE;
    const double x = knots[s], hs = knots[s + 1] - x;
    a[si] = x;
    h[si] = hs;
    basis(knots, s, x, b);
    double hk = 1.0;
    for (int k = 0; k <= DEGREE; ++k) {
      const int deg = DEGREE - k;
      const double* Q = work.data() + off[k];
      for (int j = 0; j < J; ++j) {
        double v = 0.0;
        for (int r = 0; r <= deg; ++r) v += b.N[deg][r] * Q[(s - DEGREE + r) * J + j];
        e[(si * 6 + k) * J + j] = v * hk / fact[k];
      }
      hk *= hs;
    }
  }
}

namespace {

// FALLING[d][k] = k! / (k - d)!: tau^k differentiated d times is FALLING[d][k] tau^(k - d)
constexpr double FALLING[4][DEGREE + 1] = {{1, 1, 1, 1, 1, 1}, {0, 1, 2, 3, 4, 5}, {0, 0, 2, 6, 12, 20},
                                           {0, 0, 0, 6, 24, 60}};

template <int N>
inline double horner(const double* c, double x) {   // sum_k c[k] x^k, k < N
  double v = c[N - 1];
  for (int k = N - 2; k >= 0; --k) v = v * x + c[k];
  return v;
}

// sum_{k >= d} k! / (k - d)! e_k tau^(k - d) / h^d: the d-th parameter derivative.
inline double derivative(const double* e, int J, int j, int d, double tau, double hd) {
  double v = 0.0;
  for (int k = DEGREE; k >= d; --k) v = v * tau + FALLING[d][k] * e[k * J + j];
  return v / hd;
}

}  // namespace

void sample(const double* e, const double* a, const double* h, int ns, int J, double T, int S,
            const Dynamics* dyn, int stride, Samples& s) {
  const int M = ns * S + 1;
  s.M = M;
  s.J = J;
  s.u.resize(M);
  s.w.assign(M, 0.0);
  for (auto* v : {&s.q, &s.qd, &s.qdd, &s.qddd}) v->resize(size_t(M) * J);
  // composite 6-panel Newton-Cotes weights over one span, per unit length
  static const double nc6[7] = {41.0 / 140, 216.0 / 140, 27.0 / 140, 272.0 / 140, 27.0 / 140, 216.0 / 140, 41.0 / 140};
  std::vector<double> wl(S + 1, 0.0);
  for (int k = 0; k < S / 6; ++k)
    for (int i = 0; i <= 6; ++i) wl[6 * k + i] += nc6[i];
  for (auto& v : wl) v /= S;
  const double Ti = 1.0 / T;
  std::vector<double> c(size_t(J) * 18);   // per joint: value, then time derivatives 1..3, power form in tau
  for (int si = 0; si < ns; ++si) {
    const double hs = h[si], r = Ti / hs;
    const double scale[4] = {1.0, r, r * r, r * r * r};
    const double* es = e + size_t(si) * 6 * J;
    for (int j = 0; j < J; ++j) {
      double* cj = &c[size_t(j) * 18];
      for (int d = 0, o = 0; d < 4; o += DEGREE + 1 - d, ++d)
        for (int k = d; k <= DEGREE; ++k) cj[o + k - d] = FALLING[d][k] * es[k * J + j] * scale[d];
    }
    const int rows = si == ns - 1 ? S + 1 : S;
    for (int i = 0; i < rows; ++i) {
      const int m = si * S + i;
      const double tau = double(i) / S;
      s.u[m] = a[si] + hs * tau;
      if (i < S) s.w[m] += wl[i] * hs;
      if (i == S || (i == 0 && m > 0)) s.w[m] += wl[S] * h[i == 0 ? si - 1 : si];
      for (int j = 0; j < J; ++j) {
        const double* cj = &c[size_t(j) * 18];
        const size_t o = size_t(m) * J + j;
        s.q[o] = horner<6>(cj, tau);
        s.qd[o] = horner<5>(cj + 6, tau);
        s.qdd[o] = horner<4>(cj + 11, tau);
        s.qddd[o] = horner<3>(cj + 15, tau);
      }
    }
  }
  s.Mt = 0;
  s.tau.clear();
  if (dyn != nullptr) {
    s.Mt = (M - 1) / stride + 1;
    s.tau.resize(size_t(s.Mt) * J);
    for (int t = 0; t < s.Mt; ++t) {
      const size_t o = size_t(t) * stride * J;
      rnea(*dyn, &s.q[o], &s.qd[o], &s.qdd[o], true, &s.tau[size_t(t) * J]);
    }
  }
}

void evaluate(const double* e, const double* a, const double* h, int ns, int J, const double* u, int M, int nder,
              double* D) {
  for (int m = 0; m < M; ++m) {
    const int si = std::clamp(int(std::upper_bound(a, a + ns, u[m]) - a) - 1, 0, ns - 1);
    const double hs = h[si], tau = (u[m] - a[si]) / hs;
    const double* es = e + size_t(si) * 6 * J;
    double hd = 1.0;
    for (int d = 0; d <= nder; ++d, hd *= hs)
      for (int j = 0; j < J; ++j) D[(size_t(d) * M + m) * J + j] = derivative(es, J, j, d, tau, hd);
  }
}

void torque_bounds(const Dynamics& d, const double* effort, const double* e, const double* a, const double* h,
                   int ns, double u, double* g, double* s) {
  const int J = d.n;
  double D[3 * MAX_JOINTS], zero[MAX_JOINTS] = {0.0}, hd[MAX_JOINTS];
  evaluate(e, a, h, ns, J, &u, 1, 2, D);
  rnea(d, D, zero, zero, true, g);
  rnea(d, D, D + J, D + 2 * J, false, hd);
  const double inf = std::numeric_limits<double>::infinity();
  for (int j = 0; j < J; ++j) {
    const double E = effort[j];
    s[j] = !std::isfinite(E) ? inf : hd[j] > 0 ? (E - g[j]) / hd[j] : hd[j] < 0 ? (-E - g[j]) / hd[j] : inf;
  }
}

double least_torque_bound(const Dynamics& d, const double* effort, const double* e, const double* a,
                          const double* h, int ns, const double* lo, const double* hi, const int* joint, int K,
                          double xtol) {
  const double r = (std::sqrt(5.0) - 1.0) / 2.0;
  double g[MAX_JOINTS], s[MAX_JOINTS], best = std::numeric_limits<double>::infinity();
  auto f = [&](double u, int j) {
    torque_bounds(d, effort, e, a, h, ns, u, g, s);
    best = std::min(best, s[j]);
    return s[j];
  };
  for (int k = 0; k < K; ++k) {
    double lo_k = lo[k], hi_k = hi[k];
    double c = hi_k - r * (hi_k - lo_k), dd = lo_k + r * (hi_k - lo_k);
    double fc = f(c, joint[k]), fd = f(dd, joint[k]);
    while (hi_k - lo_k > xtol) {
      if (fc < fd) {            // a minimum in [lo, dd]
        hi_k = dd;
        dd = c;
        fd = fc;
        c = hi_k - r * (hi_k - lo_k);
        fc = f(c, joint[k]);
      } else {
        lo_k = c;
        c = dd;
        fc = fd;
        dd = lo_k + r * (hi_k - lo_k);
        fd = f(dd, joint[k]);
      }
    }
  }
  return best;
}

namespace {

// max over samples of |v| / limit, max over joints
double peak_ratio(const std::vector<double>& v, int M, int J, const std::vector<double>& lim) {
  double pk[MAX_JOINTS] = {0.0};
  for (int m = 0; m < M; ++m)
    for (int j = 0; j < J; ++j) pk[j] = std::max(pk[j], std::abs(v[size_t(m) * J + j]));
  double r = 0.0;
  for (int j = 0; j < J; ++j) r = std::max(r, pk[j] / lim[j]);
  return r;
}

double rms_sum(const std::vector<double>& v, const std::vector<double>& w, int M, int J) {
  double acc[MAX_JOINTS] = {0.0};
  for (int m = 0; m < M; ++m)
    for (int j = 0; j < J; ++j) acc[j] += w[m] * v[size_t(m) * J + j] * v[size_t(m) * J + j];
  double out = 0.0;
  for (int j = 0; j < J; ++j) out += std::sqrt(acc[j]);
  return out;
}

double mech_energy(const Samples& s, double T, int stride) {
  const int J = s.J;
  double total = 0.0, prev = 0.0;
  for (int t = 0; t < s.Mt; ++t) {
    double p = 0.0;
    for (int j = 0; j < J; ++j) p += std::abs(s.tau[size_t(t) * J + j] * s.qd[size_t(t) * stride * J + j]);
    if (t > 0) total += 0.5 * (p + prev) * (s.u[size_t(t) * stride] - s.u[size_t(t - 1) * stride]);
    prev = p;
  }
  return T * total;
}

}  // namespace

void objectives(const Samples& s, double T, const Limits& lim, const int* obj, int nobj, double margin, int stride,
                double* F, double* G) {
  const int M = s.M, J = s.J;
  for (int k = 0; k < nobj; ++k) {
    switch (obj[k]) {
      case JERK: F[k] = rms_sum(s.qddd, s.w, M, J); break;
      case ENERGY: F[k] = rms_sum(s.qdd, s.w, M, J); break;
      case TIME: F[k] = T; break;
      default: F[k] = mech_energy(s, T, stride); break;
    }
  }
  const double keep = 1.0 - margin;
  G[0] = peak_ratio(s.qd, M, J, lim.velocity) - keep;
  G[1] = peak_ratio(s.qdd, M, J, lim.acceleration) - keep;
  G[2] = peak_ratio(s.qddd, M, J, lim.jerk) - keep;
  G[3] = peak_ratio(s.tau, s.Mt, J, lim.effort) - keep;
  double lo[MAX_JOINTS], hi[MAX_JOINTS];
  std::copy(s.q.begin(), s.q.begin() + J, lo);
  std::copy(s.q.begin(), s.q.begin() + J, hi);
  for (int m = 1; m < M; ++m)
    for (int j = 0; j < J; ++j) {
      lo[j] = std::min(lo[j], s.q[size_t(m) * J + j]);
      hi[j] = std::max(hi[j], s.q[size_t(m) * J + j]);
    }
  double pos = -std::numeric_limits<double>::infinity();
  for (int j = 0; j < J; ++j) {
    const double exc = std::max(hi[j] - lim.upper[j], lim.lower[j] - lo[j]);
    pos = std::max(pos, 1.0 + exc / (lim.upper[j] - lim.lower[j]));
  }
  G[4] = pos - 1.0;
}

}  // namespace armdb::traj
