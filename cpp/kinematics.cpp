#include "kinematics.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "mesh.h"

namespace armdb {

double bounding_radius(int kind, const Eigen::Vector3d& s) {
  switch (kind) {
    case SPHERE: return s[0];
    case BOX: return 0.5 * s.norm();
    case PLANE: return std::numeric_limits<double>::infinity();
    default: return std::hypot(s[0], 0.5 * s[1]);
  }
}

namespace {
double geom_bound(const Geom& g) {
  return g.kind == MESH ? g.mesh->center.norm() + g.mesh->radius : bounding_radius(g.kind, g.size);
}
}  // namespace

void Chain::finalize() {
  for (auto& m : mimic) {
    if (m.parent < 0 || m.parent >= n + 1 + int(&m - mimic.data())) throw std::invalid_argument("mimic body parent out of range");
    if (m.leader < 0 || m.leader >= n) throw std::invalid_argument("mimic body leader out of range");
    m.axis.normalize();
    m.depth = std::max(depth(m.parent), m.leader + 1);
  }
  const int B = bodies();
  body_geoms.assign(B, {});
  for (size_t g = 0; g < geoms.size(); ++g) {
    if (geoms[g].body < 0 || geoms[g].body >= B) throw std::invalid_argument("geometry body index out of range");
    if (geoms[g].kind == MESH && !geoms[g].mesh) throw std::invalid_argument("mesh geometry without a mesh");
    geoms[g].bound = geom_bound(geoms[g]);
    body_geoms[geoms[g].body].push_back(int(g));
  }
  for (auto& g : occ) {
    if (g.body < 0 || g.body >= B) throw std::invalid_argument("raster geometry body index out of range");
    if (g.kind == MESH && !g.mesh) throw std::invalid_argument("mesh geometry without a mesh");
    g.bound = geom_bound(g);
  }
  depth_occ.assign(n + 1, {});
  const auto& R = raster();
  for (size_t g = 0; g < R.size(); ++g) depth_occ[depth(R[g].body)].push_back(int(g));
  depth_mimic.assign(n + 1, {});
  for (size_t k = 0; k < mimic.size(); ++k) depth_mimic[mimic[k].depth].push_back(int(k));
}

Eigen::Isometry3d Chain::step(const Eigen::Isometry3d& parent, int j, double q) const {
  return parent * origins[j] * Eigen::AngleAxisd(q, axes[j]);
}

void Chain::mimic_frames(int d, const double* q, Eigen::Isometry3d* frames) const {
  for (int k : depth_mimic[d]) {
    const MimicBody& m = mimic[k];
    const double v = m.multiplier * q[m.leader] + m.offset;
    Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
    if (m.prismatic) M.translation() = v * m.axis;
    else M.linear() = Eigen::AngleAxisd(v, m.axis).toRotationMatrix();
    frames[n + 1 + k] = frames[m.parent] * m.origin * M;
  }
}

void Chain::fk(const double* q, Eigen::Isometry3d* frames) const {
  frames[0] = Eigen::Isometry3d::Identity();
  mimic_frames(0, q, frames);
  for (int j = 0; j < n; ++j) {
    frames[j + 1] = step(frames[j], j, q[j]);
    if (!mimic.empty()) mimic_frames(j + 1, q, frames);
  }
}

double Chain::frame_distance(int a, int b) const {
  auto len = [&](int x) { return x <= n ? origins[x - 1].translation().norm() : mimic[x - n - 1].reach; };
  // walk the deeper-indexed body up until both paths meet (parents have smaller indices)
  double d = 0.0;
  while (a != b) {
    if (a > b) { d += len(a); a = parent(a); }
    else { d += len(b); b = parent(b); }
  }
  return d;
}

namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6Xd = Eigen::Matrix<double, 6, Eigen::Dynamic>;

// The TCP's error (p - TCP(q); with R, w * the rotation vector of R * R(q)^T) and its
// Jacobian: column j = (a_j x (tcp - o_j), w * a_j). Without R the last three rows are 0.
void tcp_error(const Chain& c, const Eigen::Vector3d& p, const Eigen::Matrix3d* R, double w, const double* q,
               std::vector<Eigen::Isometry3d>& F, Vector6d& e, Matrix6Xd& J) {
  c.fk(q, F.data());
  const Eigen::Isometry3d T = F[c.n] * c.tool;
  const Eigen::Vector3d tcp = T.translation();
  e.head<3>() = p - tcp;
  e.tail<3>().setZero();
  J.bottomRows<3>().setZero();
  if (R) {
    const Eigen::AngleAxisd d(*R * T.linear().transpose());
    e.tail<3>() = w * d.angle() * d.axis();
  }
  for (int j = 0; j < c.n; ++j) {
    const Eigen::Vector3d a = F[j + 1].linear() * c.axes[j];
    J.col(j).head<3>() = a.cross(tcp - F[j + 1].translation());
    if (R) J.col(j).tail<3>() = w * a;
  }
}

}  // namespace

double pose_ik(const Chain& c, const Eigen::Vector3d& p, const Eigen::Matrix3d* R, double w, const double* lo,
               const double* hi, double* q, int iterations, double tol) {
  const int n = c.n;
  std::vector<Eigen::Isometry3d> F(c.bodies());
  Vector6d e, en;
  Matrix6Xd J(6, n), Jn(6, n);
  std::vector<double> qn(n);
  tcp_error(c, p, R, w, q, F, e, J);
  double lam = 1e-2;
  const double stop = (0.01 * tol) * (0.01 * tol);
  double e2_then = e.squaredNorm();       // the squared error 10 iterations ago
  for (int it = 0; it < iterations && e.squaredNorm() > stop; ++it) {
    if (it % 10 == 0 && it) {
      // less than a tenth off the error in 10 iterations: far too slow to converge in the
      // budget (a seed held on a limit or out of reach)
      if (e.squaredNorm() > 0.81 * e2_then) break;
      e2_then = e.squaredNorm();
    }
    Eigen::Matrix<double, 6, 6> A = J * J.transpose();
    A.diagonal().array() += lam * lam;
    const Eigen::VectorXd dq = J.transpose() * A.ldlt().solve(e);
    for (int j = 0; j < n; ++j) qn[j] = std::clamp(q[j] + dq[j], lo[j], hi[j]);
    tcp_error(c, p, R, w, qn.data(), F, en, Jn);
    if (en.squaredNorm() < e.squaredNorm()) {
      std::copy(qn.begin(), qn.end(), q);
      e = en;
      J = Jn;
      lam = std::max(lam / 3, 1e-6);
    } else {
      lam = std::min(lam * 4, 1e3);
    }
  }
  return e.norm();
}

namespace {

double wrap_angle(double a) {     // (a + pi) mod 2 pi - pi, the remainder taken >= 0 (numpy's %)
  double r = std::fmod(a + M_PI, 2 * M_PI);
  if (r < 0) r += 2 * M_PI;
  return r - M_PI;
}

// Each angle of the row wrapped and moved by +-2 pi into [lo, hi] where that fits; true (and q
// clipped into [lo, hi]) when the whole row fits.
bool within(double* q, const double* lo, const double* hi, int n, double tol = 1e-9) {
  for (int j = 0; j < n; ++j) q[j] = wrap_angle(q[j]);
  auto in = [&](double v, int j) { return v >= lo[j] - tol && v <= hi[j] + tol; };
  for (double shift : {2 * M_PI, -2 * M_PI})
    for (int j = 0; j < n; ++j)
      if (!in(q[j], j) && in(q[j] + shift, j)) q[j] += shift;
  for (int j = 0; j < n; ++j)
    if (!in(q[j], j)) return false;
  for (int j = 0; j < n; ++j) q[j] = std::min(std::max(q[j], lo[j]), hi[j]);
  return true;
}

}  // namespace

std::vector<double> yaw_planar_ik(const YawPlanar& g, const Eigen::Vector3d& p, int n_phi,
                                  const std::vector<double>& q5, const double* lo, const double* hi) {
  using C = std::complex<double>;
  const Eigen::Vector3d v = p - g.p1;
  const double vx = v.dot(g.ex), vy = v.dot(g.ey), vz = v.dot(g.ez);
  const double rho2 = vx * vx + vy * vy;
  std::vector<double> rows;
  if (rho2 < g.d * g.d - 1e-15) return rows;
  const double xr0 = std::sqrt(std::max(rho2 - g.d * g.d, 0.0));
  const double L2 = std::abs(g.c[0]), L3 = std::abs(g.c[1]);
  const double a2 = std::arg(g.c[0]), a3 = std::arg(g.c[1]);
  const int shoulders = xr0 > 1e-12 ? 2 : 1;
  // per approach pitch phi_k: the wrist centre W relative to J2, and (where the elbow
  // reaches it) acos of the elbow's cosine and W's direction, shared by both elbows
  struct Pitch {
    double phi, arg_w, elbow;
    bool reach;
  };
  std::vector<Pitch> pitch(n_phi);
  for (int sh = 0; sh < shoulders; ++sh) {
    const double xr = sh ? -xr0 : xr0;
    const double q1 = std::atan2(vy, vx) - std::atan2(g.d, xr);
    for (int k = 0; k < n_phi; ++k) {
      Pitch& f = pitch[k];
      f.phi = -M_PI + 2 * M_PI * k / n_phi;
      const C e(std::cos(f.phi), std::sin(f.phi));
      const C W = (C(vz, xr) - g.p2) - e * g.c[2];
      const double w = std::hypot(W.real(), W.imag());
      const double D = (w * w - L2 * L2 - L3 * L3) / (2 * L2 * L3);
      f.reach = std::abs(D) <= 1 + 1e-12;
      if (!f.reach) continue;
      f.elbow = std::acos(std::min(std::max(D, -1.0), 1.0));
      f.arg_w = std::arg(W);
    }
    for (double elbow : {1.0, -1.0})
      for (const Pitch& f : pitch) {
        if (!f.reach) continue;
        const double t3 = a2 - a3 + elbow * f.elbow;
        const double t2 = f.arg_w - std::arg(g.c[0] + g.c[1] * C(std::cos(t3), std::sin(t3)));
        const double t4 = f.phi - t2 - t3;
        for (double v5 : q5) {
          double q[5] = {q1, t2 * g.s[0], t3 * g.s[1], t4 * g.s[2], v5};
          if (within(q, lo, hi, 5)) rows.insert(rows.end(), q, q + 5);
        }
      }
  }
  // drop rows equal to an earlier one at 1e-7 rad (keys rounded half to even, as numpy's)
  const size_t m = rows.size() / 5;
  std::vector<std::pair<std::array<int64_t, 5>, size_t>> key(m);     // (key, row): the first row of equal keys first
  for (size_t i = 0; i < m; ++i) {
    for (int j = 0; j < 5; ++j) key[i].first[j] = int64_t(std::nearbyint(rows[5 * i + j] / 1e-7));
    key[i].second = i;
  }
  std::sort(key.begin(), key.end());
  std::vector<char> keep(m, 0);
  for (size_t r = 0; r < m; ++r)
    if (r == 0 || key[r].first != key[r - 1].first) keep[key[r].second] = 1;
  std::vector<double> out;
  for (size_t i = 0; i < m; ++i)
    if (keep[i]) out.insert(out.end(), rows.begin() + 5 * i, rows.begin() + 5 * i + 5);
  return out;
}

int64_t edge_pieces(const double* a, const double* b, int n, double step) {
  double big = 0.0;
  for (int j = 0; j < n; ++j) big = std::max(big, std::abs(b[j] - a[j]));
  return std::max<int64_t>(1, int64_t(std::ceil(big / step - 1e-9)));
}

Eigen::Vector3d tcp_point(const Chain& c, const double* q, Eigen::Isometry3d* F) {
  c.fk(q, F);
  return F[c.n] * c.tool.translation();
}

double tcp_length(const Chain& c, const double* a, const double* b, double step, std::vector<Eigen::Isometry3d>& F,
                  std::vector<double>& q) {
  const int n = c.n;
  F.resize(c.bodies());
  q.resize(size_t(n));
  const double pieces = double(edge_pieces(a, b, n, step));
  double len = 0.0;
  Eigen::Vector3d last;
  for (int64_t k = 0; k <= int64_t(pieces); ++k) {
    const double t = double(k) / pieces;
    for (int j = 0; j < n; ++j) q[j] = a[j] + t * (b[j] - a[j]);
    const Eigen::Vector3d p = tcp_point(c, q.data(), F.data());
    if (k) len += (p - last).norm();
    last = p;
  }
  return len;
}

}  // namespace armdb
