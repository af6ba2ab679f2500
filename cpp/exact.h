// Exact checks on the real geometry with FCL: arm vs obstacles, self-collision, floor
// and the link-axis distances of the paper's Eq. (1) (clearances: certify.h). Meshes are FCL
// BVHModel<OBBRSS> objects (mesh.h), contact including containment.
#pragma once
#include <fcl/geometry/collision_geometry.h>

#include <limits>
#include <memory>
#include <vector>

#include "kinematics.h"

namespace armdb {

class PointCloud;  // points.h

// Obstacles of a scene. Kinds: primitives (SPHERE, BOX, CYLINDER: FCL shapes), MESH (FCL BVH,
// containment by mesh.h), PLANE (the half-space z <= 0 of its pose; an fcl::Halfspace is
// held, but contact and distance are analytic: FCL 0.7 has no half-space distance) and
// POINTS (balls of radius size[0] about the points of a PointCloud in the pose's frame;
// no FCL geometry: contact and distance by the cloud's cells, points.h).
struct Obstacles {
  std::vector<int> kind;
  std::vector<Eigen::Isometry3d> pose;
  std::vector<Eigen::Isometry3d> inv;              // pose's inverses (made by add*)
  std::vector<Eigen::Vector3d> size;
  std::vector<double> bound;                       // about pose.translation(); inf for planes
  std::vector<std::shared_ptr<fcl::CollisionGeometryd>> shape;   // null for POINTS
  std::vector<std::shared_ptr<const Mesh>> mesh;   // kind MESH; null otherwise
  std::vector<std::shared_ptr<const PointCloud>> cloud;   // kind POINTS; null otherwise
  std::vector<double> margin;                      // meshes: every point within it is part of the obstacle
  void add(int kind, const Eigen::Isometry3d& pose, const Eigen::Vector3d& size);   // primitives and PLANE
  void add_mesh(std::shared_ptr<const Mesh> m, const Eigen::Isometry3d& pose, double margin = 0.0);
  void add_points(std::shared_ptr<const PointCloud> c, const Eigen::Isometry3d& pose, double radius);
};

std::shared_ptr<fcl::CollisionGeometryd> make_shape(int kind, const Eigen::Vector3d& size);

// FCL's boolean test of two posed primitives: contact if either GJK solver finds one.
bool fcl_collide(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                 const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb);
double fcl_distance(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                    const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb);

// One posed body for contact tests: its FCL geometry, its mesh when it is one, and a
// margin (the points within it belong to the body too); kind and size for the tests that
// are not FCL's (half-spaces, point clouds).
struct Solid {
  const fcl::CollisionGeometryd* shape;
  const Mesh* mesh;
  const Eigen::Isometry3d* pose;
  double margin = 0.0;
  int kind = -1;
  const Eigen::Vector3d* size = nullptr;
};
// Contact of two posed solids (primitives: fcl_collide; meshes: mesh_collide; with a
// margin: contact, or FCL's distance within it).
bool solids_collide(const Solid& a, const Solid& b);
// Contact and distance of a posed solid (a primitive or a mesh, with kind and size set)
// with obstacle o, any kind: FCL for primitives and meshes, analytic for half-spaces, the
// cloud's cells for points. The distance is 0 at contact.
bool touches_obstacle(const Solid& s, const Obstacles& obs, size_t o);
double obstacle_distance(const Solid& s, const Obstacles& obs, size_t o);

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

// below: only the geometry on bodies below this index (bodies 0 .. below - 1: what the
// joints from joint below - 1 on do not move), every pair of it
bool hits_obstacles(const Chain& c, const ChainShapes& cs, const Obstacles& obs, const double* q, ChainData& d,
                    int below = std::numeric_limits<int>::max());
bool hits_self(const Chain& c, const ChainShapes& cs, const double* q, ChainData& d,
               int below = std::numeric_limits<int>::max());
double axis_distance_sum(const Chain& c, const Obstacles& obs, const double* q, ChainData& d);
// Per self pair, whether it is in contact at q (out: one byte per pair of `pairs`).
void pair_contacts(const Chain& c, const ChainShapes& cs, const std::vector<std::pair<int, int>>& pairs,
                   const double* q, ChainData& d, uint8_t* out);

}  // namespace armdb
