#include "geometry.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace armdb {

using Eigen::Vector3d;

AABB world_aabb(int kind, const Eigen::Isometry3d& T, const Vector3d& s) {
  const Vector3d c = T.translation();
  Vector3d e;
  if (kind == SPHERE) {
    e.setConstant(s[0]);
  } else if (kind == BOX) {
    e = T.linear().cwiseAbs() * (0.5 * s);
  } else if (kind == PLANE) {
    constexpr double inf = std::numeric_limits<double>::infinity();
    AABB bb{Vector3d::Constant(-inf), Vector3d::Constant(inf)};
    const Vector3d n = plane_normal(T);
    for (int i = 0; i < 3; ++i)   // a normal along a world axis bounds that axis
      if (std::abs(n[i]) == 1.0) (n[i] > 0 ? bb.hi[i] : bb.lo[i]) = c[i];
    return bb;
  } else {
    const Vector3d a = T.linear().col(2);
    for (int i = 0; i < 3; ++i)
      e[i] = 0.5 * s[1] * std::abs(a[i]) + s[0] * std::sqrt(std::max(0.0, 1.0 - a[i] * a[i]));
  }
  return {c - e, c + e};
}

double half_extent(int kind, const Eigen::Matrix3d& R, const Vector3d& s, const Vector3d& n) {
  const Vector3d l = R.transpose() * n;
  switch (kind) {
    case SPHERE: return s[0] * n.norm();
    case BOX: return 0.5 * (s[0] * std::abs(l[0]) + s[1] * std::abs(l[1]) + s[2] * std::abs(l[2]));
    default: return 0.5 * s[1] * std::abs(l[2]) + s[0] * std::hypot(l[0], l[1]);
  }
}

bool sphere_meets_box(const Vector3d& c, double r, const Vector3d& lo, const Vector3d& hi) {
  const Vector3d d = (c.cwiseMax(lo).cwiseMin(hi) - c);
  const double rr = r + kTouchTol;
  return d.squaredNorm() <= rr * rr;
}

bool obb_meets_box(const Eigen::Isometry3d& T, const Vector3d& e, const Vector3d& lo, const Vector3d& hi) {
  // Separating axis theorem: 3 + 3 face normals, 9 edge cross products.
  const Vector3d bc = 0.5 * (lo + hi), be = 0.5 * (hi - lo);
  const Eigen::Matrix3d R = T.linear();           // columns: box axes in world
  const Vector3d t = T.translation() - bc;
  const Eigen::Matrix3d AR = R.cwiseAbs();
  for (int i = 0; i < 3; ++i)   // world axes
    if (std::abs(t[i]) > be[i] + AR.row(i).dot(e) + kTouchTol) return false;
  for (int j = 0; j < 3; ++j)   // obb axes
    if (std::abs(R.col(j).dot(t)) > AR.col(j).dot(be) + e[j] + kTouchTol) return false;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      Vector3d ax = Vector3d::Unit(i).cross(R.col(j));
      const double n = ax.norm();
      if (n < 1e-12) continue;  // parallel edges: covered by face axes
      ax /= n;
      const double rA = be.dot(ax.cwiseAbs());
      double rB = 0;
      for (int k = 0; k < 3; ++k) rB += e[k] * std::abs(R.col(k).dot(ax));
      if (std::abs(t.dot(ax)) > rA + rB + kTouchTol) return false;
    }
  }
  return true;
}

namespace {
double cross2(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}
double point_seg2(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double L = ab.squaredNorm();
  double t = L > 0 ? (p - a).dot(ab) / L : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  return (a + t * ab - p).norm();
}
}  // namespace

bool cylinder_meets_box(const Eigen::Isometry3d& T, double r, double len, const Vector3d& lo, const Vector3d& hi) {
  // The cylinder meets the box iff the part of the box inside the cylinder's slab
  // (|a.(x - p)| <= len/2), projected on the plane normal to the axis, comes within r of
  // the axis. That part is a convex polytope whose vertices are the box corners inside the
  // slab and the crossings of box edges with the slab planes; its projection is their hull.
  const Vector3d p = T.translation(), a = T.linear().col(2);
  const Vector3d u = T.linear().col(0), w = T.linear().col(1);
  const double h = 0.5 * len + kTouchTol;
  Vector3d v[8];
  double s[8];
  for (int c = 0; c < 8; ++c) {
    v[c] = Vector3d((c & 1) ? hi[0] : lo[0], (c & 2) ? hi[1] : lo[1], (c & 4) ? hi[2] : lo[2]) - p;
    s[c] = a.dot(v[c]);
  }
  Eigen::Vector2d pts[32];
  int np = 0;
  for (int c = 0; c < 8; ++c)
    if (s[c] >= -h && s[c] <= h) pts[np++] = {u.dot(v[c]), w.dot(v[c])};
  for (int c = 0; c < 8; ++c) {
    for (int bit = 1; bit < 8; bit <<= 1) {
      if (c & bit) continue;
      const int d = c | bit;
      for (double plane : {-h, h}) {
        if ((s[c] - plane) * (s[d] - plane) < 0) {
          const double t = (plane - s[c]) / (s[d] - s[c]);
          const Vector3d x = v[c] + t * (v[d] - v[c]);
          pts[np++] = {u.dot(x), w.dot(x)};
        }
      }
    }
  }
  if (np == 0) return false;
  const double rr = r + kTouchTol;
  for (int i = 0; i < np; ++i)
    if (pts[i].squaredNorm() <= rr * rr) return true;
  // Convex hull (monotone chain), then: origin inside, or an edge within r.
  std::sort(pts, pts + np, [](const Eigen::Vector2d& A, const Eigen::Vector2d& B) {
    return A.x() < B.x() || (A.x() == B.x() && A.y() < B.y());
  });
  Eigen::Vector2d hull[64];
  int k = 0;
  for (int i = 0; i < np; ++i) {
    while (k >= 2 && cross2(hull[k - 2], hull[k - 1], pts[i]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (int i = np - 2, t = k + 1; i >= 0; --i) {
    while (k >= t && cross2(hull[k - 2], hull[k - 1], pts[i]) <= 0) --k;
    hull[k++] = pts[i];
  }
  const int m = std::max(1, k - 1);
  const Eigen::Vector2d o(0, 0);
  if (m >= 3) {
    bool inside = true;
    for (int i = 0; i < m && inside; ++i) inside = cross2(hull[i], hull[(i + 1) % m], o) >= 0;
    if (inside) return true;
  }
  for (int i = 0; i < m; ++i)
    if (point_seg2(o, hull[i], hull[(i + 1) % m]) <= rr) return true;
  return false;
}

bool meets_box(int kind, const Eigen::Isometry3d& T, const Vector3d& s, const Vector3d& lo, const Vector3d& hi) {
  switch (kind) {
    case SPHERE: return sphere_meets_box(T.translation(), s[0], lo, hi);
    case BOX: return obb_meets_box(T, 0.5 * s, lo, hi);
    case PLANE: {   // the box's lowest point along the normal
      const Vector3d n = plane_normal(T);
      return n.dot(0.5 * (lo + hi)) - 0.5 * (hi - lo).dot(n.cwiseAbs()) <= plane_offset(T) + kTouchTol;
    }
    default: return cylinder_meets_box(T, s[0], s[1], lo, hi);
  }
}

bool contains_point(int kind, const Eigen::Isometry3d& T, const Vector3d& s, const Vector3d& x) {
  const Vector3d l = T.inverse() * x;
  switch (kind) {
    case SPHERE: return l.squaredNorm() <= s[0] * s[0];
    case BOX: return (l.cwiseAbs() - 0.5 * s).maxCoeff() <= 0;
    case PLANE: return l.z() <= 0;
    default: return std::abs(l.z()) <= 0.5 * s[1] && l.head<2>().squaredNorm() <= s[0] * s[0];
  }
}

double point_distance(int kind, const Eigen::Isometry3d& T, const Vector3d& s, const Vector3d& x) {
  return point_distance_local(kind, s, T.inverse() * x);
}

double point_distance_local(int kind, const Vector3d& s, const Vector3d& l) {
  switch (kind) {
    case SPHERE: return std::max(0.0, l.norm() - s[0]);
    case BOX: return (l.cwiseAbs() - 0.5 * s).cwiseMax(0.0).norm();
    case PLANE: return std::max(0.0, l.z());
    default: {
      const double dr = std::max(0.0, l.head<2>().norm() - s[0]);
      const double dz = std::max(0.0, std::abs(l.z()) - 0.5 * s[1]);
      return std::sqrt(dr * dr + dz * dz);   // not std::hypot: its overflow care is slow, and these are metres
    }
  }
}

namespace {

// Distance from the segment la + t d, t in [0, 1], to the box |x_k| <= h_k (box frame):
// the squared distance is convex and quadratic between the t where a coordinate crosses a
// face plane, so each piece's minimum is closed-form.
double segment_box_distance(const Vector3d& la, const Vector3d& d, const Vector3d& h) {
  double cut[8] = {0.0, 1.0};
  int nc = 2;
  for (int k = 0; k < 3; ++k) {
    if (d[k] == 0.0) continue;
    for (double side : {-h[k], h[k]}) {
      const double t = (side - la[k]) / d[k];
      if (t > 0.0 && t < 1.0) cut[nc++] = t;
    }
  }
  std::sort(cut, cut + nc);
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i + 1 < nc; ++i) {
    const double t0 = cut[i], t1 = cut[i + 1], tm = 0.5 * (t0 + t1);
    double A = 0.0, B = 0.0, C = 0.0;          // g(t) = A t^2 + B t + C on [t0, t1]
    for (int k = 0; k < 3; ++k) {
      const double x = la[k] + tm * d[k];
      if (std::abs(x) <= h[k]) continue;
      const double c = la[k] - (x > 0 ? h[k] : -h[k]);
      A += d[k] * d[k], B += 2 * c * d[k], C += c * c;
    }
    auto g = [&](double t) { return (A * t + B) * t + C; };
    double m = std::min(g(t0), g(t1));
    if (A > 0) {
      const double t = -B / (2 * A);
      if (t > t0 && t < t1) m = std::min(m, g(t));
    }
    best = std::min(best, m);
  }
  return std::sqrt(std::max(best, 0.0));
}

// Distance from the segment la + t d, t in [0, 1], to the solid cylinder rho <= R, |z| <= h
// (its frame). The squared distance g is convex and C1 along the segment, g'(t) / 2 =
// d . (p(t) - c(p(t))) with c the cylinder's closest point, so its minimum is an end or the
// root of g', found by regula falsi (Illinois), which keeps the root bracketed.
double segment_cylinder_distance(const Vector3d& la, const Vector3d& d, double R, double h) {
  auto gap = [&](double t) {                 // p(t) - c(p(t))
    const Vector3d p = la + t * d;
    const double rho = std::sqrt(p.x() * p.x() + p.y() * p.y());
    Vector3d c(p.x(), p.y(), std::clamp(p.z(), -h, h));
    if (rho > R) c.head<2>() *= R / rho;
    return Vector3d(p - c);
  };
  Vector3d ga = gap(0.0), gb = gap(1.0);
  double a = 0.0, b = 1.0, Da = d.dot(ga), Db = d.dot(gb);
  if (Da >= 0) return ga.norm();
  if (Db <= 0) return gb.norm();
  double best = std::min(ga.norm(), gb.norm()), t_prev = -1.0;
  int side = 0;
  for (int it = 0; it < 200; ++it) {
    const double t = std::clamp((a * Db - b * Da) / (Db - Da), a, b);
    const Vector3d gt = gap(t);
    const double Dt = d.dot(gt);
    best = std::min(best, gt.norm());
    if (Dt == 0.0 || best == 0.0 || std::abs(t - t_prev) < 1e-15) break;
    t_prev = t;
    if (Dt > 0) {
      b = t, Db = Dt;
      if (side == 1) Da *= 0.5;
      side = 1;
    } else {
      a = t, Da = Dt;
      if (side == -1) Db *= 0.5;
      side = -1;
    }
    if (b - a < 1e-15) break;
  }
  return best;
}

}  // namespace

double segment_distance(int kind, const Eigen::Isometry3d& T, const Vector3d& s, const Vector3d& a, const Vector3d& b,
                        const Eigen::Isometry3d* T_inv) {
  if (kind == SPHERE) return std::max(0.0, point_segment_distance(T.translation(), a, b) - s[0]);
  if (kind == PLANE) return std::min(point_distance(PLANE, T, s, a), point_distance(PLANE, T, s, b));
  // in the primitive's frame, so each evaluation is a few flops
  const Eigen::Isometry3d Ti = T_inv ? *T_inv : T.inverse();
  const Vector3d la = Ti * a, lb = Ti * b;
  if (kind == BOX) return segment_box_distance(la, lb - la, 0.5 * s);
  return segment_cylinder_distance(la, lb - la, s[0], 0.5 * s[1]);
}

double point_segment_distance(const Vector3d& x, const Vector3d& a, const Vector3d& b) {
  const Vector3d ab = b - a;
  const double L = ab.squaredNorm();
  const double t = L > 0 ? std::clamp((x - a).dot(ab) / L, 0.0, 1.0) : 0.0;
  return (a + t * ab - x).norm();
}

namespace {

// The voxels of a column that a box meets: the separating-axis conditions are linear in
// the voxel index k, so each axis bounds k to an interval. Returns false when empty.
struct BoxAxes {
  Vector3d ax[15];
  double r[15];
  int n = 0;
  BoxAxes(const Eigen::Isometry3d& T, const Vector3d& size, double edge) {
    const Eigen::Matrix3d R = T.linear();
    const Vector3d e = 0.5 * size, be = Vector3d::Constant(0.5 * edge);
    auto add = [&](const Vector3d& a) {
      double rb = 0;
      for (int k = 0; k < 3; ++k) rb += e[k] * std::abs(R.col(k).dot(a));
      ax[n] = a;
      r[n++] = be.dot(a.cwiseAbs()) + rb + kTouchTol;   // the same inequalities as obb_meets_box
    };
    for (int i = 0; i < 3; ++i) add(Vector3d::Unit(i));
    for (int j = 0; j < 3; ++j) add(R.col(j));
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        Vector3d a = Vector3d::Unit(i).cross(R.col(j));
        const double nn = a.norm();
        if (nn > 1e-9) add(a / nn);
      }
  }
  bool range(const Vector3d& t0, double edge, double& lo, double& hi) const {
    lo = -1e18; hi = 1e18;
    for (int m = 0; m < n; ++m) {
      const double d = t0.dot(ax[m]), az = ax[m].z() * edge;
      if (std::abs(az) < 1e-15) {
        if (std::abs(d) > r[m]) return false;
        continue;
      }
      double a = (d - r[m]) / az, b = (d + r[m]) / az;
      if (a > b) std::swap(a, b);
      lo = std::max(lo, a);
      hi = std::min(hi, b);
      if (lo > hi) return false;
    }
    return true;
  }
};

}  // namespace

namespace {

// The voxels of the half-space n . x <= d: per column, the voxel's lowest point along n,
// n . centre - e/2 |n|_1, is linear in k, so each column's run is an interval of k.
void crop(const int32_t* cols, const VoxelGrid& g, int i, int j, int& k0, int& k1) {
  const int32_t* r = cols + 2 * (int64_t(i) * g.shape[1] + j);
  k0 = std::max<int>(k0, r[0]);
  k1 = std::min<int>(k1, r[1]);
}

void rasterize_halfspace(const Eigen::Isometry3d& T, const VoxelGrid& g, std::vector<int64_t>& out,
                         const int32_t* cols) {
  const Vector3d n = plane_normal(T);
  const double e = g.edge, rhs0 = plane_offset(T) + kTouchTol + 0.5 * e * n.cwiseAbs().sum();
  for (int i = 0; i < g.shape[0]; ++i)
    for (int j = 0; j < g.shape[1]; ++j) {
      const Vector3d c0 = g.lo(i, j, 0) + Vector3d::Constant(0.5 * e);   // centre of voxel k = 0
      const double rhs = rhs0 - n.dot(c0);                              // need n_z e k <= rhs
      int k0 = 0, k1 = g.shape[2] - 1;
      if (std::abs(n.z()) < 1e-15) {
        if (rhs < 0) continue;
      } else if (n.z() > 0) {
        k1 = int(std::min<double>(k1, std::floor(rhs / (n.z() * e))));
      } else {
        k0 = int(std::max<double>(k0, std::ceil(rhs / (n.z() * e))));
      }
      if (cols) crop(cols, g, i, j, k0, k1);
      const int64_t base = g.id(i, j, 0);
      for (int k = k0; k <= k1; ++k) out.push_back(base + g.spread[2][k]);
    }
}

}  // namespace

void rasterize(int kind, const Eigen::Isometry3d& T, const Vector3d& s, double bound,
               const VoxelGrid& g, std::vector<int64_t>& out, const int32_t* cols) {
  if (kind == PLANE) return rasterize_halfspace(T, g, out, cols);
  const AABB bb = world_aabb(kind, T, s);
  int lo[3], hi[3];
  for (int i = 0; i < 3; ++i) {
    // closed boxes: a face exactly on the geometry's extreme still counts
    lo[i] = std::max(0, int(std::floor((bb.lo[i] - kTouchTol - g.origin[i]) / g.edge)));
    hi[i] = std::min(g.shape[i] - 1, int(std::floor((bb.hi[i] + kTouchTol - g.origin[i]) / g.edge)));
    if (lo[i] > hi[i]) return;
  }
  // The primitive is convex, so along a column of voxels the ones it meets are consecutive:
  // bound the run cheaply, find its first and last voxel exactly, everything between is met.
  const Vector3d c = T.translation();
  const double hd = 0.5 * std::sqrt(3.0) * g.edge, reach = bound + hd + kTouchTol;
  const Vector3d E = Vector3d::Constant(g.edge);
  auto meets = [&](int i, int j, int k) {
    const Vector3d vlo = g.lo(i, j, k);
    if ((vlo + 0.5 * E - c).squaredNorm() > reach * reach) return false;
    return meets_box(kind, T, s, vlo, vlo + E);
  };
  const BoxAxes* axes = nullptr;
  BoxAxes box_axes = kind == BOX ? BoxAxes(T, s, g.edge) : BoxAxes(Eigen::Isometry3d::Identity(), Vector3d::Zero(), 0);
  if (kind == BOX) axes = &box_axes;
  for (int i = lo[0]; i <= hi[0]; ++i)
    for (int j = lo[1]; j <= hi[1]; ++j) {
      int k0 = lo[2], k1 = hi[2];
      if (cols) {
        crop(cols, g, i, j, k0, k1);
        if (k0 > k1) continue;
      }
      const Vector3d c0 = g.lo(i, j, 0) + 0.5 * E;   // centre of the column's voxel k = 0
      if (axes) {
        double a, b;
        if (!axes->range(c - c0, g.edge, a, b)) continue;
        k0 = std::max(k0, int(std::ceil(a)));
        k1 = std::min(k1, int(std::floor(b)));
        const int64_t base = g.id(i, j, 0);
        for (int k = k0; k <= k1; ++k) out.push_back(base + g.spread[2][k]);
        continue;
      } else if (kind == SPHERE) {
        const double dx = std::max(0.0, std::abs(c.x() - c0.x()) - 0.5 * g.edge);
        const double dy = std::max(0.0, std::abs(c.y() - c0.y()) - 0.5 * g.edge);
        const double rr = s[0] + kTouchTol, h2 = rr * rr - dx * dx - dy * dy;
        if (h2 < 0) continue;
        const double h = std::sqrt(h2) + 0.5 * g.edge;   // |cz - vz| <= h
        k0 = std::max(k0, int(std::ceil((c.z() - h - c0.z()) / g.edge)) - 1);
        k1 = std::min(k1, int(std::floor((c.z() + h - c0.z()) / g.edge)) + 1);
      }
      while (k0 <= k1 && !meets(i, j, k0)) ++k0;
      if (k0 > k1) continue;
      while (k1 > k0 && !meets(i, j, k1)) --k1;
      const int64_t base = g.id(i, j, 0);
      for (int k = k0; k <= k1; ++k) out.push_back(base + g.spread[2][k]);
    }
}

void VoxelGrid::finalize() {
  for (int a = 0; a < 3; ++a) {
    spread[a].assign(shape[a], 0);
    pos[a].clear();
  }
  if (!morton) {
    for (int a = 0; a < 3; ++a) {
      int64_t stride = 1;
      for (int b = a + 1; b < 3; ++b) stride *= shape[b];
      for (int x = 0; x < shape[a]; ++x) spread[a][x] = x * stride;
    }
    n_ids = int64_t(shape[0]) * shape[1] * shape[2];
    return;
  }
  int bits[3], p = 0, top = 0;
  for (int a = 0; a < 3; ++a) {
    bits[a] = 0;
    while ((int64_t(1) << bits[a]) < shape[a]) ++bits[a];
    top = std::max(top, bits[a]);
  }
  for (int b = 0; b < top; ++b)
    for (int a = 2; a >= 0; --a)
      if (b < bits[a]) pos[a].push_back(p++);
  for (int a = 0; a < 3; ++a)
    for (int x = 0; x < shape[a]; ++x)
      for (int b = 0; b < bits[a]; ++b)
        if ((x >> b) & 1) spread[a][x] |= int64_t(1) << pos[a][b];
  n_ids = int64_t(1) << p;
}

bool VoxelGrid::index(int64_t v, int& i, int& j, int& k) const {
  if (v < 0 || v >= n_ids) return false;
  int x[3];
  if (!morton) {
    x[2] = int(v % shape[2]);
    x[1] = int(v / shape[2] % shape[1]);
    x[0] = int(v / (int64_t(shape[1]) * shape[2]));
  } else {
    for (int a = 0; a < 3; ++a) {
      x[a] = 0;
      for (size_t b = 0; b < pos[a].size(); ++b) x[a] |= int((v >> pos[a][b]) & 1) << b;
      if (x[a] >= shape[a]) return false;
    }
  }
  i = x[0], j = x[1], k = x[2];
  return true;
}

}  // namespace armdb
