#include "certify.h"

#include <fcl/narrowphase/distance.h>

#include <Eigen/LU>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

#include "geometry.h"
#include "mesh.h"
#include "threads.h"

namespace armdb {

using Eigen::Isometry3d;
using Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();
// A pair whose ends are clear by their meshes' hulls is bisected, not refined by the BVH,
// while its motion bound is within this factor of the ends' slack (about as many halvings'
// configurations as a BVH distance costs).
constexpr double kBisectSlack = 16.0;
constexpr int kHullLevel = 3;          // Certifier::bound's level on the hulls (2: their outer polytopes)
constexpr double kHullTight = 1e-5;    // m: a hull gap this close to GJK's distance is not asked again

// ---------------------------------------------------------------------------------------
// distance lower bounds
// ---------------------------------------------------------------------------------------

namespace {

// One posed solid of a pair: a primitive, or a mesh (bounded by its convex hull's
// vertices, or when `coarse` by those of its outer polytope where it has one, which holds
// the hull), grown by `grow` (a mesh obstacle's margin).
struct Part {
  int kind;
  const Isometry3d& T;
  const Vector3d& size;
  const Mesh* mesh;
  const fcl::CollisionGeometryd* fcl;
  double grow = 0.0;
  bool coarse = false;
  const std::vector<Vector3d>& verts() const { return coarse && mesh->outer_hull ? mesh->outer : mesh->support; }
  const fcl::CollisionGeometryd* convex() const {
    return coarse && mesh->outer_hull ? mesh->outer_hull.get() : mesh->hull.get();
  }
};

Part coarse(const Part& p) {
  Part c = p;
  c.coarse = true;
  if (p.kind == MESH && p.mesh->outer_hull) c.grow += kOuterSlack;   // the hull may poke out by kOuterTol
  return c;
}

// |(x, y)|: std::hypot's overflow care costs several times the two products, and the
// certifier's lengths are metres. Its GJK asks the cylinders' supports at every step.
inline double norm2(double x, double y) { return std::sqrt(x * x + y * y); }

double support(const Part& p, const Vector3d& v) {
  const Vector3d l = p.T.linear().transpose() * v;
  const Vector3d& s = p.size;
  double h = p.T.translation().dot(v);
  switch (p.kind) {
    case SPHERE: return h + s[0] * v.norm();
    case BOX: return h + 0.5 * (s[0] * std::abs(l[0]) + s[1] * std::abs(l[1]) + s[2] * std::abs(l[2]));
    case CYLINDER: return h + 0.5 * s[1] * std::abs(l[2]) + s[0] * norm2(l[0], l[1]);
    default: {
      double m = -kInf;
      for (const auto& x : p.verts()) m = std::max(m, x.dot(l));
      return h + m;
    }
  }
}

// The separating gap along v: a lower bound of the distance of any two sets whose points
// have v . x at most support(a) and at least -support(b, -v).
double gap_along(const Part& a, const Part& b, const Vector3d& v) {
  const double n = v.norm();
  if (!(n > 0) || !std::isfinite(n)) return -kInf;
  const Vector3d u = v / n;
  return -support(b, -u) - support(a, u) - a.grow - b.grow;
}

Vector3d centre(const Part& p) { return p.kind == MESH ? Vector3d(p.T * p.mesh->center) : p.T.translation(); }

// The point of a solid primitive nearest to x (x itself inside).
Vector3d project(const Part& p, const Vector3d& x) {
  Vector3d l = p.T.linear().transpose() * (x - p.T.translation());
  const Vector3d& s = p.size;
  if (p.kind == SPHERE) {
    const double n = l.norm();
    if (n > s[0]) l *= s[0] / n;
  } else if (p.kind == BOX) {
    l = l.cwiseMax(-0.5 * s).cwiseMin(0.5 * s);
  } else {
    l.z() = std::clamp(l.z(), -0.5 * s[1], 0.5 * s[1]);
    const double n = norm2(l.x(), l.y());
    if (n > s[0]) l.x() *= s[0] / n, l.y() *= s[0] / n;
  }
  return p.T * l;
}

// A cheap lower bound of the distance: exact between a sphere and a primitive (the point
// distance is analytic); else the better of the separating gaps along the centre-to-centre
// direction and, between primitives, along the direction a few alternating projections
// between them arrive at (they converge to a closest pair). Sets `exact`, and `upper` to
// the distance between two points of the solids (an upper bound of their distance), and
// `dir` (when given) to the bound's direction from a toward b where it has one (else zero).
double cheap_bound(const Part& a, const Part& b, bool& exact, double& upper, Vector3d* dir = nullptr) {
  const bool meshes = a.kind == MESH || b.kind == MESH;
  exact = !meshes && (a.kind == SPHERE || b.kind == SPHERE);
  if (exact) {
    const double d = a.kind == SPHERE ? point_distance(b.kind, b.T, b.size, a.T.translation()) - a.size[0]
                                      : point_distance(a.kind, a.T, a.size, b.T.translation()) - b.size[0];
    upper = std::max(d, 0.0);
    if (dir) {      // from the sphere's centre to its closest point, or back
      const Vector3d v = a.kind == SPHERE ? Vector3d(project(b, a.T.translation()) - a.T.translation())
                                          : Vector3d(b.T.translation() - project(a, b.T.translation()));
      const double n = v.norm();
      *dir = n > 0 ? Vector3d(v / n) : Vector3d::Zero();
    }
    return d;
  }
  const Vector3d vc = centre(b) - centre(a);
  const double d = gap_along(a, b, vc);
  upper = kInf;
  if (dir) *dir = vc.squaredNorm() > 0 ? Vector3d(vc.normalized()) : Vector3d::Zero();
  if (meshes) return d;
  Vector3d x = a.T.translation(), y = b.T.translation();
  for (int it = 0; it < 6; ++it) {
    const Vector3d y1 = project(b, x), x1 = project(a, y1);
    const bool fixed = y1 == y && x1 == x;      // every later step would give the same pair
    y = y1, x = x1;
    if (fixed) break;
  }
  upper = (y - x).norm();
  const double dp = gap_along(a, b, y - x);
  if (dir && dp > d) *dir = (y - x) / upper;
  return std::max(d, dp);
}

// Whether x lies in the solid primitive p (on its surface, for a witness point).
bool in_solid(const Part& p, const Vector3d& x) { return (project(p, x) - x).norm() <= 1e-7 + 1e-6 * p.size.maxCoeff(); }

// FCL's witness points of a pair, read in the world and in the order (a, b). Shape-shape
// and mesh-mesh pairs give them so. FCL 0.7 gives a mesh-shape pair's mesh point first in
// either argument order: in the world for boxes and cylinders, and for spheres as (the
// mesh's point in the mesh's frame, the sphere's in the sphere's). Returns the number of
// readings (1, or 3 for a mesh-shape pair: mesh frame, world mesh first, world in order)
// and, in `verified`, the first whose shape point lies on the shape with the two points
// FCL's distance apart (-1: none).
int witness_readings(const Part& a, const Part& b, const fcl::DistanceResultd& res, double dist, Vector3d (*r)[2],
                     int& verified) {
  const Vector3d& n0 = res.nearest_points[0];
  const Vector3d& n1 = res.nearest_points[1];
  verified = -1;
  if ((a.kind == MESH) == (b.kind == MESH)) {
    r[0][0] = n0;
    r[0][1] = n1;
    verified = 0;
    return 1;
  }
  const bool ma = a.kind == MESH;
  const Part& m = ma ? a : b;
  const Part& s = ma ? b : a;
  const Vector3d pm[3] = {m.T * n0, n0, ma ? n0 : n1}, ps[3] = {s.T * n1, n1, ma ? n1 : n0};
  for (int k = 0; k < 3; ++k) {
    r[k][0] = ma ? pm[k] : ps[k];
    r[k][1] = ma ? ps[k] : pm[k];
    if (verified < 0 && in_solid(s, ps[k]) && std::abs((pm[k] - ps[k]).norm() - dist) <= 1e-6 + 1e-4 * dist)
      verified = k;
  }
  return 3;
}

// The gap along the direction between FCL's witness points in the verified reading, else
// the best over every reading's (any direction gives a lower bound); -inf when FCL reports
// contact. `upper` is lowered to the
// distance between the verified reading's points (projected onto primitives; FCL's points
// on a mesh lie on its triangles), less the grown margins.
// seed: an upper bound of the solids' distance known already; FCL prunes what cannot come
// closer, and where nothing does there is no witness (-inf, upper left as it is).
double witness_gap(const Part& a, const Part& b, fcl::GJKSolverType solver, double& dist, double& upper,
                   double seed = kInf) {
  fcl::DistanceRequestd req;
  req.enable_nearest_points = true;
  req.gjk_solver_type = solver;
  fcl::DistanceResultd res;
  if (seed < kInf) res.min_distance = seed + a.grow + b.grow;
  fcl::distance(a.fcl, a.T, b.fcl, b.T, req, res);
  dist = res.min_distance;
  if (!(dist > 0) || (seed < kInf && res.o1 == nullptr)) return -kInf;
  Vector3d r[3][2];
  int verified;
  const int n = witness_readings(a, b, res, dist, r, verified);
  if (verified < 0) {                 // no reading verified: the best of their directions
    double g = -kInf;
    for (int k = 0; k < n; ++k) g = std::max(g, gap_along(a, b, r[k][1] - r[k][0]));
    return g;
  }
  const Vector3d pa = a.kind == MESH ? r[verified][0] : project(a, r[verified][0]);
  const Vector3d pb = b.kind == MESH ? r[verified][1] : project(b, r[verified][1]);
  upper = std::min(upper, std::max(0.0, (pb - pa).norm() - a.grow - b.grow));
  return gap_along(a, b, r[verified][1] - r[verified][0]);
}

// The point of the solid (its grow left out) farthest along v, in the world: a primitive's
// analytically, a mesh's among the vertices gap_along's support takes (the same solid):
// with `at`, climbed from vertex *at (updated; Mesh::climb), else the farthest of a scan.
// Only GJK's directions rely on the climb.
Vector3d support_point(const Part& p, const Vector3d& v, int* at = nullptr) {
  const Vector3d l = p.T.linear().transpose() * v;
  const Vector3d& s = p.size;
  Vector3d x;
  switch (p.kind) {
    case SPHERE: {
      const double n = l.norm();
      x = n > 0 ? Vector3d(l * (s[0] / n)) : Vector3d(s[0], 0, 0);
      break;
    }
    case BOX:
      x = Vector3d(std::copysign(0.5 * s[0], l[0]), std::copysign(0.5 * s[1], l[1]), std::copysign(0.5 * s[2], l[2]));
      break;
    case CYLINDER: {
      const double r = norm2(l[0], l[1]);
      x = Vector3d(r > 0 ? s[0] * l[0] / r : 0.0, r > 0 ? s[0] * l[1] / r : 0.0, std::copysign(0.5 * s[1], l[2]));
      break;
    }
    default: {
      const auto& V = p.verts();
      size_t best = 0;
      if (at) {
        best = size_t(*at = p.mesh->climb(l, *at, p.coarse && p.mesh->outer_hull));
      } else {
        double m = -kInf;
        for (size_t i = 0; i < V.size(); ++i) {
          const double d = V[i].dot(l);
          if (d > m) m = d, best = i;
        }
      }
      x = V[best];
    }
  }
  return p.T * x;
}

// GJK on the two solids' supports (no grow): the closest points pa, pb (their distance,
// from the simplex's barycentric weights), or overlap. Its result only chooses a direction
// and an upper bound: gap_along certifies, so an imprecise result costs tightness, not
// soundness. The simplex's closest point is found over its sub-simplices that hold the
// newest vertex (Johnson's observation), each by its affine projection.
struct Gjk {
  bool overlap = false;
  double dist = kInf;
  Vector3d pa, pb;
};

Gjk gjk(const Part& a, const Part& b) {
  Vector3d Y[4], PA[4], PB[4];
  int n = 0;
  Gjk out;
  Vector3d v = centre(a) - centre(b);
  if (!(v.squaredNorm() > 0)) v = Vector3d::UnitX();
  int at_a = 0, at_b = 0;                                    // where the climbs start
  {
    const Vector3d sa = support_point(a, -v, &at_a), sb = support_point(b, v, &at_b);
    Y[0] = sa - sb, PA[0] = sa, PB[0] = sb, n = 1;
    v = Y[0];
  }
  double lam[4] = {1, 0, 0, 0};
  for (int it = 0; it < 64; ++it) {
    const double vv = v.squaredNorm();
    if (vv <= 1e-24) {
      out.overlap = true;
      return out;
    }
    const Vector3d sa = support_point(a, -v, &at_a), sb = support_point(b, v, &at_b), w = sa - sb;
    if (vv - v.dot(w) <= 1e-12 * vv + 1e-20) break;          // no support closer along v
    bool repeated = false;
    for (int i = 0; i < n; ++i) repeated |= (Y[i] - w).squaredNorm() <= 1e-24;
    if (repeated || n == 4) break;
    Y[n] = w, PA[n] = sa, PB[n] = sb, ++n;
    // the closest point of the simplex: over subsets holding the newest vertex (n - 1)
    double best = kInf, bl[4] = {0, 0, 0, 0};
    int bmask = 0;
    const int last = n - 1;
    for (int mask = 1 << last; mask < (1 << n); ++mask) {
      if (!(mask >> last & 1)) continue;
      int idx[4], k = 0;
      for (int i = 0; i < n; ++i)
        if (mask >> i & 1) idx[k++] = i;
      double l[4] = {1, 0, 0, 0};
      const Vector3d& y0 = Y[idx[0]];
      if (k == 2) {
        const Vector3d e = Y[idx[1]] - y0;
        const double ee = e.squaredNorm();
        if (!(ee > 1e-30)) continue;
        l[1] = -y0.dot(e) / ee;
      } else if (k >= 3) {
        Eigen::Matrix3d E;
        for (int c = 0; c < k - 1; ++c) E.col(c) = Y[idx[c + 1]] - y0;
        if (k == 3) {
          const Vector3d e1 = E.col(0), e2 = E.col(1);
          const double g11 = e1.dot(e1), g12 = e1.dot(e2), g22 = e2.dot(e2), det = g11 * g22 - g12 * g12;
          if (!(det > 1e-18 * g11 * g22)) continue;
          const double r1 = -y0.dot(e1), r2 = -y0.dot(e2);
          l[1] = (r1 * g22 - r2 * g12) / det;
          l[2] = (g11 * r2 - g12 * r1) / det;
        } else {
          const double det = E.determinant();
          const double scale = E.col(0).norm() * E.col(1).norm() * E.col(2).norm();
          if (!(std::abs(det) > 1e-12 * scale)) continue;
          const Vector3d x = E.partialPivLu().solve(-y0);   // y0 + E x = 0: the origin's weights
          l[1] = x[0], l[2] = x[1], l[3] = x[2];
        }
      }
      double sum = 0;
      bool ok = true;
      for (int c = 1; c < k; ++c) ok &= l[c] >= -1e-12, sum += l[c];
      l[0] = 1 - sum;
      if (!ok || l[0] < -1e-12) continue;
      Vector3d pnt = Vector3d::Zero();
      for (int c = 0; c < k; ++c) pnt += l[c] * Y[idx[c]];
      const double d2 = k == 4 ? 0.0 : pnt.squaredNorm();
      if (d2 < best) {
        best = d2, bmask = mask;
        for (int c = 0; c < 4; ++c) bl[c] = c < k ? l[c] : 0.0;
      }
    }
    if (!bmask) {                                            // degenerate: keep the last simplex
      --n;
      break;
    }
    int k = 0;
    for (int i = 0; i < n; ++i)
      if (bmask >> i & 1) Y[k] = Y[i], PA[k] = PA[i], PB[k] = PB[i], lam[k] = bl[k], ++k;
    n = k;
    if (n == 4) {                                            // the origin inside the tetrahedron
      out.overlap = true;
      return out;
    }
    Vector3d nv = Vector3d::Zero();
    for (int i = 0; i < n; ++i) nv += lam[i] * Y[i];
    if (nv.squaredNorm() >= vv) break;                       // no progress (rounding)
    v = nv;
  }
  out.pa = Vector3d::Zero(), out.pb = Vector3d::Zero();
  for (int i = 0; i < n; ++i) out.pa += lam[i] * PA[i], out.pb += lam[i] * PB[i];
  out.dist = (out.pa - out.pb).norm();
  return out;
}

// The hull gap of GJK above: the gap along its closest points' direction; -inf and
// `overlap` where it finds the solids meeting; `hull_upper` lowered to its distance.
double gjk_gap(const Part& a, const Part& b, bool& overlap, double* hull_upper, Vector3d* dir = nullptr) {
  overlap = false;
  if ((a.kind == MESH && !a.convex()) || (b.kind == MESH && !b.convex())) return -kInf;
  const Gjk g = gjk(a, b);
  overlap = g.overlap || !(g.dist > 0);
  if (overlap) return -kInf;
  if (hull_upper) *hull_upper = std::min(*hull_upper, std::max(g.dist - a.grow - b.grow, 0.0));
  if (dir) *dir = (g.pb - g.pa) / g.dist;
  return gap_along(a, b, g.pb - g.pa);
}

// Two solids at least one of which is a mesh with a convex hull, each mesh taken as its
// hull (or outer polytope, Part::coarse; fcl::Convex): GJK's witness points give
// directions, and the gap along them from the same supports bounds the meshes' distance
// (a hull holds its mesh, an outer polytope its hull). FCL gives
// shape-shape points in the world; the local-frame reading is tried as well (any direction
// is a valid bound). -inf, and `overlap`, when GJK finds the hulls meeting; else `hull_upper`
// (when given) is lowered to GJK's distance of the hulls.
double hull_gap(const Part& a, const Part& b, fcl::GJKSolverType solver, bool& overlap, double* hull_upper) {
  const fcl::CollisionGeometryd* ga = a.kind == MESH ? a.convex() : a.fcl;
  const fcl::CollisionGeometryd* gb = b.kind == MESH ? b.convex() : b.fcl;
  overlap = false;
  if (!ga || !gb) return -kInf;
  fcl::DistanceRequestd req;
  req.enable_nearest_points = true;
  req.gjk_solver_type = solver;
  fcl::DistanceResultd res;
  fcl::distance(ga, a.T, gb, b.T, req, res);
  overlap = !(res.min_distance > 0);
  if (overlap) return -kInf;
  if (hull_upper) *hull_upper = std::min(*hull_upper, std::max(res.min_distance - a.grow - b.grow, 0.0));
  const Vector3d& n0 = res.nearest_points[0];
  const Vector3d& n1 = res.nearest_points[1];
  return std::max(gap_along(a, b, n1 - n0), gap_along(a, b, b.T * n1 - a.T * n0));
}

bool hull_of(const Geom& g) { return g.kind == MESH && g.mesh && g.mesh->hull; }

// Pair p's two solids at the geometry poses P: the arm's geometry, and the obstacle or the
// second geometry.
Part part_a(const Certifier& c, int p, const Isometry3d* P) {
  const int g = c.pairs[p].a;
  const Geom& ga = c.chain.geoms[g];
  return Part{ga.kind, P[g], ga.size, ga.mesh.get(), c.shapes.shape[g].get()};
}

Part part_b(const Certifier& c, int p, const Isometry3d* P) {
  const CertPair& pr = c.pairs[p];
  if (pr.kind == PAIR_SELF) {
    const Geom& gb = c.chain.geoms[pr.b];
    return Part{gb.kind, P[pr.b], gb.size, gb.mesh.get(), c.shapes.shape[pr.b].get()};
  }
  const Obstacles& o = c.obs;
  return Part{o.kind[pr.b], o.pose[pr.b], o.size[pr.b], o.mesh[pr.b].get(), o.shape[pr.b].get(), o.margin[pr.b]};
}

}  // namespace

PairDistance pair_distance(int ka, const Isometry3d& Ta, const Vector3d& sa, int kb, const Isometry3d& Tb,
                           const Vector3d& sb) {
  auto A = make_shape(ka, sa), B = make_shape(kb, sb);
  const Part a{ka, Ta, sa, nullptr, A.get()}, b{kb, Tb, sb, nullptr, B.get()};
  PairDistance out{};
  bool exact;
  double lower = cheap_bound(a, b, exact, out.upper);
  out.cheap = lower;
  out.gap_indep = witness_gap(a, b, fcl::GST_INDEP, out.fcl_indep, out.upper);
  out.gap_libccd = witness_gap(a, b, fcl::GST_LIBCCD, out.fcl_libccd, out.upper);
  bool overlap;
  double gd = kInf;
  out.gap_gjk = gjk_gap(a, b, overlap, &gd);
  out.upper = std::min(out.upper, gd);
  out.lower = exact ? lower : std::max({lower, out.gap_gjk, out.gap_indep, out.gap_libccd});
  return out;
}

// ---------------------------------------------------------------------------------------
// motion rates
// ---------------------------------------------------------------------------------------

namespace {

// Points of a box or mesh geometry, in its body frame, whose hull holds it: the corners,
// the convex hull's vertices.
template <class F>
void hull_points(const Geom& g, F f) {
  if (g.kind == MESH) {
    for (const auto& x : g.mesh->support) f(g.pose * x);
    return;
  }
  for (int c = 0; c < 8; ++c) {
    const Vector3d e(c & 1 ? 0.5 : -0.5, c & 2 ? 0.5 : -0.5, c & 4 ? 0.5 : -0.5);
    f(g.pose * Vector3d(e.cwiseProduct(g.size)));
  }
}

// Largest distance of the geometry's points (body frame) from the point p.
double reach_point(const Geom& g, const Vector3d& p) {
  const Vector3d c = g.pose.translation() - p;
  if (g.kind == SPHERE) return c.norm() + g.size[0];
  double best = 0.0;
  if (g.kind != CYLINDER) {
    hull_points(g, [&](const Vector3d& x) { best = std::max(best, (x - p).norm()); });
    return best;
  }
  const Vector3d a = g.pose.linear().col(2);
  const double r = g.size[0];
  for (double sg : {-0.5, 0.5}) {            // the rim circles: |v + r w|, w unit, w . a = 0
    const Vector3d v = c + sg * g.size[1] * a;
    const double perp = (v - v.dot(a) * a).norm();
    best = std::max(best, std::sqrt(v.squaredNorm() + r * r + 2 * r * perp));
  }
  return best;
}

// Largest distance of the geometry's points (body frame) from the line through the origin
// along the unit vector u (an upper bound for cylinders: rim centre distance + radius).
double reach_line(const Geom& g, const Vector3d& u) {
  auto perp = [&](const Vector3d& x) { return (x - x.dot(u) * u).norm(); };
  const Vector3d c = g.pose.translation();
  if (g.kind == SPHERE) return perp(c) + g.size[0];
  double best = 0.0;
  if (g.kind != CYLINDER) {
    hull_points(g, [&](const Vector3d& x) { best = std::max(best, perp(x)); });
    return best;
  }
  const Vector3d a = g.pose.linear().col(2);
  for (double sg : {-0.5, 0.5}) best = std::max(best, perp(c + sg * g.size[1] * a) + g.size[0]);
  return best;
}

// Bound, over all configurations, of the distance of g's points from the axis u through
// the origin of body x (an ancestor of g's body, or its body), u in x's frame.
double axis_reach(const Chain& c, const Geom& g, int x, const Vector3d& u) {
  if (g.body == x) return reach_line(g, u);
  if (g.body <= c.n) {                       // along the chain: the next offset is fixed in x
    const Vector3d t = c.origins[x].translation();
    double r = (t - t.dot(u) * u).norm();
    for (int k = x + 1; k < g.body; ++k) r += c.origins[k].translation().norm();
    return r + reach_point(g, Vector3d::Zero());
  }
  return c.frame_distance(x, g.body) + reach_point(g, Vector3d::Zero());
}

// rate(g, j): how fast any point of g moves per unit of joint j: the rotation about joint
// j's axis when it carries g, and every mimic joint on g's path that follows joint j.
double geom_rate_of(const Chain& c, const Geom& g, int j, bool& mimicked) {
  double r = 0.0;
  for (int x = g.body; x > 0; x = c.parent(x)) {
    if (x == j + 1) r += axis_reach(c, g, x, c.axes[j]);
    if (x > c.n && c.mimic[x - c.n - 1].leader == j) {
      const MimicBody& m = c.mimic[x - c.n - 1];
      r += std::abs(m.multiplier) * (m.prismatic ? 1.0 : axis_reach(c, g, x, m.axis));
      mimicked = true;
    }
  }
  return r;
}

}  // namespace

Certifier::Certifier(const Chain& c, const ChainShapes& cs, const Obstacles& o, double m)
    : chain(c), shapes(cs), obs(o), margin(m) {
  const int n = chain.n, G = int(chain.geoms.size());
  geom_rate.assign(size_t(G) * n, 0.0);
  std::vector<uint8_t> mimic0(G, 0);        // a mimic joint following joint 1 moves it
  for (int g = 0; g < G; ++g)
    for (int j = 0; j < n; ++j) {
      bool mimicked = false;
      geom_rate[size_t(g) * n + j] = geom_rate_of(chain, chain.geoms[g], j, mimicked);
      if (j == 0 && mimicked) mimic0[g] = 1;
    }
  auto row = [&](int g, int j) { return geom_rate[size_t(g) * n + j]; };
  auto on_chain = [&](int g) { return chain.geoms[g].body <= n; };
  auto convex = [](const Geom& g) { return g.kind != MESH || hull_of(g); };   // GJK's direction needs a hull
  // joint 1's axis is fixed in the world: turning about it moves a point vertically only by its tilt
  const Vector3d a0 = chain.origins[0].linear() * chain.axes[0];
  const double tilt = a0.cross(Vector3d::UnitZ()).norm();
  for (int g = 0; g < G; ++g) {
    if (chain.geoms[g].body == 0) continue;            // the fixed base: exempt, as in hits_obstacles
    for (int k = 0; k < int(obs.kind.size()); ++k) {
      pairs.push_back({PAIR_OBSTACLE, g, k, margin, hull_of(chain.geoms[g]) || (obs.mesh[k] && obs.mesh[k]->hull)});
      for (int j = 0; j < n; ++j) rate.push_back(row(g, j));
      pair_geom.push_back(on_chain(g) ? g : -1), pair_j0.push_back(1.0);
      const bool solid = obs.kind[k] != PLANE && obs.kind[k] != POINTS && (obs.kind[k] != MESH || (obs.mesh[k] && obs.mesh[k]->hull));
      pair_first.push_back(on_chain(g) && convex(chain.geoms[g]) && solid ? 0 : -1);
    }
    pairs.push_back({PAIR_FLOOR, g, -1, 0.0});
    for (int j = 0; j < n; ++j) rate.push_back(row(g, j) * (j == 0 && !mimic0[g] ? tilt : 1.0));
    pair_geom.push_back(on_chain(g) ? g : -1), pair_j0.push_back(tilt);
    pair_first.push_back(on_chain(g) ? 0 : -1);
  }
  for (auto [i, k] : shapes.self_pairs) {
    if (chain.geoms[i].body > chain.geoms[k].body) std::swap(i, k);
    const int A = chain.geoms[i].body, B = chain.geoms[k].body;
    pairs.push_back({PAIR_SELF, k, i, 0.0, hull_of(chain.geoms[i]) || hull_of(chain.geoms[k])});
    for (int j = 0; j < n; ++j)   // along the chain: the joints between them move k's body; else both move
      rate.push_back(B <= n ? (j >= A && j < B ? row(k, j) : 0.0) : row(i, j) + row(k, j));
    pair_geom.push_back(B <= n ? k : -1), pair_j0.push_back(1.0);   // k's motion about body A's frame
    pair_first.push_back(B <= n && convex(chain.geoms[i]) && convex(chain.geoms[k]) ? A : -1);
  }
}

double Certifier::bound(int p, const Isometry3d* P, int level, bool& final, double& upper, int done,
                        double* hull_upper, Vector3d* dir) const {
  const CertPair& pr = pairs[p];
  const Geom& ga = chain.geoms[pr.a];
  if (pr.kind == PAIR_FLOOR) {
    // a mesh with an outer polytope: its lowest vertex first (level 1), the hull's (exact) after
    const bool outer = ga.kind == MESH && ga.mesh->outer_hull && level < 2 && done < 1;
    final = !outer;
    const double z = outer ? ga.mesh->lowest_outer(P[pr.a]) - kOuterSlack
                     : ga.kind == MESH ? ga.mesh->lowest(P[pr.a]) : world_aabb(ga.kind, P[pr.a], ga.size).lo.z();
    upper = std::max(z, 0.0);
    return z;
  }
  if (pr.kind == PAIR_OBSTACLE && (obs.kind[pr.b] == PLANE || obs.kind[pr.b] == POINTS)) {
    // half-spaces (analytic) and point clouds (the cloud's cells): the distance itself
    final = true;
    upper = obstacle_distance(Solid{shapes.shape[pr.a].get(), ga.mesh.get(), &P[pr.a], 0.0, ga.kind, &ga.size},
                              obs, size_t(pr.b));
    return upper;
  }
  const Part a = part_a(*this, p, P), b = part_b(*this, p, P);
  upper = kInf;
  final = false;
  double d = -kInf;
  const Part ac = coarse(a), bc = coarse(b);   // meshes as their outer polytopes (where they have one)
  if (done < 1) {
    d = cheap_bound(pr.hull ? ac : a, pr.hull ? bc : b, final, upper, dir);
    if (final) return d;
  }
  Vector3d v;
  auto raise = [&](double g) {      // d raised by GJK's gap along v (dir follows it)
    if (!(g > d)) return;
    d = g;
    if (dir) *dir = v;
  };
  auto wanted = [&](int l) { return done < l && level >= l; };
  int l = 2;
  if (pr.hull) {   // the outer polytopes (level 2), the hulls (3), then the BVH (4, final)
    const bool outer = (a.kind == MESH && a.mesh->outer_hull) || (b.kind == MESH && b.mesh->outer_hull);
    if (wanted(2) && outer && level == 2) {   // asked for the hulls outright: they bound better
      bool overlap;
      raise(gjk_gap(ac, bc, overlap, nullptr, &v));
    }
    if (wanted(3)) {
      // armdb's GJK's gap, and FCL's GJK_LIBCCD's where that is not within kHullTight of the
      // first's own distance (a distance of two points of the hulls: no gap can exceed it)
      bool overlap = false;
      double hd = kInf;
      const double g = gjk_gap(a, b, overlap, &hd, &v);
      raise(g);
      if (overlap || g < hd - kHullTight) d = std::max(d, hull_gap(a, b, fcl::GST_LIBCCD, overlap, &hd));
      if (hull_upper) *hull_upper = std::min(*hull_upper, hd);
      // every separating gap of an obstacle and a mesh is one of hulls (the supports are the
      // hull's): where both solvers find the hulls meeting, or the gap is within kHullTight of
      // their distance, the BVH cannot do better (unless asked for: its closest points)
      if (pr.kind == PAIR_OBSTACLE && (overlap || (d >= hd - kHullTight && !wanted(4)))) {
        final = true;
        return d;
      }
    }
    l = 4;
  }
  // each GJK solver's witness direction is off by centimetres in some poses; the better of
  // the two came within 35 um of coal's distance in 17,000 random pairs
  double dist = 0.0;
  if (wanted(l) && !pr.hull && a.kind != MESH && b.kind != MESH) {
    // two primitives: armdb's GJK on their supports first; a gap within kHullTight of its
    // distance (two points of the solids) is final, and FCL is not asked
    bool overlap;
    double gd = kInf;
    const double g = gjk_gap(a, b, overlap, &gd, &v);
    raise(g);
    upper = std::min(upper, gd);
    if (!overlap && d >= gd - kHullTight) {
      final = true;
      return d;
    }
  }
  if (wanted(l)) {
    d = std::max(d, witness_gap(a, b, fcl::GST_INDEP, dist, upper));
    // two of the arm's own meshes: FCL's distance of their triangles (no GJK) bounds them
    // where their convex hulls overlap, as its contact test (check_self) decides contact
    if (pr.kind == PAIR_SELF && a.kind == MESH && b.kind == MESH && dist > 0) d = std::max(d, dist);
  }
  if (pr.hull) {                       // the BVH gives the closest points (and two meshes' distance) once
    final = level >= l;
    return d;
  }
  if (wanted(l + 1)) d = std::max(d, witness_gap(a, b, fcl::GST_LIBCCD, dist, upper));
  final = level >= l + 1;
  return d;
}

double Certifier::bvh_upper(int p, const Isometry3d* P, double seed) const {
  const CertPair& pr = pairs[p];
  if (pr.kind == PAIR_FLOOR || (pr.kind == PAIR_OBSTACLE && (obs.kind[pr.b] == PLANE || obs.kind[pr.b] == POINTS)))
    return seed;     // no FCL geometry: bound() has their distances itself
  const Part a = part_a(*this, p, P), b = part_b(*this, p, P);
  double dist, upper = seed;
  witness_gap(a, b, fcl::GST_INDEP, dist, upper, seed);
  return upper;
}

double Certifier::vertex_upper(int p, const Isometry3d* P) const {
  if (pairs[p].kind != PAIR_OBSTACLE) return kInf;
  const Part a = part_a(*this, p, P), b = part_b(*this, p, P);
  if ((a.kind == MESH) == (b.kind == MESH)) return kInf;
  const Part& m = a.kind == MESH ? a : b;
  const Part& s = a.kind == MESH ? b : a;
  if (s.kind != SPHERE && s.kind != BOX && s.kind != CYLINDER) return kInf;
  const Isometry3d to_s = s.T.inverse() * m.T;      // mesh frame -> the primitive's
  double best = kInf;
  for (const Vector3d& v : m.mesh->support) best = std::min(best, point_distance_local(s.kind, s.size, to_s * v));
  return std::max(0.0, best - a.grow - b.grow);
}

namespace {
void poses_at(const Chain& c, const double* q, std::vector<Isometry3d>& F, std::vector<Isometry3d>& P) {
  F.resize(c.bodies());
  P.resize(c.geoms.size());
  c.fk(q, F.data());
  for (size_t g = 0; g < P.size(); ++g) P[g] = F[c.geoms[g].body] * c.geoms[g].pose;
}
}  // namespace

namespace {
// Pair p's bound d (level 1, `fin` its final flag) raised level by level while below `below`.
double raised(const Certifier& c, int p, const Isometry3d* P, double d, bool fin, double below) {
  double up;
  for (int lv = 2; !fin && d - kDistanceTol < below && lv <= kFullLevel; ++lv)
    d = std::max(d, c.bound(p, P, lv, fin, up, lv - 1));
  return d;
}
}  // namespace

bool Certifier::violates(const double* q, std::vector<Isometry3d>& F, std::vector<Isometry3d>& P,
                         bool obstacles_only, int below) const {
  poses_at(chain, q, F, P);
  for (int p = 0; p < int(pairs.size()); ++p) {
    if (obstacles_only && pairs[p].kind != PAIR_OBSTACLE) continue;
    if (chain.geoms[pairs[p].a].body >= below ||
        (pairs[p].kind == PAIR_SELF && chain.geoms[pairs[p].b].body >= below))
      continue;
    const double c = pairs[p].clear;
    bool fin;
    double up;
    const double d = bound(p, P.data(), 1, fin, up);
    if (raised(*this, p, P.data(), d, fin, c) - kDistanceTol < c) return true;
  }
  return false;
}

double Certifier::clearance(const double* q, std::vector<Isometry3d>& F, std::vector<Isometry3d>& P) const {
  poses_at(chain, q, F, P);
  double best = kInf;
  // the cheap bounds of every obstacle pair, then the pairs refined in their ascending order
  // while below the best: the same minimum as refining them all, the far ones left cheap
  thread_local std::vector<std::pair<double, int>> low;
  low.clear();
  for (int p = 0; p < int(pairs.size()); ++p) {
    if (pairs[p].kind != PAIR_OBSTACLE) continue;
    bool fin;
    double up;
    const double d = bound(p, P.data(), 1, fin, up);
    if (fin) best = std::min(best, d - kDistanceTol);
    else low.emplace_back(d, p);
  }
  std::sort(low.begin(), low.end());
  for (auto [d, p] : low) {
    if (d - kDistanceTol >= best) break;
    best = std::min(best, raised(*this, p, P.data(), d, false, best) - kDistanceTol);
  }
  return std::max(best, 0.0);
}

// ---------------------------------------------------------------------------------------
// paths: a straight edge, a B-spline span
// ---------------------------------------------------------------------------------------

namespace {

struct EdgePath {
  static constexpr bool straight = true;   // joint speeds constant: the second-order test
  const double *qa, *qb;
  int n;
  void eval(double s, double* q) const {   // the ends exactly: what certifies an edge certifies them
    for (int j = 0; j < n; ++j) q[j] = s == 1.0 ? qb[j] : qa[j] + s * (qb[j] - qa[j]);
  }
  void rates(double, double, double* w) const {
    for (int j = 0; j < n; ++j) w[j] = std::abs(qb[j] - qa[j]);
  }
};

// Nonzero basis functions N[0..deg] of degree deg at u on knot span `span` (Piegl and
// Tiller, A2.2); knots[span] <= u <= knots[span + 1].
void basis(const double* knots, int deg, int span, double u, double* N) {
  double left[8], right[8];
  N[0] = 1.0;
  for (int j = 1; j <= deg; ++j) {
    left[j] = u - knots[span + 1 - j];
    right[j] = knots[span + j] - u;
    double saved = 0.0;
    for (int r = 0; r < j; ++r) {
      const double tmp = N[r] / (right[r + 1] + left[j - r]);
      N[r] = saved + right[r + 1] * tmp;
      saved = left[j - r] * tmp;
    }
    N[j] = saved;
  }
}

}  // namespace

void SplineData::prepare() {
  const int J = dof, nc = n_ctrl;
  std::vector<double> dq(size_t(std::max(nc - 1, 0)) * J, 0.0);   // derivative control points
  for (int i = 0; i + 1 < nc; ++i) {
    const double den = knots[i + p + 1] - knots[i + 1];
    for (int j = 0; j < J; ++j)
      dq[size_t(i) * J + j] = den > 0 ? p * (ctrl[size_t(i + 1) * J + j] - ctrl[size_t(i) * J + j]) / den : 0.0;
  }
  // C' on a span is a polynomial of degree p - 1: interpolate it at p points
  Eigen::MatrixXd V(p, p);
  for (int k = 0; k < p; ++k)
    for (int e = 0; e < p; ++e) V(k, e) = std::pow(double(k) / std::max(p - 1, 1), e);
  const Eigen::PartialPivLU<Eigen::MatrixXd> lu(V);
  dpow.assign(size_t(knots.size()) * p * J, 0.0);
  Eigen::MatrixXd vals(p, J);
  double N[8];
  for (int s = p; s < nc; ++s) {
    const double a = knots[s], h = knots[s + 1] - a;
    if (!(h > 0)) continue;
    for (int k = 0; k < p; ++k) {
      basis(knots.data() + 1, p - 1, s - 1, a + h * k / std::max(p - 1, 1), N);
      for (int j = 0; j < J; ++j) {
        double v = 0.0;
        for (int r = 0; r < p; ++r) v += N[r] * dq[size_t(s - p + r) * J + j];
        vals(k, j) = v;
      }
    }
    const Eigen::MatrixXd c = lu.solve(vals);
    for (int e = 0; e < p; ++e)
      for (int j = 0; j < J; ++j) dpow[(size_t(s) * p + e) * J + j] = c(e, j);
  }
}

namespace {

// The spline on one knot span at a time (set `span`): values by de Boor, joint-speed bounds
// on a sub-interval from the Bernstein form of the derivative's polynomial piece.
struct SplinePath {
  static constexpr bool straight = false;
  const SplineData& sp;
  mutable int span = 0;

  explicit SplinePath(const SplineData& s) : sp(s) {}
  void eval(double u, double* q) const {
    const int p = sp.p, J = sp.dof;
    double N[8];
    basis(sp.knots.data(), p, span, u, N);
    for (int j = 0; j < J; ++j) q[j] = 0.0;
    for (int r = 0; r <= p; ++r)
      for (int j = 0; j < J; ++j) q[j] += N[r] * sp.ctrl[size_t(span - p + r) * J + j];
  }
  void rates(double u0, double u1, double* w) const {
    const int p = sp.p, J = sp.dof, deg = p - 1;
    const double a = sp.knots[span], h = sp.knots[span + 1] - a;
    const double t0 = (u0 - a) / h, dt = (u1 - u0) / h;
    double binom[8][8];
    for (int i = 0; i <= deg; ++i) {
      binom[i][0] = binom[i][i] = 1.0;
      for (int k = 1; k < i; ++k) binom[i][k] = binom[i - 1][k - 1] + binom[i - 1][k];
    }
    for (int j = 0; j < J; ++j) {
      double c[8];
      for (int e = 0; e <= deg; ++e) c[e] = sp.dpow[(size_t(span) * p + e) * J + j];
      for (int i = 0; i < deg; ++i)              // Taylor shift: coefficients of C'(t0 + x)
        for (int k = deg - 1; k >= i; --k) c[k] += t0 * c[k + 1];
      double sc = 1.0;
      for (int e = 0; e <= deg; ++e, sc *= dt) c[e] *= sc;   // x = dt * t, t in [0, 1]
      double m = 0.0;
      for (int i = 0; i <= deg; ++i) {          // Bernstein coefficients bound the polynomial
        double b = 0.0;
        for (int k = 0; k <= i; ++k) b += binom[i][k] / binom[deg][k] * c[k];
        m = std::max(m, std::abs(b));
      }
      w[j] = m * (1.0 + 1e-9) + 1e-12;
    }
  }
};

}  // namespace

// ---------------------------------------------------------------------------------------
// the covering recursion
// ---------------------------------------------------------------------------------------

CertScratch::CertScratch(const Certifier& c, int depth)
    : n_pairs_(c.pairs.size()), n_geoms_(c.chain.geoms.size()), n_joints_(c.chain.n) {
  nodes.resize(size_t(depth) + 3);
  lists.resize(size_t(depth) + 2);
  all.resize(n_pairs_);
  for (size_t p = 0; p < n_pairs_; ++p) all[p] = int(p);
  F.resize(c.chain.bodies());
  P.resize(n_geoms_);
  w.assign(n_joints_, 0.0);
  dq.assign(n_joints_, 0.0);
}

void CertScratch::forget() { ends_valid = false; }

void CertScratch::make(CertNode& nd) const {
  nd.q.assign(size_t(n_joints_), 0.0);
  nd.P.resize(n_geoms_);
  nd.axis_o.resize(size_t(n_joints_));
  nd.axis_u.resize(size_t(n_joints_));
  nd.bnd.assign(n_pairs_, 0.0);
  nd.stamp.assign(n_pairs_, 0);
  nd.final.assign(n_pairs_, 0);
  nd.level.assign(n_pairs_, 0);
  nd.plane.resize(n_pairs_);
  nd.plane_gap.assign(n_pairs_, 0.0);
  nd.plane_b.assign(n_pairs_, 0.0);
  nd.plane_stamp.assign(n_pairs_, 0);
  nd.gen = 0;
  nd.ready = true;
}

namespace {

int span_of(const EdgePath&) { return 0; }
int span_of(const SplinePath& p) { return p.span; }
void set_span(const EdgePath&, int) {}
void set_span(const SplinePath& p, int s) { p.span = s; }

template <class Path>
struct CertRun {
  const Certifier& C;
  const CertSettings& S;
  const Path& path;
  CertScratch& W;
  CertResult& R;
  bool collect;   // keep going after a failure (trajectories)
  double hull_s = 0.0;   // where the hulls of a pair with a mesh came closest (R.seen_hull), and which
  int hull_span = 0, hull_p = -1;

  void eval(CertNode& nd, double s) {
    nd.s = s;
    nd.failed = false;
    if (++nd.gen == 0) {                  // wrapped: invalidate explicitly
      std::fill(nd.stamp.begin(), nd.stamp.end(), 0);
      std::fill(nd.plane_stamp.begin(), nd.plane_stamp.end(), 0);
      nd.gen = 1;
    }
    nd.seen = nd.seen_hull = kInf;
    nd.hull_p = -1;
    path.eval(s, nd.q.data());
    C.chain.fk(nd.q.data(), W.F.data());
    for (size_t g = 0; g < nd.P.size(); ++g) nd.P[g] = W.F[C.chain.geoms[g].body] * C.chain.geoms[g].pose;
    for (int j = 0; j < C.chain.n; ++j) {     // joint j turns body j + 1 about its axis
      nd.axis_o[j] = W.F[j + 1].translation();
      nd.axis_u[j] = W.F[j + 1].linear() * C.chain.axes[j];
    }
    ++R.evals;
  }

  // An end evaluated by an earlier edge, at the same configuration: its bounds hold as they
  // are; what it saw there is this edge's too.
  void reuse(CertNode& nd, double s) {
    nd.s = s;
    nd.failed = false;
    R.seen = std::min(R.seen, nd.seen);
    if (nd.seen_hull < R.seen_hull) {
      R.seen_hull = nd.seen_hull;
      hull_s = s;
      hull_span = span_of(path);
      hull_p = nd.hull_p;
    }
  }

  double get(CertNode& nd, int p, int level) {
    const bool have = nd.stamp[p] == nd.gen;
    if (have && (nd.final[p] || level <= nd.level[p])) return nd.bnd[p];
    bool fin;
    double upper;
    double hull_upper = kInf;
    Vector3d v = Vector3d::Zero();
    const double d = C.bound(p, nd.P.data(), level, fin, upper, have ? nd.level[p] : 0, &hull_upper, &v) - S.tol;
    if (v.squaredNorm() > 0) {     // the second-order test's plane, its gaps computed when asked
      nd.plane[p] = v;
      nd.plane_stamp[p] = nd.gen;
      nd.plane_gap[p] = std::numeric_limits<double>::quiet_NaN();
    }
    nd.bnd[p] = have ? std::max(nd.bnd[p], d) : d;
    nd.stamp[p] = nd.gen;
    nd.level[p] = uint8_t(level);
    // two points of the solids closer than the pair's clearance: this configuration fails
    // whatever a higher level bounds, so none is asked
    nd.final[p] = fin || upper < C.pairs[p].clear;
    if (C.pairs[p].kind == PAIR_OBSTACLE) {
      R.seen = std::min(R.seen, upper);
      nd.seen = std::min(nd.seen, upper);
      if (hull_upper < nd.seen_hull) nd.seen_hull = hull_upper, nd.hull_p = p;
      if (hull_upper < R.seen_hull) {
        R.seen_hull = hull_upper;
        hull_s = nd.s;
        hull_span = span_of(path);
        hull_p = p;
      }
    }
    return nd.bnd[p];
  }

  // A report's closest distance of the pairs with a mesh, of the pair whose hulls came
  // closest, where they did (the refinement does not ask it): the nearest vertex of the
  // mesh's hull, where that is within S.tight of the certified clearance, else the BVH once
  // (pruned by it).
  void closest_where_hulls_were() {
    if (!(S.tight > 0) || hull_p < 0) return;
    set_span(path, hull_span);
    CertNode& nd = W.node(2);
    eval(nd, hull_s);
    double upper = C.vertex_upper(hull_p, nd.P.data());
    if (!(upper <= R.clearance + S.tight)) upper = C.bvh_upper(hull_p, nd.P.data(), upper);
    R.seen = std::min(R.seen, upper);
  }

  // Record a failure at s; returns whether to go on.
  bool fail(double s, int kind, int status) {
    if (R.status == CERT_OK) {
      R.status = status;
      R.fail_kind = kind;
      R.fail_s = s;
    }
    if (collect && (R.fails.empty() || R.fails.back() != s)) R.fails.push_back(s);
    return collect;
  }

  // Cover [a, b] for the pairs act[0..na); false: stop (a failure, not collecting).
  bool interval(CertNode& a, CertNode& b, const int* act, int na, int depth) {
    if (a.failed || b.failed) return collect;
    const double ds = b.s - a.s;
    path.rates(a.s, b.s, W.w.data());
    int* U = W.list(depth);
    int nu = 0, first_uncovered = -1;
    bool grazing = false;
    for (int k = 0; k < na; ++k) {
      const int p = act[k];
      const CertPair& pr = C.pairs[p];
      double L = C.global_motion(p, W.w.data(), ds);
      bool local = C.pair_geom[p] < 0;        // tried (or not to be): the bound from a's and b's axes
      // the second-order test: the pair has one, and the ends' bounds were refined since it was last tried
      const bool second = Path::straight && S.second_order && C.pair_first[p] >= 0;
      bool stale = second;
      double lb2 = -kInf;
      const double c = pr.clear;
      const bool tight = S.tight > 0 && pr.kind == PAIR_OBSTACLE;
      for (;;) {
        const double da = get(a, p, 1), db = get(b, p, 1);
        for (CertNode* e : {&a, &b})
          if (e->bnd[p] < c && e->final[p]) {
            e->failed = true;
            return fail(e->s, pr.kind, CERT_TOO_CLOSE);
          }
        // a report wants it tighter: within S.tight of the closest distance found (of the
        // hulls, for a pair with a mesh: no bound of it can exceed theirs)
        const double target = std::min(pr.hull ? std::min(R.seen, R.seen_hull) : R.seen, S.cap);
        double lb;
        bool safe, loose;
        auto judge = [&] {
          lb = std::max(0.5 * (da + db - L), lb2);
          safe = (da >= c && db >= c && da + db - 2 * c >= L) || lb2 >= c;
          loose = tight && lb < target - S.tight;
        };
        judge();
        if ((!safe || loose) && !local) {      // not covered by the global rates: the local bound
          local = true;
          L = std::min(L, C.local_motion(p, W.w.data(), a, b, ds));
          judge();
        }
        if ((!safe || loose) && stale) {      // the ends' planes, before refining them (GJK) and after
          stale = false;
          lb2 = std::max(lb2, std::min(C.second_order(p, a, W.dq.data(), 1.0, 0.5 * ds),
                                       C.second_order(p, b, W.dq.data(), -1.0, 0.5 * ds)) - S.tol);
          judge();
        }
        if (safe && !loose) {
          if (pr.kind == PAIR_OBSTACLE) R.clearance = std::min(R.clearance, lb);
          break;
        }
        CertNode* up = nullptr;              // refine the nearer end that is not final yet
        if (!a.final[p] && (b.final[p] || da <= db)) up = &a;
        else if (!b.final[p]) up = &b;
        // a pair with a mesh, past its hull levels: the BVH cannot raise the bound (every
        // certificate is the hulls'), so bisect (hull bounds at the midpoint): always for a
        // report (closest_where_hulls_were asks the BVH once), and while that can cover the
        // interval in a few halvings for a check
        if (up && pr.hull && up->level[p] >= kHullLevel && L > S.min_motion && depth + 1 < S.max_depth &&
            R.evals < S.max_evals && (safe || (da >= c && db >= c && kBisectSlack * (da + db - 2 * c) >= L)))
          up = nullptr;
        if (up) {   // a report's obstacle pair with a mesh: from level 1 to its hulls outright
          get(*up, p, up->level[p] + 1 + (tight && pr.hull && up->level[p] == 1));
          stale = second;
          continue;
        }
        if (!safe) {
          if (first_uncovered < 0) first_uncovered = pr.kind;
          if (L < S.min_motion) grazing = true;
          U[nu++] = p;
        } else if (L > S.min_motion && depth + 1 < S.max_depth && R.evals < S.max_evals) {
          U[nu++] = p;                         // safe; bisected for a tighter bound only
        } else {
          R.clearance = std::min(R.clearance, lb);
        }
        break;
      }
    }
    if (nu == 0) return true;
    const double sm = 0.5 * (a.s + b.s);
    if (first_uncovered >= 0) {
      if (grazing || depth + 1 >= S.max_depth) return fail(sm, first_uncovered, CERT_GRAZING);
      if (R.evals >= S.max_evals) return fail(sm, first_uncovered, CERT_BUDGET);
    }
    CertNode& m = W.node(size_t(depth) + 2);
    eval(m, sm);
    if (!interval(a, m, U, nu, depth + 1)) return false;
    return interval(m, b, U, nu, depth + 1);
  }
};

}  // namespace

CertResult Certifier::edge(const double* qa, const double* qb, const CertSettings& s, CertScratch& w) const {
  CertResult r;
  const EdgePath path{qa, qb, chain.n};
  CertRun<EdgePath> run{*this, s, path, w, r, false};
  CertNode &a = w.node(0), &b = w.node(1);
  // an end of the scratch's last edge again (a path's next edge, the next edge from the
  // same start): its bounds are kept, not computed anew
  const int n = chain.n;
  auto at = [n](const CertNode& nd, const double* q) { return std::equal(q, q + n, nd.q.data()); };
  bool ra = false, rb = false;
  if (w.ends_valid && w.ends_tol == s.tol) {
    if (!at(a, qa) && at(b, qa)) std::swap(a, b);
    ra = at(a, qa);
    rb = at(b, qb);
  }
  ra ? run.reuse(a, 0.0) : run.eval(a, 0.0);
  rb ? run.reuse(b, 1.0) : run.eval(b, 1.0);
  for (int j = 0; j < n; ++j) w.dq[j] = qb[j] - qa[j];
  w.ends_valid = true;
  w.ends_tol = s.tol;
  run.interval(a, b, w.all.data(), int(w.all.size()), 0);
  if (r.status == CERT_OK) run.closest_where_hulls_were();
  return r;
}

CertResult Certifier::spline(const SplineData& sp, int first, int last, const CertSettings& s,
                             CertScratch& w) const {
  CertResult r;
  SplinePath path(sp);
  CertRun<SplinePath> run{*this, s, path, w, r, true};
  w.ends_valid = false;     // nodes 0 and 1 are the spans' ends now
  CertNode *a = &w.node(0), *b = &w.node(1);
  bool have_a = false;
  for (int k = std::max(first, sp.p); k < std::min(last, sp.n_ctrl); ++k) {
    if (!(sp.knots[k + 1] > sp.knots[k])) continue;
    path.span = k;
    if (!have_a) run.eval(*a, sp.knots[k]);
    run.eval(*b, sp.knots[k + 1]);
    run.interval(*a, *b, w.all.data(), int(w.all.size()), 0);
    std::swap(a, b);
    have_a = true;
  }
  run.closest_where_hulls_were();
  return r;
}

double Certifier::global_motion(int p, const double* w, double ds) const {
  const double* r = &rate[size_t(p) * chain.n];
  double L = 0.0;
  for (int j = 0; j < chain.n; ++j) L += w[j] * r[j];
  return L * ds;
}

double Certifier::local_motion(int p, const double* w, const CertNode& a, const CertNode& b, double ds) const {
  const int g = pair_geom[p];
  if (g < 0) return kInf;
  const int n = chain.n;
  const double* r = &rate[size_t(p) * n];
  const Vector3d xa = a.P[g].translation(), xb = b.P[g].translation();
  auto perp = [](const Vector3d& x, const Vector3d& o, const Vector3d& u) {
    const Vector3d d = x - o;
    return (d - d.dot(u) * u).norm();
  };
  double la = 0.0, lb = 0.0, drift = 0.0, after = 0.0;
  double wsum = 0.0;       // the bounding sphere's radius counts once per joint that moves g
  for (int j = n - 1; j >= 0; --j) {
    if (r[j] > 0) {
      const double wj = w[j] * (j == 0 ? pair_j0[p] : 1.0);
      la += wj * perp(xa, a.axis_o[j], a.axis_u[j]);
      lb += wj * perp(xb, b.axis_o[j], b.axis_u[j]);
      drift += wj * after;
      wsum += wj;
    }
    after += w[j] * r[j];
  }
  return ds * (std::min(la, lb) + wsum * chain.geoms[g].bound) + 0.5 * ds * ds * drift;
}

double Certifier::second_order(int p, CertNode& e, const double* dq, double sign, double h) const {
  const int j0 = pair_first[p];
  const CertPair& pr = pairs[p];
  const Geom& ga = chain.geoms[pr.a];
  const int B = ga.body, n = chain.n;
  constexpr int kMax = 32;
  if (j0 < 0 || B - j0 > kMax) return -kInf;
  const Part a = part_a(*this, p, e.P.data());
  // the plane at e, once per node: the floor's -z; else the direction of e's bound, or GJK's
  // where the bound had none (rare)
  if (e.plane_stamp[p] != e.gen || std::isnan(e.plane_gap[p])) {
    Vector3d v(0, 0, -1);
    double far = 0.0, gap = -kInf;        // the floor: z >= 0 along -z
    if (pr.kind == PAIR_FLOOR) {
      gap = -support(a, v);
    } else {
      const Part b = part_b(*this, p, e.P.data());
      bool have = e.plane_stamp[p] == e.gen;
      if (have) {
        v = e.plane[p];
      } else if (const Gjk g = gjk(a, b); !g.overlap && g.dist > 0) {
        v = (g.pb - g.pa) / g.dist;
        have = true;
      }
      if (have) far = -support(b, -v) - b.grow, gap = far - support(a, v);
    }
    e.plane_stamp[p] = e.gen;
    e.plane[p] = v, e.plane_b[p] = far, e.plane_gap[p] = gap;
  }
  const double gap0 = e.plane_gap[p];
  if (!(gap0 > -kInf)) return -kInf;
  const Vector3d& v = e.plane[p];
  const Vector3d x = e.P[pr.a].translation();
  const double* rate_g = &geom_rate[size_t(pr.a) * n];
  double D[kMax], w[kMax];
  Vector3d om = Vector3d::Zero(), c = Vector3d::Zero();
  double moved = 0.0, W = 0.0;            // sum_{j >= k} w_j rate_j; sum of all w_j
  for (int k = B - 1; k >= j0; --k) {
    const double q = sign * dq[k];
    w[k - j0] = std::abs(q);
    W += w[k - j0];
    moved += w[k - j0] * rate_g[k];
    D[k - j0] = (x - e.axis_o[k]).norm() + ga.bound + h * moved;
    om += q * e.axis_u[k];
    c += q * e.axis_o[k].cross(e.axis_u[k]);
  }
  double M = 0.0, after = 0.0, wafter = 0.0;   // sum_{j >= k} w_j min(D_j, rate_j); sum_{j >= k} w_j
  for (int k = B - 1; k >= j0; --k) {
    const int i = k - j0;
    after += w[i] * std::min(D[i], rate_g[k]);
    wafter += w[i];
    M += w[i] * (2.0 * (W - wafter) * D[i] + after);
  }
  const double phi = e.plane_b[p] - support(a, v + h * v.cross(om)) - h * v.dot(c);
  return std::min(gap0, phi - 0.5 * M * h * h);
}

namespace {
// f(run, a, b) with the edge qa -> qb's ends evaluated as a and b on a scratch of their own
// (its dq and w set).
template <class F>
void at_edge_ends(const Certifier& c, const double* qa, const double* qb, F f) {
  auto w = c.acquire(0);
  CertResult r;
  const CertSettings s;
  const EdgePath path{qa, qb, c.chain.n};
  CertRun<EdgePath> run{c, s, path, *w, r, false};
  w->forget();
  CertNode &a = w->node(0), &b = w->node(1);
  run.eval(a, 0.0);
  run.eval(b, 1.0);
  for (int j = 0; j < c.chain.n; ++j) w->dq[j] = qb[j] - qa[j];
  path.rates(0.0, 1.0, w->w.data());
  f(run, a, b, *w);
  c.release(std::move(w));
}
}  // namespace

std::vector<double> Certifier::second_order_bounds(const double* qa, const double* qb) const {
  std::vector<double> out(pairs.size());
  at_edge_ends(*this, qa, qb, [&](CertRun<EdgePath>& run, CertNode& a, CertNode& b, CertScratch& w) {
    for (size_t p = 0; p < pairs.size(); ++p) {
      run.get(a, int(p), kFullLevel), run.get(b, int(p), kFullLevel);   // the ends' best planes
      out[p] = std::min(second_order(int(p), a, w.dq.data(), 1.0, 0.5), second_order(int(p), b, w.dq.data(), -1.0, 0.5));
    }
  });
  return out;
}

std::vector<std::array<double, 2>> Certifier::motion_bounds(const double* qa, const double* qb) const {
  std::vector<std::array<double, 2>> out(pairs.size());
  at_edge_ends(*this, qa, qb, [&](CertRun<EdgePath>&, CertNode& a, CertNode& b, CertScratch& w) {
    for (size_t p = 0; p < pairs.size(); ++p) {
      const double global = global_motion(int(p), w.w.data(), 1.0);
      out[p] = {global, std::min(global, local_motion(int(p), w.w.data(), a, b, 1.0))};
    }
  });
  return out;
}

Certifier::Certifier(Certifier&& o) noexcept
    : chain(std::move(o.chain)), shapes(std::move(o.shapes)), obs(std::move(o.obs)), margin(o.margin),
      pairs(std::move(o.pairs)), geom_rate(std::move(o.geom_rate)), rate(std::move(o.rate)),
      pair_geom(std::move(o.pair_geom)), pair_j0(std::move(o.pair_j0)), pair_first(std::move(o.pair_first)),
      pool_(std::move(o.pool_)) {}

Certifier::~Certifier() = default;

std::unique_ptr<CertScratch> Certifier::acquire(int depth) const {
  {
    std::lock_guard<std::mutex> lock(pool_mutex_);
    for (size_t i = 0; i < pool_.size(); ++i)
      if (int(pool_[i]->lists.size()) >= depth + 2) {
        auto w = std::move(pool_[i]);
        pool_.erase(pool_.begin() + long(i));
        return w;
      }
  }
  return std::make_unique<CertScratch>(*this, depth);
}

void Certifier::release(std::unique_ptr<CertScratch> w) const {
  std::lock_guard<std::mutex> lock(pool_mutex_);
  pool_.push_back(std::move(w));
}

void certify_tasks(const Certifier& c, const CertSettings& s, int64_t N, int threads, int64_t per_thread,
                   const std::function<void(int64_t, CertScratch&)>& f, int64_t run) {
  int T = threads > 0 ? threads : hardware_threads();
  T = int(std::min<int64_t>(T, (N + per_thread - 1) / std::max<int64_t>(per_thread, 1)));
  run = std::max<int64_t>(run, 1);
  // a run's tasks on one scratch, forgotten at the run's start: the same results and counts
  // on any number of threads
  auto runs = [&](CertScratch& w, std::atomic<int64_t>& next) {
    for (int64_t i0; (i0 = next.fetch_add(run)) < N;) {
      w.forget();
      for (int64_t i = i0; i < std::min(N, i0 + run); ++i) f(i, w);
    }
  };
  std::atomic<int64_t> next{0};
  if (T <= 1) {
    auto w = c.acquire(s.max_depth);
    runs(*w, next);
    c.release(std::move(w));
    return;
  }
  std::vector<std::thread> pool;
  for (int t = 0; t < T; ++t)
    pool.emplace_back([&] {
      auto w = c.acquire(s.max_depth);
      runs(*w, next);
      c.release(std::move(w));
    });
  for (auto& th : pool) th.join();
}

std::vector<CertResult> certify_edges(const Certifier& c, const double* qa, const double* qb, int64_t E,
                                      const CertSettings& s, int threads) {
  constexpr int64_t kPerThread = 16, kRun = 8;   // a thread costs tens of microseconds to start, as much as a few edges
  const int n = c.chain.n;
  std::vector<CertResult> res(static_cast<size_t>(E));
  certify_tasks(c, s, E, threads, kPerThread,
                [&](int64_t i, CertScratch& w) { res[size_t(i)] = c.edge(qa + i * n, qb + i * n, s, w); },
                E <= kPerThread ? E : kRun);
  return res;
}

}  // namespace armdb
