#include "kinematics.h"

#include <algorithm>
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

}  // namespace armdb
