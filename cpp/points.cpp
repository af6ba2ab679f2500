#include "points.h"

#include <fcl/geometry/shape/sphere.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "exact.h"
#include "mesh.h"

namespace armdb {

using Eigen::Isometry3d;
using Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();

PointCloud::PointCloud(std::vector<Vector3d> pts) {
  if (pts.empty()) throw std::invalid_argument("point cloud has no points");
  lo_ = Vector3d::Constant(kInf);
  hi_ = -lo_;
  for (const auto& p : pts) {
    if (!p.allFinite()) throw std::invalid_argument("point cloud has a point that is not finite");
    lo_ = lo_.cwiseMin(p);
    hi_ = hi_.cwiseMax(p);
  }
  const Vector3d mid = 0.5 * (lo_ + hi_);
  for (const auto& p : pts) radius_ = std::max(radius_, (p - mid).norm());
  // cells: cubes over the bounds, at most kCellsPerAxis along the longest side
  h_ = std::max((hi_ - lo_).maxCoeff() / kCellsPerAxis, 1e-6);
  c0_ = lo_;
  for (int a = 0; a < 3; ++a) n_[a] = std::clamp(int(std::floor((hi_[a] - lo_[a]) / h_)) + 1, 1, kCellsPerAxis);
  const int nc = n_[0] * n_[1] * n_[2];
  std::vector<int> cell(pts.size()), count(nc + 1, 0);
  for (size_t i = 0; i < pts.size(); ++i) {
    int c[3];
    cell_of(pts[i], c);
    cell[i] = cell_index(c[0], c[1], c[2]);
    ++count[cell[i] + 1];
  }
  for (int c = 0; c < nc; ++c) count[c + 1] += count[c];
  start_ = count;
  P_.resize(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) P_[count[cell[i]]++] = pts[i];
}

void PointCloud::cell_of(const Vector3d& p, int* c) const {
  for (int a = 0; a < 3; ++a) c[a] = std::clamp(int(std::floor((p[a] - c0_[a]) / h_)), 0, n_[a] - 1);
}

template <class F>
double PointCloud::nearest(const Vector3d& lo, const Vector3d& hi, double r, F f) const {
  // cell ranges of the box, unclipped (cells outside the grid hold no points)
  auto cell = [&](double x, int a) { return int(std::clamp(std::floor((x - c0_[a]) / h_), -1e8, 1e8)); };
  int a0[3], a1[3], s0 = 0;
  for (int a = 0; a < 3; ++a) {
    a0[a] = cell(lo[a], a);
    a1[a] = cell(hi[a], a);
    s0 = std::max({s0, a0[a] - (n_[a] - 1), -a1[a]});   // shells nearer than s0 hold no cell
  }
  double best = kInf;
  auto visit = [&](int i, int j, int k) {
    const int c = cell_index(i, j, k);
    for (int q = start_[c]; q < start_[c + 1]; ++q) best = std::min(best, f(P_[q]));
    return best <= 0;
  };
  for (int s = s0;; ++s) {
    // a point of a cell s cells away from the box's cells is at least (s - 1) h from the box
    if (s >= 1 && (s - 1) * h_ - r >= best) break;
    int b0[3], b1[3];
    bool covers = true;
    for (int a = 0; a < 3; ++a) {
      b0[a] = std::max(0, a0[a] - s);
      b1[a] = std::min(n_[a] - 1, a1[a] + s);
      covers &= a0[a] - s <= 0 && a1[a] + s >= n_[a] - 1;
    }
    for (int i = b0[0]; i <= b1[0]; ++i)
      for (int j = b0[1]; j <= b1[1]; ++j) {
        if (s == 0 || i == a0[0] - s || i == a1[0] + s || j == a0[1] - s || j == a1[1] + s) {
          for (int k = b0[2]; k <= b1[2]; ++k)
            if (visit(i, j, k)) return 0.0;
          continue;
        }
        const int klo = a0[2] - s, khi = a1[2] + s;   // inside the ring in i and j: its two z faces
        if (klo >= 0 && klo < n_[2] && visit(i, j, klo)) return 0.0;
        if (khi != klo && khi >= 0 && khi < n_[2] && visit(i, j, khi)) return 0.0;
      }
    if (covers) break;   // every cell visited
  }
  return best;
}

namespace {

AABB solid_aabb(const SolidRef& s, const Isometry3d& T) {
  if (s.kind != MESH) return world_aabb(s.kind, T, s.size);
  const Vector3d c = T * (0.5 * (s.mesh->lo + s.mesh->hi));
  const Vector3d e = T.linear().cwiseAbs() * (0.5 * (s.mesh->hi - s.mesh->lo));
  return {c - e, c + e};
}

Isometry3d at(const Vector3d& p) {
  Isometry3d T = Isometry3d::Identity();
  T.translation() = p;
  return T;
}

}  // namespace

bool PointCloud::meets(const SolidRef& s, const Isometry3d& T, double r) const {
  if (s.kind == PLANE) return lowest_along(plane_normal(T)) - r <= plane_offset(T) + kTouchTol;
  const AABB bb = solid_aabb(s, T);
  const double grow = r + kTouchTol;
  int c0[3], c1[3];
  cell_of(bb.lo - Vector3d::Constant(grow), c0);
  cell_of(bb.hi + Vector3d::Constant(grow), c1);
  for (int a = 0; a < 3; ++a)
    if (bb.lo[a] - grow > hi_[a] || bb.hi[a] + grow < lo_[a]) return false;
  fcl::Sphered ball(r);
  for (int i = c0[0]; i <= c1[0]; ++i)
    for (int j = c0[1]; j <= c1[1]; ++j)
      for (int k = c0[2]; k <= c1[2]; ++k) {
        const int c = cell_index(i, j, k);
        for (int q = start_[c]; q < start_[c + 1]; ++q) {
          const Vector3d& p = P_[q];
          if ((p.array() < bb.lo.array() - grow).any() || (p.array() > bb.hi.array() + grow).any()) continue;
          if (s.kind != MESH ? point_distance(s.kind, T, s.size, p) <= grow
                             : mesh_collide(*s.mesh, T, &ball, at(p), p, nullptr))
            return true;
        }
      }
  return false;
}

double PointCloud::distance(const SolidRef& s, const Isometry3d& T, double r) const {
  if (s.kind == PLANE) return std::max(0.0, lowest_along(plane_normal(T)) - r - plane_offset(T));
  const AABB bb = solid_aabb(s, T);
  if (s.kind != MESH)
    return nearest(bb.lo, bb.hi, r, [&](const Vector3d& p) { return point_distance(s.kind, T, s.size, p) - r; });
  fcl::Sphered ball(r);
  return nearest(bb.lo, bb.hi, r, [&](const Vector3d& p) {
    if (mesh_collide(*s.mesh, T, &ball, at(p), p, nullptr)) return 0.0;
    return fcl_distance(s.mesh->bvh.get(), T, &ball, at(p));
  });
}

double PointCloud::segment_distance(const Vector3d& a, const Vector3d& b, double r) const {
  const double d = nearest(a.cwiseMin(b), a.cwiseMax(b), r,
                           [&](const Vector3d& p) { return point_segment_distance(p, a, b) - r; });
  return std::max(0.0, d);
}

double PointCloud::lowest_along(const Vector3d& n) const {
  double z = kInf;
  for (const auto& p : P_) z = std::min(z, n.dot(p));
  return z;
}

bool PointCloud::meets_cloud(const PointCloud& other, const Isometry3d& T, double r, double r_other) const {
  SolidRef ball{SPHERE, Vector3d(r_other, 0, 0)};
  for (const auto& p : other.points())
    if (meets(ball, at(T * p), r)) return true;
  return false;
}

namespace {

// floor of x in [-1, 2^31) without a libm call (the baseline ISA has no SSE4.1 rounding)
inline int floor_int(double x) {
  const int i = int(x);
  return i - (x < i);
}

// The marks of a region of n[0] x n[1] x n[2] voxels, padded by one voxel on every side so
// that a small ball's neighbours need no bounds test: voxel (i, j, k), each from -1 to n.
struct Marks {
  int n[3];
  int64_t sx, sy;
  std::vector<uint8_t>& m;
  int64_t at(int i, int j, int k) const { return (i + 1) * sx + (j + 1) * sy + (k + 1); }
};

// A ball of radius re < 0.5 (voxel units) about x meets its own voxel and, along each axis,
// at most the neighbour across the nearer face; the neighbours across one, two or three of
// those faces are met when the squared distances add up to at most re^2. Branch-free: all
// eight are written (points outside the padded region are skipped).
inline void mark_small_ball(const Vector3d& x, double re2, Marks& M) {
  int c[3];
  double d2[3];
  int64_t off[3];
  const int64_t stride[3] = {M.sx, M.sy, 1};
  for (int a = 0; a < 3; ++a) {
    if (!(x[a] >= -1 && x[a] < M.n[a] + 1)) return;   // outside the padded region
    c[a] = floor_int(x[a]);
    const double f = x[a] - c[a];
    const bool low = f < 0.5;
    const double d = low ? f : 1 - f;
    d2[a] = d * d;
    const bool edge = low ? c[a] > -1 : c[a] < M.n[a];   // the neighbour lies in the padded region
    off[a] = edge ? (low ? -stride[a] : stride[a]) : 0;
  }
  uint8_t* m = M.m.data() + M.at(c[0], c[1], c[2]);
  m[0] = 1;
  m[off[0]] |= d2[0] <= re2;
  m[off[1]] |= d2[1] <= re2;
  m[off[2]] |= d2[2] <= re2;
  m[off[0] + off[1]] |= d2[0] + d2[1] <= re2;
  m[off[0] + off[2]] |= d2[0] + d2[2] <= re2;
  m[off[1] + off[2]] |= d2[1] + d2[2] <= re2;
  m[off[0] + off[1] + off[2]] |= d2[0] + d2[1] + d2[2] <= re2;
}

// Any radius: the box of voxels about the ball, each tested by its distance.
void mark_ball(const Vector3d& x, double re, Marks& M) {
  int lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max(0, int(std::floor(x[a] - re)));
    hi[a] = std::min(M.n[a] - 1, int(std::floor(x[a] + re)));
    if (lo[a] > hi[a]) return;
  }
  auto dd = [&](int a, int c) {   // distance along axis a from x to voxel c
    const double d = std::max(0.0, std::max(c - x[a], x[a] - c - 1));
    return d * d;
  };
  const double re2 = re * re;
  for (int i = lo[0]; i <= hi[0]; ++i)
    for (int j = lo[1]; j <= hi[1]; ++j) {
      const double dij = dd(0, i) + dd(1, j);
      if (dij > re2) continue;
      for (int k = lo[2]; k <= hi[2]; ++k)
        if (dij + dd(2, k) <= re2) M.m[M.at(i, j, k)] = 1;
    }
}

}  // namespace

void rasterize_balls(const double* P, size_t count, const Isometry3d& T, double r, const VoxelGrid& g,
                     std::vector<uint8_t>& mark, std::vector<int64_t>& out) {
  if (!count) return;
  Vector3d plo = Vector3d::Constant(kInf), phi = -plo;
  for (size_t q = 0; q < count; ++q) {
    const Vector3d p(P[3 * q], P[3 * q + 1], P[3 * q + 2]);
    if (!p.allFinite()) throw std::invalid_argument("a point is not finite");
    plo = plo.cwiseMin(p);
    phi = phi.cwiseMax(p);
  }
  // the region of the grid the balls can meet: the posed bounds, grown by r
  const Vector3d c = T * (0.5 * (plo + phi)), e = T.linear().cwiseAbs() * (0.5 * (phi - plo));
  const double grow = r + kTouchTol, e_v = g.edge;
  int r0[3], n[3];   // the region: voxels r0 .. r0 + n - 1
  for (int a = 0; a < 3; ++a) {
    r0[a] = std::max(0, int(std::floor((c[a] - e[a] - grow - g.origin[a]) / e_v)));
    const int r1 = std::min(g.shape[a] - 1, int(std::floor((c[a] + e[a] + grow - g.origin[a]) / e_v)));
    if (r0[a] > r1) return;
    n[a] = r1 - r0[a] + 1;
  }
  mark.assign(size_t(n[0] + 2) * (n[1] + 2) * (n[2] + 2), 0);
  Marks M{{n[0], n[1], n[2]}, int64_t(n[1] + 2) * (n[2] + 2), n[2] + 2, mark};
  // in voxel units of the region: a ball of radius re about x meets voxel c of an axis at
  // distance max(0, c - x, x - c - 1) along it
  const double inv = 1.0 / e_v, re = grow * inv;
  const Vector3d o = g.origin + e_v * Vector3d(r0[0], r0[1], r0[2]);
  const Eigen::Matrix3d R = T.linear() * inv;
  const Vector3d t = (T.translation() - o) * inv;
  for (size_t q = 0; q < count; ++q) {
    const Vector3d x = R * Vector3d(P[3 * q], P[3 * q + 1], P[3 * q + 2]) + t;
    if (re < 0.5) {
      mark_small_ball(x, re * re, M);
    } else {
      mark_ball(x, re, M);
    }
  }
  const size_t first = out.size();
  for (int i = 0; i < n[0]; ++i)
    for (int j = 0; j < n[1]; ++j) {
      const uint8_t* row = mark.data() + M.at(i, j, 0);
      const int64_t base = g.id(r0[0] + i, r0[1] + j, 0);
      for (int k = 0; k < n[2]; ++k)
        if (row[k]) out.push_back(base + g.spread[2][r0[2] + k]);
    }
  if (g.morton) std::sort(out.begin() + first, out.end());
}

}  // namespace armdb
