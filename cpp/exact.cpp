#include "exact.h"

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/halfspace.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>

#include <algorithm>
#include <cmath>

#include "geometry.h"
#include "mesh.h"
#include "points.h"

namespace armdb {

std::shared_ptr<fcl::CollisionGeometryd> make_shape(int kind, const Eigen::Vector3d& s) {
  if (kind == SPHERE) return std::make_shared<fcl::Sphered>(s[0]);
  if (kind == BOX) return std::make_shared<fcl::Boxd>(s[0], s[1], s[2]);
  if (kind == PLANE) return std::make_shared<fcl::Halfspaced>(Eigen::Vector3d::UnitZ(), 0.0);
  return std::make_shared<fcl::Cylinderd>(s[0], s[1]);
}

void Obstacles::add(int k, const Eigen::Isometry3d& T, const Eigen::Vector3d& s) {
  kind.push_back(k);
  pose.push_back(T);
  inv.push_back(T.inverse());
  size.push_back(s);
  bound.push_back(bounding_radius(k, s));
  shape.push_back(make_shape(k, s));
  mesh.push_back(nullptr);
  cloud.push_back(nullptr);
  margin.push_back(0.0);
}

void Obstacles::add_mesh(std::shared_ptr<const Mesh> m, const Eigen::Isometry3d& T, double grow) {
  kind.push_back(MESH);
  pose.push_back(T);
  inv.push_back(T.inverse());
  size.push_back(Eigen::Vector3d::Zero());
  bound.push_back(m->center.norm() + m->radius + std::max(0.0, grow));
  shape.push_back(m->bvh);
  mesh.push_back(std::move(m));
  cloud.push_back(nullptr);
  margin.push_back(std::max(0.0, grow));
}

void Obstacles::add_points(std::shared_ptr<const PointCloud> c, const Eigen::Isometry3d& T, double r) {
  kind.push_back(POINTS);
  pose.push_back(T);
  inv.push_back(T.inverse());
  size.push_back(Eigen::Vector3d(r, 0, 0));
  bound.push_back((0.5 * (c->lo() + c->hi())).norm() + c->radius() + r);
  shape.push_back(nullptr);
  mesh.push_back(nullptr);
  cloud.push_back(std::move(c));
  margin.push_back(0.0);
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

bool solids_collide(const Solid& a, const Solid& b) {
  const double grow = a.margin + b.margin;
  if (grow > 0) {
    const Solid a0{a.shape, a.mesh, a.pose}, b0{b.shape, b.mesh, b.pose};
    return solids_collide(a0, b0) || fcl_distance(a.shape, *a.pose, b.shape, *b.pose) <= grow;
  }
  // a point of each solid, for containment: a primitive's centre, a mesh's first vertex
  if (a.mesh) {
    const Eigen::Vector3d pb = b.mesh ? Eigen::Vector3d(*b.pose * b.mesh->V[0]) : b.pose->translation();
    return mesh_collide(*a.mesh, *a.pose, b.shape, *b.pose, pb, b.mesh);
  }
  if (b.mesh) return mesh_collide(*b.mesh, *b.pose, a.shape, *a.pose, a.pose->translation(), nullptr);
  return fcl_collide(a.shape, *a.pose, b.shape, *b.pose);
}

namespace {

// The smallest n . x over a posed solid (n unit), its margin included.
double lowest_along(const Solid& s, const Eigen::Vector3d& n) {
  if (s.mesh) return s.mesh->lowest_along(*s.pose, n) - s.margin;
  return n.dot(s.pose->translation()) - half_extent(s.kind, s.pose->linear(), *s.size, n) - s.margin;
}

// The solid as the cloud sees it, posed in the cloud's frame.
SolidRef cloud_ref(const Solid& s) {
  return {s.mesh ? MESH : s.kind, s.size ? *s.size : Eigen::Vector3d::Zero(), s.mesh, 0.0};
}

}  // namespace

bool touches_obstacle(const Solid& s, const Obstacles& obs, size_t o) {
  const Eigen::Isometry3d& T = obs.pose[o];
  if (obs.kind[o] == PLANE) return lowest_along(s, plane_normal(T)) <= plane_offset(T) + kTouchTol;
  if (obs.kind[o] == POINTS)
    return obs.cloud[o]->meets(cloud_ref(s), obs.inv[o] * *s.pose, obs.size[o][0] + s.margin);
  const Solid b{obs.shape[o].get(), obs.mesh[o].get(), &T, obs.margin[o], obs.kind[o], &obs.size[o]};
  return solids_collide(s, b);
}

double obstacle_distance(const Solid& s, const Obstacles& obs, size_t o) {
  const Eigen::Isometry3d& T = obs.pose[o];
  if (obs.kind[o] == PLANE) return std::max(0.0, lowest_along(s, plane_normal(T)) - plane_offset(T));
  if (obs.kind[o] == POINTS)
    return obs.cloud[o]->distance(cloud_ref(s), obs.inv[o] * *s.pose, obs.size[o][0] + s.margin);
  if (touches_obstacle(s, obs, o)) return 0.0;
  return std::max(0.0, fcl_distance(s.shape, *s.pose, obs.shape[o].get(), T) - s.margin - obs.margin[o]);
}

ChainShapes::ChainShapes(const Chain& c) {
  for (const auto& g : c.geoms) shape.push_back(g.kind == MESH ? g.mesh->bvh : make_shape(g.kind, g.size));
  for (size_t i = 0; i < c.geoms.size(); ++i)
    for (size_t j = i + 1; j < c.geoms.size(); ++j) {
      const int a = c.geoms[i].body, b = c.geoms[j].body;
      if (a != b && c.parent(a) != b && c.parent(b) != a) self_pairs.emplace_back(int(i), int(j));
    }
}

void geom_poses(const Chain& c, const double* q, ChainData& d) {
  d.F.resize(c.bodies());
  c.fk(q, d.F.data());
  d.P.resize(c.geoms.size());
  for (size_t g = 0; g < c.geoms.size(); ++g) d.P[g] = d.F[c.geoms[g].body] * c.geoms[g].pose;
}

void geom_poses(const Chain& c, const double* q, std::vector<Eigen::Isometry3d>& out) {
  ChainData d;
  geom_poses(c, q, d);
  out.swap(d.P);
}

namespace {

Solid geom_solid(const Chain& c, const ChainShapes& cs, const ChainData& d, size_t g) {
  return {cs.shape[g].get(), c.geoms[g].mesh.get(), &d.P[g], 0.0, c.geoms[g].kind, &c.geoms[g].size};
}

Solid obstacle_solid(const Obstacles& obs, size_t o) {
  return {obs.shape[o].get(), obs.mesh[o].get(), &obs.pose[o], obs.margin[o], obs.kind[o], &obs.size[o]};
}

bool below_floor(const Geom& g, const Eigen::Isometry3d& P) {
  if (g.kind != MESH) return world_aabb(g.kind, P, g.size).lo.z() < 0;
  return P.translation().z() - g.bound < 0 && g.mesh->lowest(P) < 0;
}

}  // namespace

bool hits_obstacles(const Chain& c, const ChainShapes& cs, const Obstacles& obs, const double* q, ChainData& d,
                    int below) {
  if (obs.kind.empty()) return false;
  geom_poses(c, q, d);
  for (size_t g = 0; g < d.P.size(); ++g) {
    // the fixed base: scene validation keeps obstacles off it
    if (c.geoms[g].body == 0 || c.geoms[g].body >= below) continue;
    for (size_t o = 0; o < obs.kind.size(); ++o) {
      const double reach = c.geoms[g].bound + obs.bound[o];
      if ((d.P[g].translation() - obs.pose[o].translation()).squaredNorm() > reach * reach) continue;
      if (touches_obstacle(geom_solid(c, cs, d, g), obs, o)) return true;
    }
  }
  return false;
}

bool hits_self(const Chain& c, const ChainShapes& cs, const double* q, ChainData& d, int below) {
  geom_poses(c, q, d);
  // links in sequence, nearest the base first: the floor, then the self pairs
  for (size_t g = 0; g < d.P.size(); ++g)
    if (c.geoms[g].body > 0 && c.geoms[g].body < below && below_floor(c.geoms[g], d.P[g])) return true;
  for (const auto& [i, j] : cs.self_pairs) {
    if (c.geoms[i].body >= below || c.geoms[j].body >= below) continue;
    const double reach = c.geoms[i].bound + c.geoms[j].bound;
    if ((d.P[i].translation() - d.P[j].translation()).squaredNorm() > reach * reach) continue;
    if (solids_collide(geom_solid(c, cs, d, i), geom_solid(c, cs, d, j))) return true;
  }
  return false;
}

void pair_contacts(const Chain& c, const ChainShapes& cs, const std::vector<std::pair<int, int>>& pairs,
                   const double* q, ChainData& d, uint8_t* out) {
  geom_poses(c, q, d);
  for (size_t k = 0; k < pairs.size(); ++k) {
    const auto [i, j] = pairs[k];
    const double reach = c.geoms[i].bound + c.geoms[j].bound;
    out[k] = (d.P[i].translation() - d.P[j].translation()).squaredNorm() <= reach * reach &&
             solids_collide(geom_solid(c, cs, d, i), geom_solid(c, cs, d, j));
  }
}

namespace {
// Link axis to a mesh obstacle: FCL's distance to a capsule of radius 1 um (a stand-in:
// FCL's GJK distances to triangles are accurate to about a micrometre).
double segment_mesh_distance(const Obstacles& obs, size_t o, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double r = 1e-6, L = (b - a).norm();
  fcl::Capsuled cap(r, std::max(L, 1e-12));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = 0.5 * (a + b);
  if (L > 0) T.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), (b - a) / L).toRotationMatrix();
  const Solid s{&cap, nullptr, &T};
  if (solids_collide(obstacle_solid(obs, o), s)) return 0.0;
  return std::max(0.0, fcl_distance(obs.shape[o].get(), obs.pose[o], &cap, T) + r - obs.margin[o]);
}
}  // namespace

double axis_distance_sum(const Chain& c, const Obstacles& obs, const double* q, ChainData& d) {
  // Link i's axis: the segment from joint i to joint i+1 (the last link: to the TCP).
  // Exact segment distances: FCL's capsule-box distance is unreliable (FCL #568).
  d.F.resize(c.bodies());
  c.fk(q, d.F.data());
  const auto& F = d.F;
  double sum = 0.0;
  for (int i = 1; i <= c.n; ++i) {
    const Eigen::Vector3d a = F[i].translation();
    // joint i + 1's origin: its frame's (the joint's rotation leaves it in place)
    const Eigen::Vector3d b = (i < c.n) ? F[i + 1].translation() : (F[i] * c.tool).translation();
    for (size_t o = 0; o < obs.kind.size(); ++o) {
      if (obs.kind[o] == MESH) {
        sum += segment_mesh_distance(obs, o, a, b);
      } else if (obs.kind[o] == POINTS) {
        const Eigen::Isometry3d& Ti = obs.inv[o];
        sum += obs.cloud[o]->segment_distance(Ti * a, Ti * b, obs.size[o][0]);
      } else {
        sum += segment_distance(obs.kind[o], obs.pose[o], obs.size[o], a, b, &obs.inv[o]);
      }
    }
  }
  return sum;
}

}  // namespace armdb
