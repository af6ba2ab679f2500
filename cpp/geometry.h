// Exact analytic tests of a posed primitive (sphere, box, cylinder, and the half-space
// PLANE: z <= 0 in its pose's frame) against an axis-aligned closed box, and voxel
// rasterization built on them.
#pragma once
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "kinematics.h"

namespace armdb {

// Contacts closer than this are reported (occupancy errs towards "meets").
constexpr double kTouchTol = 1e-9;

// Voxel ids: x-major (i * ny + j) * nz + k, or Morton order (the bits of i, j, k
// interleaved level by level, k's lowest; an axis of n voxels has ceil(log2 n) bits), in
// which a compact region's ids lie close together. Morton ids have gaps: size() counts
// ids, and index() tells which are voxels. armdb.grid.VoxelGrid computes the same ids.
struct VoxelGrid {
  Eigen::Vector3d origin;
  double edge;
  int shape[3];
  bool morton = false;
  std::vector<int64_t> spread[3];  // id(i, j, k) = spread[0][i] + spread[1][j] + spread[2][k]
  std::vector<int> pos[3];         // Morton: bit b of axis a sits at bit pos[a][b] of the id
  int64_t n_ids = 0;

  void finalize();
  int64_t size() const { return n_ids; }
  int64_t id(int i, int j, int k) const { return spread[0][i] + spread[1][j] + spread[2][k]; }
  // (i, j, k) of id v; false if v is not a voxel's id.
  bool index(int64_t v, int& i, int& j, int& k) const;
  Eigen::Vector3d lo(int i, int j, int k) const {
    return origin + edge * Eigen::Vector3d(i, j, k);
  }
};

struct AABB { Eigen::Vector3d lo, hi; };

// World bounds of a posed primitive (a half-space's are infinite, except along its normal
// when that is a world axis).
AABB world_aabb(int kind, const Eigen::Isometry3d& T, const Eigen::Vector3d& size);
// max over the solid primitive of n . (x - T.translation()), for any vector n (sphere,
// box, cylinder; the support function about the primitive's centre).
double half_extent(int kind, const Eigen::Matrix3d& R, const Eigen::Vector3d& size, const Eigen::Vector3d& n);
// The half-space of a PLANE pose: {x : normal . x <= offset}, normal unit.
inline Eigen::Vector3d plane_normal(const Eigen::Isometry3d& T) { return T.linear().col(2); }
inline double plane_offset(const Eigen::Isometry3d& T) { return T.linear().col(2).dot(T.translation()); }
bool sphere_meets_box(const Eigen::Vector3d& c, double r, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
bool obb_meets_box(const Eigen::Isometry3d& T, const Eigen::Vector3d& half, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
bool cylinder_meets_box(const Eigen::Isometry3d& T, double r, double len, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
bool meets_box(int kind, const Eigen::Isometry3d& T, const Eigen::Vector3d& size, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
bool contains_point(int kind, const Eigen::Isometry3d& T, const Eigen::Vector3d& size, const Eigen::Vector3d& x);
// Exact distance from a point to a posed primitive (0 inside).
double point_distance(int kind, const Eigen::Isometry3d& T, const Eigen::Vector3d& size, const Eigen::Vector3d& x);
// The same with x given in the primitive's own frame (l = T^-1 x).
double point_distance_local(int kind, const Eigen::Vector3d& size, const Eigen::Vector3d& l);
// Distance from the segment [a, b] to a posed primitive (exact: closed forms, and for a
// cylinder the root of the convex squared distance's derivative).
// T_inv: T's inverse when the caller has it (else computed here).
double segment_distance(int kind, const Eigen::Isometry3d& T, const Eigen::Vector3d& size,
                        const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Isometry3d* T_inv = nullptr);
double point_segment_distance(const Eigen::Vector3d& x, const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// The pose of a row-major 4x4 matrix (its last row ignored).
inline Eigen::Isometry3d pose_of(const double* m) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = m[r * 4 + c];
  return T;
}

// Append the ids of every voxel the posed primitive meets (closed boxes). A half-space
// meets the voxels of the grid on its side: the grid bounds it (it covers the arm's reach).
// cols (optional): per voxel column (i * shape[1] + j) the k range [cols[2c], cols[2c + 1]]
// to which the output is cropped (empty when the first exceeds the second).
void rasterize(int kind, const Eigen::Isometry3d& T, const Eigen::Vector3d& size, double bound,
               const VoxelGrid& g, std::vector<int64_t>& out, const int32_t* cols = nullptr);

}  // namespace armdb
