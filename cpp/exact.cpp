#include "exact.h"

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>

#include <algorithm>
#include <cmath>

#include "geometry.h"

namespace armdb {

std::shared_ptr<fcl::CollisionGeometryd> make_shape(int kind, const Eigen::Vector3d& s) {
  if (kind == SPHERE) return std::make_shared<fcl::Sphered>(s[0]);
  if (kind == BOX) return std::make_shared<fcl::Boxd>(s[0], s[1], s[2]);
  return std::make_shared<fcl::Cylinderd>(s[0], s[1]);
}

void Obstacles::add(int k, const Eigen::Isometry3d& T, const Eigen::Vector3d& s) {
  kind.push_back(k);
  pose.push_back(T);
  size.push_back(s);
  bound.push_back(bounding_radius(k, s));
  shape.push_back(make_shape(k, s));
}

bool fcl_collide(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                 const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb) {
  // FCL 0.7's GJK solvers each miss some shallow box-cylinder contacts (FCL #589;
  // tests/test_geometry.py has one): a pair touches when either solver says so.
  for (auto solver : {fcl::GST_INDEP, fcl::GST_LIBCCD}) {
    fcl::CollisionRequestd req;
    req.gjk_solver_type = solver;
    fcl::CollisionResultd res;
    fcl::collide(a, Ta, b, Tb, req, res);
    if (res.isCollision()) return true;
  }
  return false;
}

double fcl_distance(const fcl::CollisionGeometryd* a, const Eigen::Isometry3d& Ta,
                    const fcl::CollisionGeometryd* b, const Eigen::Isometry3d& Tb) {
  fcl::DistanceRequestd req;
  req.gjk_solver_type = fcl::GST_INDEP;
  fcl::DistanceResultd res;
  fcl::distance(a, Ta, b, Tb, req, res);
  return res.min_distance;
}

ChainShapes::ChainShapes(const Chain& c) {
  for (const auto& g : c.geoms) shape.push_back(make_shape(g.kind, g.size));
  for (size_t i = 0; i < c.geoms.size(); ++i)
    for (size_t j = i + 1; j < c.geoms.size(); ++j)
      if (std::abs(c.geoms[i].body - c.geoms[j].body) >= 2) self_pairs.emplace_back(int(i), int(j));
}

void geom_poses(const Chain& c, const double* q, std::vector<Eigen::Isometry3d>& out) {
  std::vector<Eigen::Isometry3d> F(c.n + 1);
  c.fk(q, F.data());
  out.resize(c.geoms.size());
  for (size_t g = 0; g < c.geoms.size(); ++g) out[g] = F[c.geoms[g].body] * c.geoms[g].pose;
}

bool hits_obstacles(const Chain& c, const ChainShapes& cs, const Obstacles& obs, const double* q) {
  if (obs.kind.empty()) return false;
  std::vector<Eigen::Isometry3d> P;
  geom_poses(c, q, P);
  for (size_t g = 0; g < P.size(); ++g) {
    if (c.geoms[g].body == 0) continue;  // the fixed base: scene validation keeps obstacles off it
    for (size_t o = 0; o < obs.kind.size(); ++o) {
      const double reach = c.geoms[g].bound + obs.bound[o];
      if ((P[g].translation() - obs.pose[o].translation()).squaredNorm() > reach * reach) continue;
      if (fcl_collide(cs.shape[g].get(), P[g], obs.shape[o].get(), obs.pose[o])) return true;
    }
  }
  return false;
}

bool hits_self(const Chain& c, const ChainShapes& cs, const double* q) {
  std::vector<Eigen::Isometry3d> P;
  geom_poses(c, q, P);
  // links in sequence, nearest the base first: the floor, then non-adjacent pairs
  for (size_t g = 0; g < P.size(); ++g)
    if (c.geoms[g].body > 0 && world_aabb(c.geoms[g].kind, P[g], c.geoms[g].size).lo.z() < 0) return true;
  for (const auto& [i, j] : cs.self_pairs) {
    const double reach = c.geoms[i].bound + c.geoms[j].bound;
    if ((P[i].translation() - P[j].translation()).squaredNorm() > reach * reach) continue;
    if (fcl_collide(cs.shape[i].get(), P[i], cs.shape[j].get(), P[j])) return true;
  }
  return false;
}

double axis_distance_sum(const Chain& c, const Obstacles& obs, const double* q) {
  // Link i's axis: the segment from joint i to joint i+1 (the last link: to the TCP).
  // Exact segment distances: FCL's capsule-box distance is unreliable (FCL #568).
  std::vector<Eigen::Isometry3d> F(c.n + 1);
  c.fk(q, F.data());
  double sum = 0.0;
  for (int i = 1; i <= c.n; ++i) {
    const Eigen::Vector3d a = F[i].translation();
    const Eigen::Vector3d b = (i < c.n) ? (F[i] * c.origins[i]).translation() : (F[i] * c.tool).translation();
    for (size_t o = 0; o < obs.kind.size(); ++o) sum += segment_distance(obs.kind[o], obs.pose[o], obs.size[o], a, b);
  }
  return sum;
}

}  // namespace armdb
