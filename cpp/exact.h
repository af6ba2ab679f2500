// Exact checks on the real geometry with FCL: arm vs obstacles, self-collision, floor
// and the link-axis distances of the paper's Eq. (1) (clearances: certify.h).
#pragma once
#include <fcl/geometry/collision_geometry.h>

#include <memory>
#include <vector>

#include "kinematics.h"

namespace armdb {

struct Obstacles {
  std::vector<int> kind;
  std::vector<Eigen::Isometry3d> pose;
  std::vector<Eigen::Vector3d> size;
  std::vector<double> bound;
  std::vector<std::shared_ptr<fcl::CollisionGeometryd>> shape;
  void add(int kind, const Eigen::Isometry3d& pose, const Eigen::Vector3d& size);
};

std::shared_ptr<fcl::CollisionGeometryd> make_shape(int kind, const Eigen::Vector3d& size);

// FCL's boolean test of two posed primitives: contact if either GJK solver finds one.
bool fcl_collide(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                 const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb);
double fcl_distance(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                    const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb);

struct ChainShapes {
  std::vector<std::shared_ptr<fcl::CollisionGeometryd>> shape;  // one per chain geom
  std::vector<std::pair<int, int>> self_pairs;                  // geoms of non-adjacent bodies
  explicit ChainShapes(const Chain& c);
};

// World poses of every geometry of the chain at q.
void geom_poses(const Chain& c, const double* q, std::vector<Eigen::Isometry3d>& out);

bool hits_obstacles(const Chain& c, const ChainShapes& cs, const Obstacles& obs, const double* q);
bool hits_self(const Chain& c, const ChainShapes& cs, const double* q);
double axis_distance_sum(const Chain& c, const Obstacles& obs, const double* q);

}  // namespace armdb
