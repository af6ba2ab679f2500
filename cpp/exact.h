// Exact checks on the real geometry with FCL: arm vs obstacles, self-collision, floor
// and the link-axis distances of the paper's Eq. (1) (clearances: certify.h). Meshes are FCL
// BVHModel<OBBRSS> objects (mesh.h), contact including containment.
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
  std::vector<std::shared_ptr<const Mesh>> mesh;   // kind MESH; null otherwise
  std::vector<double> margin;                      // meshes: every point within it is part of the obstacle
  void add(int kind, const Eigen::Isometry3d& pose, const Eigen::Vector3d& size);
  void add_mesh(std::shared_ptr<const Mesh> m, const Eigen::Isometry3d& pose, double margin = 0.0);
};

std::shared_ptr<fcl::CollisionGeometryd> make_shape(int kind, const Eigen::Vector3d& size);

// FCL's boolean test of two posed primitives: contact if either GJK solver finds one.
bool fcl_collide(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                 const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb);
double fcl_distance(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                    const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb);

// One posed body for contact tests: its FCL geometry, its mesh when it is one, and a
// margin (the points within it belong to the body too).
struct Solid {
  const fcl::CollisionGeometryd* shape;
  const Mesh* mesh;
  const Eigen::Isometry3d* pose;
  double margin = 0.0;
};
// Contact of two posed solids (primitives: fcl_collide; meshes: mesh_collide; with a
// margin: contact, or FCL's distance within it).
bool solids_collide(const Solid& a, const Solid& b);

struct ChainShapes {
  std::vector<std::shared_ptr<fcl::CollisionGeometryd>> shape;  // one per chain geom
  std::vector<std::pair<int, int>> self_pairs;                  // geometry pairs checked for self-collision
  // Default self pairs: geometries of bodies that are neither one body nor parent and child.
  explicit ChainShapes(const Chain& c);
};

// Per-thread scratch of the checks: body frames and geometry poses.
struct ChainData {
  std::vector<Eigen::Isometry3d> F, P;
};

// World poses of every geometry of the chain at q (into d.P; d.F holds the body frames).
void geom_poses(const Chain& c, const double* q, ChainData& d);
void geom_poses(const Chain& c, const double* q, std::vector<Eigen::Isometry3d>& out);

bool hits_obstacles(const Chain& c, const ChainShapes& cs, const Obstacles& obs, const double* q, ChainData& d);
bool hits_self(const Chain& c, const ChainShapes& cs, const double* q, ChainData& d);
double axis_distance_sum(const Chain& c, const Obstacles& obs, const double* q, ChainData& d);
// Per self pair, whether it is in contact at q (out: one byte per pair of `pairs`).
void pair_contacts(const Chain& c, const ChainShapes& cs, const std::vector<std::pair<int, int>>& pairs,
                   const double* q, ChainData& d, uint8_t* out);

}  // namespace armdb
