// Point clouds as obstacles: every point is the centre of a closed ball of one radius
// (the sensor's resolution). The points are kept in the cloud's own frame, sorted into a
// uniform grid of at most kCellsPerAxis^3 cells over their bounds; the cells answer contact
// and distance queries of posed solids (exact for primitives); rasterize_balls marks the
// voxels each ball meets.
#pragma once
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "geometry.h"

namespace armdb {

struct Mesh;

// A solid a cloud is tested against, posed in the cloud's frame by the caller: a primitive
// (kind, size) or a mesh (kind MESH).
struct SolidRef {
  int kind;
  Eigen::Vector3d size;
  const Mesh* mesh = nullptr;
  double bound = 0;   // every point of the solid lies within this of its pose's origin
};

// Append the ids of every voxel of g (closed boxes) some ball of radius r meets, about the
// count points P (x, y, z each) posed by T in the grid's frame; ids ascending. mark: scratch.
void rasterize_balls(const double* P, size_t count, const Eigen::Isometry3d& T, double r, const VoxelGrid& g,
                     std::vector<uint8_t>& mark, std::vector<int64_t>& out);

class PointCloud {
 public:
  static constexpr int kCellsPerAxis = 64;
  // Throws std::invalid_argument when empty or a point is not finite.
  explicit PointCloud(std::vector<Eigen::Vector3d> points);

  size_t size() const { return P_.size(); }
  const std::vector<Eigen::Vector3d>& points() const { return P_; }   // sorted by cell
  const Eigen::Vector3d& lo() const { return lo_; }                   // bounds of the centres
  const Eigen::Vector3d& hi() const { return hi_; }
  double radius() const { return radius_; }      // every centre within this of (lo + hi) / 2

  // Does a ball of radius r about some point meet the solid (closed sets; a closed mesh's
  // interior counts)? T: the solid's pose in the cloud's frame.
  bool meets(const SolidRef& s, const Eigen::Isometry3d& T, double r) const;
  // Smallest distance between the solid and a ball (0 at contact); exact for primitives,
  // FCL's sphere-triangle distance for meshes.
  double distance(const SolidRef& s, const Eigen::Isometry3d& T, double r) const;
  // Smallest distance between the segment [a, b] (cloud frame) and a ball (0 at contact).
  double segment_distance(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double r) const;
  // Smallest n . p over the centres (n in the cloud's frame).
  double lowest_along(const Eigen::Vector3d& n) const;
  // Do two clouds' balls meet? T: the other cloud's pose in this one's frame.
  bool meets_cloud(const PointCloud& other, const Eigen::Isometry3d& T, double r, double r_other) const;

 private:
  // Smallest f(p) - r over points p, visiting cells in shells around the box [lo, hi]
  // (cloud frame) that bounds where f's zero set lies: f(p) >= the distance of p from the
  // box, so a shell whose cells are all farther than the best so far ends the search.
  template <class F>
  double nearest(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double r, F f) const;
  void cell_of(const Eigen::Vector3d& p, int* c) const;
  int cell_index(int i, int j, int k) const { return (i * n_[1] + j) * n_[2] + k; }

  std::vector<Eigen::Vector3d> P_;
  Eigen::Vector3d lo_, hi_, c0_;
  double radius_ = 0, h_ = 1;
  int n_[3] = {1, 1, 1};
  std::vector<int> start_;   // points of cell c: P_[start_[c] .. start_[c + 1])
};

}  // namespace armdb
