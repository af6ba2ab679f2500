#include "kinematics.h"

#include <cmath>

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

}  // namespace armdb
