#include "kinematics.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace armdb {

double bounding_radius(int kind, const Eigen::Vector3d& s) {
  switch (kind) {
    case SPHERE: return s[0];
    case BOX: return 0.5 * s.norm();
    default: return std::hypot(s[0], 0.5 * s[1]);
  }
}

void Chain::finalize() {
  body_geoms.assign(n + 1, {});
  for (size_t g = 0; g < geoms.size(); ++g) {
    geoms[g].bound = bounding_radius(geoms[g].kind, geoms[g].size);
    body_geoms[geoms[g].body].push_back(int(g));
  }
}

Eigen::Isometry3d Chain::step(const Eigen::Isometry3d& parent, int j, double q) const {
  return parent * origins[j] * Eigen::AngleAxisd(q, axes[j]);
}

void Chain::fk(const double* q, Eigen::Isometry3d* frames) const {
  frames[0] = Eigen::Isometry3d::Identity();
  for (int j = 0; j < n; ++j) frames[j + 1] = step(frames[j], j, q[j]);
}

namespace {

// e = p - TCP(q) and the TCP position Jacobian (3 x n): column j = a_j x (tcp - o_j).
void tcp_error(const Chain& c, const Eigen::Vector3d& p, const double* q, std::vector<Eigen::Isometry3d>& F,
               Eigen::Vector3d& e, Eigen::Matrix3Xd& J) {
  c.fk(q, F.data());
  const Eigen::Vector3d tcp = (F[c.n] * c.tool).translation();
  e = p - tcp;
  for (int j = 0; j < c.n; ++j)
    J.col(j) = (F[j + 1].linear() * c.axes[j]).cross(tcp - F[j + 1].translation());
}

}  // namespace

double position_ik(const Chain& c, const Eigen::Vector3d& p, const double* lo, const double* hi, double* q,
                   int iterations, double tol) {
  const int n = c.n;
  std::vector<Eigen::Isometry3d> F(n + 1);
  Eigen::Vector3d e, en;
  Eigen::Matrix3Xd J(3, n), Jn(3, n);
  std::vector<double> qn(n);
  tcp_error(c, p, q, F, e, J);
  double lam = 1e-2;
  const double stop = (0.01 * tol) * (0.01 * tol);
  for (int it = 0; it < iterations && e.squaredNorm() > stop; ++it) {
    const Eigen::Matrix3d A = J * J.transpose() + lam * lam * Eigen::Matrix3d::Identity();
    const Eigen::VectorXd dq = J.transpose() * A.ldlt().solve(e);
    for (int j = 0; j < n; ++j) qn[j] = std::clamp(q[j] + dq[j], lo[j], hi[j]);
    tcp_error(c, p, qn.data(), F, en, Jn);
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

}  // namespace armdb
