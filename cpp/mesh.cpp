#include "mesh.h"

#include <fcl/geometry/shape/convex.h>

#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/bvh/detail/BV_fitter.h>
#include <fcl/math/bv/utility.h>
#include <fcl/narrowphase/collision.h>

#include <algorithm>
#include <map>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace armdb {

using Eigen::Isometry3d;
using Eigen::Vector3d;

namespace {

// Sign (+1 / -1, 0 only for a point edge) of orient2d(W[ia], W[ib], p) for p pushed to
// (x + eps, y + eps^2) (simulation of simplicity). The edge is evaluated in vertex-index
// order, so the two triangles sharing it see the same bits: a line through an edge or a
// vertex crosses a closed mesh an even number of times.
inline int edge_side(const Vector3d* W, int ia, int ib, double x, double y) {
  const bool flip = ia > ib;
  if (flip) std::swap(ia, ib);
  const Vector3d& P = W[ia];
  const Vector3d& Q = W[ib];
  double d = (Q.x() - P.x()) * (y - P.y()) - (Q.y() - P.y()) * (x - P.x());
  if (d == 0) d = P.y() - Q.y();
  if (d == 0) d = Q.x() - P.x();
  const int s = d > 0 ? 1 : (d < 0 ? -1 : 0);
  return flip ? -s : s;
}

// Does the perturbed vertical line through (x, y) cross triangle t? If so, z of the
// crossing (at (x, y), clamped to the triangle's z range).
inline bool column_crossing(const Vector3d* W, const std::array<int, 3>& t, double x, double y, double& z) {
  const int s0 = edge_side(W, t[0], t[1], x, y);
  if (s0 == 0 || edge_side(W, t[1], t[2], x, y) != s0 || edge_side(W, t[2], t[0], x, y) != s0) return false;
  const Vector3d &a = W[t[0]], &b = W[t[1]], &c = W[t[2]];
  auto orient = [&](const Vector3d& p, const Vector3d& q) {
    return (q.x() - p.x()) * (y - p.y()) - (q.y() - p.y()) * (x - p.x());
  };
  const double wa = orient(b, c), wb = orient(c, a), wc = orient(a, b), den = wa + wb + wc;
  const double zlo = std::min({a.z(), b.z(), c.z()}), zhi = std::max({a.z(), b.z(), c.z()});
  z = den != 0 ? (wa * a.z() + wb * b.z() + wc * c.z()) / den : 0.5 * (zlo + zhi);
  z = std::clamp(z, zlo, zhi);
  return true;
}

// A projected edge of zero length: the triangle is seen edge-on from z; a perturbed line
// never crosses it (nor its neighbour across that edge, which is edge-on too).
inline bool edge_on(const Vector3d& a, const Vector3d& b, const Vector3d& c) {
  auto same = [](const Vector3d& p, const Vector3d& q) { return p.x() == q.x() && p.y() == q.y(); };
  return same(a, b) || same(b, c) || same(c, a);
}

// The 10 axes a triangle adds to the box axes (normal, edges x unit axes) with its
// projection interval on each; box tests then cost a dot product per axis.
struct TriAxes {
  Vector3d ax[10];
  double pmin[10], pmax[10], rad[10], slack[10];
  int n = 0;
  TriAxes(const Vector3d& a, const Vector3d& b, const Vector3d& c, double half) {
    const Vector3d f[3] = {b - a, c - b, a - c};
    add(f[0].cross(f[1]), a, b, c, half);
    for (int i = 0; i < 3; ++i) {
      add(Vector3d(0, -f[i].z(), f[i].y()), a, b, c, half);
      add(Vector3d(f[i].z(), 0, -f[i].x()), a, b, c, half);
      add(Vector3d(-f[i].y(), f[i].x(), 0), a, b, c, half);
    }
  }
  void add(const Vector3d& A, const Vector3d& a, const Vector3d& b, const Vector3d& c, double half) {
    if (A.x() == 0 && A.y() == 0 && A.z() == 0) return;  // parallel edges: the box axes cover it
    const double p0 = A.dot(a), p1 = A.dot(b), p2 = A.dot(c);
    ax[n] = A;
    pmin[n] = std::min({p0, p1, p2});
    pmax[n] = std::max({p0, p1, p2});
    rad[n] = half * A.cwiseAbs().sum();
    slack[n] = kTouchTol * A.norm();
    ++n;
  }
  // The box of centre C and the given half edge (all of its axes pass by construction).
  bool meets(const Vector3d& C) const {
    for (int m = 0; m < n; ++m) {
      const double d = ax[m].dot(C);
      if (d - rad[m] > pmax[m] + slack[m] || d + rad[m] < pmin[m] - slack[m]) return false;
    }
    return true;
  }
};

}  // namespace

bool triangle_meets_box(const Vector3d& a, const Vector3d& b, const Vector3d& c, const Vector3d& lo,
                        const Vector3d& hi) {
  const Vector3d tlo = a.cwiseMin(b).cwiseMin(c), thi = a.cwiseMax(b).cwiseMax(c);
  if ((tlo.array() > hi.array() + kTouchTol).any() || (thi.array() < lo.array() - kTouchTol).any()) return false;
  const Vector3d C = 0.5 * (lo + hi), h = 0.5 * (hi - lo);
  // a non-cubic box: the triangle's axes with the box's own half extents
  const Vector3d f[3] = {b - a, c - b, a - c};
  Vector3d axes[10];
  int n = 0;
  axes[n++] = f[0].cross(f[1]);
  for (int i = 0; i < 3; ++i) {
    axes[n++] = Vector3d(0, -f[i].z(), f[i].y());
    axes[n++] = Vector3d(f[i].z(), 0, -f[i].x());
    axes[n++] = Vector3d(-f[i].y(), f[i].x(), 0);
  }
  for (int m = 0; m < n; ++m) {
    const Vector3d& A = axes[m];
    const double p0 = A.dot(a - C), p1 = A.dot(b - C), p2 = A.dot(c - C);
    const double r = h.dot(A.cwiseAbs()) + kTouchTol * A.norm();
    if (std::min({p0, p1, p2}) > r || std::max({p0, p1, p2}) < -r) return false;
  }
  return true;
}

namespace {

// The vertex graph of n vertices' triangles (CSR, neighbours ascending, no repeats).
void vertex_graph(int n, const std::vector<std::array<int, 3>>& tris, std::vector<int>& start, std::vector<int>& adj) {
  std::vector<std::pair<int, int>> e;
  e.reserve(6 * tris.size());
  for (const auto& t : tris)
    for (int k = 0; k < 3; ++k) e.emplace_back(t[k], t[(k + 1) % 3]), e.emplace_back(t[(k + 1) % 3], t[k]);
  std::sort(e.begin(), e.end());
  e.erase(std::unique(e.begin(), e.end()), e.end());
  start.assign(n + 1, 0);
  adj.resize(e.size());
  for (size_t k = 0; k < e.size(); ++k) ++start[e[k].first + 1], adj[k] = e[k].second;
  for (int i = 0; i < n; ++i) start[i + 1] += start[i];
}

using Fitter = fcl::detail::BVFitterBase<fcl::OBBRSSd>;

void pack(const fcl::OBBRSSd& b, double* o) {
  Eigen::Map<Eigen::Matrix3d>{o} = b.obb.axis;
  Eigen::Map<Vector3d>{o + 9} = b.obb.To;
  Eigen::Map<Vector3d>{o + 12} = b.obb.extent;
  Eigen::Map<Vector3d>{o + 15} = b.rss.To;
  o[18] = b.rss.l[0], o[19] = b.rss.l[1], o[20] = b.rss.r;
}

struct ReplayFailed {};

// FCL's fitter for internal nodes, each node's volume recorded; a leaf (one triangle) by
// FCL's fit of three points (axes along its longest edge and its normal: no eigen-solve,
// half the nodes), not recorded; by FCL's fitter where that has no orthonormal axes (a
// degenerate triangle).
struct RecordFitter : Fitter {
  fcl::detail::BVFitter<fcl::OBBRSSd> fcl_fit;
  std::vector<double>* out;
  const Vector3d* V = nullptr;
  const fcl::Triangle* T = nullptr;
  explicit RecordFitter(std::vector<double>* o) : out(o) {}
  void set(Vector3d* v, fcl::Triangle* t, fcl::BVHModelType ty) override { V = v, T = t, fcl_fit.set(v, t, ty); }
  void set(Vector3d*, Vector3d*, fcl::Triangle*, fcl::BVHModelType) override {
    throw std::logic_error("mesh BVH: no deformable models");
  }
  fcl::OBBRSSd leaf(unsigned int* idx) {
    const Vector3d ps[3] = {V[T[*idx][0]], V[T[*idx][1]], V[T[*idx][2]]};
    fcl::OBBRSSd b;
    fcl::fit(ps, 3, b);
    auto frame = [](const Eigen::Matrix3d& A) {
      return A.allFinite() && (A.transpose() * A - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-9;
    };
    return frame(b.obb.axis) && frame(b.rss.axis) ? b : fcl_fit.fit(idx, 1);
  }
  fcl::OBBRSSd fit(unsigned int* idx, int n) override {
    if (n == 1) return leaf(idx);
    const fcl::OBBRSSd b = fcl_fit.fit(idx, n);
    if (out) {
      out->resize(out->size() + kFitCols);
      pack(b, out->data() + out->size() - kFitCols);
    }
    return b;
  }
  void clear() override { fcl_fit.clear(); }
};

// The recorded volumes in the order the build asks for them; ReplayFailed where they run
// out or one is not a volume (not finite, axes not orthonormal, negative sizes).
struct ReplayFitter : RecordFitter {
  const double* in;
  int64_t rows, k = 0;
  ReplayFitter(const double* i, int64_t r) : RecordFitter(nullptr), in(i), rows(r) {}
  fcl::OBBRSSd fit(unsigned int* idx, int n) override {
    if (n == 1) return leaf(idx);
    if (k >= rows) throw ReplayFailed{};
    const double* o = in + kFitCols * k++;
    fcl::OBBRSSd b;
    const Eigen::Map<const Eigen::Matrix3d> A(o);
    if (!Eigen::Map<const Eigen::Matrix<double, kFitCols, 1>>(o).allFinite() ||
        !(A.transpose() * A).isApprox(Eigen::Matrix3d::Identity(), 1e-12) || o[12] < 0 || o[13] < 0 || o[14] < 0 ||
        o[18] < 0 || o[19] < 0 || o[20] < 0)
      throw ReplayFailed{};
    b.obb.axis = b.rss.axis = A;
    b.obb.To = Eigen::Map<const Vector3d>(o + 9);
    b.obb.extent = Eigen::Map<const Vector3d>(o + 12);
    b.rss.To = Eigen::Map<const Vector3d>(o + 15);
    b.rss.l[0] = o[18], b.rss.l[1] = o[19], b.rss.r = o[20];
    return b;
  }
};

std::shared_ptr<fcl::BVHModel<fcl::OBBRSSd>> build_bvh(const std::vector<Vector3d>& V,
                                                        const std::vector<std::array<int, 3>>& F,
                                                        std::shared_ptr<Fitter> fitter) {
  auto model = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
  model->bv_fitter = std::move(fitter);
  std::vector<fcl::Triangle> tris;
  tris.reserve(F.size());
  for (const auto& t : F) tris.emplace_back(t[0], t[1], t[2]);
  model->beginModel(int(F.size()), int(V.size()));
  model->addSubModel(V, tris);
  model->endModel();
  model->computeLocalAABB();
  model->bv_fitter = std::make_shared<fcl::detail::BVFitter<fcl::OBBRSSd>>();   // FCL's, for any refit
  return model;
}

}  // namespace

Mesh::Mesh(std::vector<Vector3d> V_, std::vector<std::array<int, 3>> F_, bool closed_, const std::vector<int>& sup,
           const std::vector<std::array<int, 3>>& hull_faces, std::vector<Vector3d> outer_,
           const std::vector<std::array<int, 3>>& outer_faces, const std::vector<Eigen::Vector4d>& outer_planes,
           BvhFits* fits)
    : V(std::move(V_)), F(std::move(F_)), closed(closed_), outer(std::move(outer_)) {
  if (F.empty()) throw std::invalid_argument("mesh has no triangles");
  const int nv = int(V.size());
  for (const auto& t : F)
    for (int v : t)
      if (v < 0 || v >= nv) throw std::invalid_argument("mesh face index out of range");
  lo = Vector3d::Constant(std::numeric_limits<double>::infinity());
  hi = -lo;
  for (const auto& p : V) {
    if (!p.allFinite()) throw std::invalid_argument("mesh vertex is not finite");
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  center = 0.5 * (lo + hi);
  for (const auto& p : V) radius = std::max(radius, (p - center).norm());
  for (int i : sup) {
    if (i < 0 || i >= nv) throw std::invalid_argument("mesh support index out of range");
    support.push_back(V[i]);
  }
  if (support.empty()) support = V;
  if (!hull_faces.empty()) {
    std::vector<int> at(nv, -1);              // vertex index -> its place in support
    for (size_t k = 0; k < sup.size(); ++k) at[sup[k]] = int(k);
    auto faces = std::make_shared<std::vector<int>>();
    faces->reserve(4 * hull_faces.size());
    std::vector<std::array<int, 3>> local;
    local.reserve(hull_faces.size());
    for (const auto& t : hull_faces) {
      faces->push_back(3);
      for (int v : t) {
        if (v < 0 || v >= nv || at[v] < 0) throw std::invalid_argument("mesh hull face uses a vertex not in support");
        faces->push_back(at[v]);
      }
      local.push_back({at[t[0]], at[t[1]], at[t[2]]});
    }
    vertex_graph(int(support.size()), local, hull_start_, hull_adj_);
    hull = std::make_shared<fcl::Convexd>(std::make_shared<const std::vector<Vector3d>>(support),
                                          int(hull_faces.size()), faces);
  }
  if (!outer.empty()) set_outer(outer_faces, outer_planes);

  if (fits && fits->replay) {
    auto replay = std::make_shared<ReplayFitter>(fits->replay, fits->rows);
    try {
      bvh = build_bvh(V, F, replay);
      fits->replayed = replay->k == fits->rows;
    } catch (const ReplayFailed&) {
    }
  }
  if (!fits || !fits->replayed) {
    if (fits && fits->record) fits->record->clear();
    bvh = build_bvh(V, F, std::make_shared<RecordFitter>(fits ? fits->record : nullptr));
  }

  // buckets over local (x, y) for contains(): about 4 triangles' bounds per bucket side
  const int nb = std::clamp(int(std::sqrt(double(F.size()) / 4.0)), 1, 64);
  for (int a = 0; a < 2; ++a) {
    nb_[a] = nb;
    b0_[a] = lo[a];
    bs_[a] = std::max((hi[a] - lo[a]) / nb, 1e-12);
  }
  auto cell = [&](double x, int a) { return std::clamp(int(std::floor((x - b0_[a]) / bs_[a])), 0, nb_[a] - 1); };
  std::vector<int> count(nb * nb + 1, 0);
  for (int pass = 0; pass < 2; ++pass) {
    if (pass == 1) {
      bstart_.assign(nb * nb + 1, 0);
      for (int b = 0; b < nb * nb; ++b) bstart_[b + 1] = bstart_[b] + count[b];
      btri_.assign(bstart_.back(), 0);
      std::fill(count.begin(), count.end(), 0);
    }
    for (int t = 0; t < int(F.size()); ++t) {
      const Vector3d &a = V[F[t][0]], &b = V[F[t][1]], &c = V[F[t][2]];
      const int x0 = cell(std::min({a.x(), b.x(), c.x()}), 0), x1 = cell(std::max({a.x(), b.x(), c.x()}), 0);
      const int y0 = cell(std::min({a.y(), b.y(), c.y()}), 1), y1 = cell(std::max({a.y(), b.y(), c.y()}), 1);
      for (int i = x0; i <= x1; ++i)
        for (int j = y0; j <= y1; ++j) {
          const int bk = i * nb + j;
          if (pass == 1) btri_[bstart_[bk] + count[bk]] = t;
          ++count[bk];
        }
    }
  }
}

// The outer polytope's fcl::Convex, once every hull vertex is shown to lie inside it. The
// triangles must close (every edge in two of them) and each must lie in its plane (n, b:
// n . x + b = 0, n unit), with every outer vertex on the plane's inner side: they are then
// the boundary of the outer vertices' convex hull, the intersection of those inner sides,
// which must hold every hull vertex. All within kOuterTol (the certifier grows the
// polytope by kOuterSlack for it).
void Mesh::set_outer(const std::vector<std::array<int, 3>>& faces, const std::vector<Eigen::Vector4d>& planes) {
  const int no = int(outer.size());
  if (!hull || faces.size() < 4) throw std::invalid_argument("mesh outer polytope: needs a hull and at least 4 faces");
  if (planes.size() != faces.size()) throw std::invalid_argument("mesh outer polytope: one plane per face");
  for (const auto& x : outer)
    if (!x.allFinite()) throw std::invalid_argument("mesh outer polytope: a vertex is not finite");
  std::map<std::pair<int, int>, int> edges;       // undirected edge -> faces using it
  for (const auto& t : faces)
    for (int k = 0; k < 3; ++k) {
      for (int v : t)
        if (v < 0 || v >= no) throw std::invalid_argument("mesh outer polytope: face index out of range");
      ++edges[std::minmax(t[k], t[(k + 1) % 3])];
    }
  for (const auto& [e, c] : edges)
    if (c != 2) throw std::invalid_argument("mesh outer polytope: its faces do not close");
  auto fs = std::make_shared<std::vector<int>>();
  fs->reserve(4 * faces.size());
  for (size_t f = 0; f < faces.size(); ++f) {
    const Vector3d n = planes[f].head<3>();
    const double b = planes[f][3];
    if (!planes[f].allFinite() || std::abs(n.norm() - 1.0) > 1e-9)
      throw std::invalid_argument("mesh outer polytope: a plane's normal is not a unit vector");
    for (int v : faces[f])
      if (std::abs(n.dot(outer[v]) + b) > kOuterTol)
        throw std::invalid_argument("mesh outer polytope: a face is not in its plane");
    for (const auto& x : outer)
      if (n.dot(x) + b > kOuterTol) throw std::invalid_argument("mesh outer polytope: a face is not on its boundary");
    for (const auto& x : support)
      if (n.dot(x) + b > kOuterTol) throw std::invalid_argument("mesh outer polytope does not hold the hull");
    fs->push_back(3);
    for (int v : faces[f]) fs->push_back(v);
  }
  vertex_graph(no, faces, outer_start_, outer_adj_);
  outer_hull = std::make_shared<fcl::Convexd>(std::make_shared<const std::vector<Vector3d>>(outer),
                                              int(faces.size()), fs);
}

namespace {
double lowest_of(const std::vector<Vector3d>& pts, const Isometry3d& T, const Vector3d& n) {
  const Vector3d r = T.linear().transpose() * n;
  double z = std::numeric_limits<double>::infinity();
  for (const auto& v : pts) z = std::min(z, r.dot(v));
  return z + T.translation().dot(n);
}
}  // namespace

int Mesh::climb(const Vector3d& l, int from, bool use_outer) const {
  const auto& P = use_outer ? outer : support;
  const auto &start = use_outer ? outer_start_ : hull_start_, &adj = use_outer ? outer_adj_ : hull_adj_;
  int best = 0;
  double m = -std::numeric_limits<double>::infinity();
  if (adj.empty()) {
    for (int i = 0; i < int(P.size()); ++i) {
      const double d = P[i].dot(l);
      if (d > m) m = d, best = i;
    }
    return best;
  }
  best = std::clamp(from, 0, int(P.size()) - 1);
  m = P[best].dot(l);
  for (int at = -1; at != best;) {
    at = best;
    for (int k = start[at]; k < start[at + 1]; ++k) {
      const double d = P[adj[k]].dot(l);
      if (d > m) m = d, best = adj[k];
    }
  }
  return best;
}

double Mesh::lowest_along(const Isometry3d& T, const Vector3d& n) const { return lowest_of(support, T, n); }

double Mesh::lowest_outer(const Isometry3d& T) const {
  return lowest_of(outer.empty() ? support : outer, T, Vector3d::UnitZ());
}

bool Mesh::contains(const Vector3d& p) const {
  if (!closed) return false;
  if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) return false;
  const int i = std::clamp(int(std::floor((p.x() - b0_[0]) / bs_[0])), 0, nb_[0] - 1);
  const int j = std::clamp(int(std::floor((p.y() - b0_[1]) / bs_[1])), 0, nb_[1] - 1);
  const int bk = i * nb_[1] + j;
  int above = 0;
  for (int q = bstart_[bk]; q < bstart_[bk + 1]; ++q) {
    const auto& t = F[btri_[q]];
    if (edge_on(V[t[0]], V[t[1]], V[t[2]])) continue;
    double z;
    if (column_crossing(V.data(), t, p.x(), p.y(), z) && z > p.z()) ++above;
  }
  return above % 2 == 1;
}

namespace {

// Interior of a closed mesh: per column of the region, the crossings of its centre line;
// a voxel whose centre lies between an odd and the next even crossing is inside (a
// column with an odd count, from a mesh not quite closed, is filled first to last).
void fill_interior(const Mesh& m, const VoxelGrid& g, MeshScratch& s, const int* r0, const int* n,
                   uint8_t* mark) {
  const Vector3d* W = s.W.data();
  const double e = g.edge;
  s.cross.clear();
  for (const auto& t : m.F) {
    const Vector3d &a = W[t[0]], &b = W[t[1]], &c = W[t[2]];
    if (edge_on(a, b, c)) continue;
    const double x0 = std::min({a.x(), b.x(), c.x()}), x1 = std::max({a.x(), b.x(), c.x()});
    const double y0 = std::min({a.y(), b.y(), c.y()}), y1 = std::max({a.y(), b.y(), c.y()});
    const int i0 = std::max(r0[0], int(std::ceil((x0 - g.origin.x()) / e - 0.5)));
    const int i1 = std::min(r0[0] + n[0] - 1, int(std::floor((x1 - g.origin.x()) / e - 0.5)));
    const int j0 = std::max(r0[1], int(std::ceil((y0 - g.origin.y()) / e - 0.5)));
    const int j1 = std::min(r0[1] + n[1] - 1, int(std::floor((y1 - g.origin.y()) / e - 0.5)));
    for (int i = i0; i <= i1; ++i)
      for (int j = j0; j <= j1; ++j) {
        double z;
        if (column_crossing(W, t, g.origin.x() + (i + 0.5) * e, g.origin.y() + (j + 0.5) * e, z))
          s.cross.emplace_back((i - r0[0]) * n[1] + (j - r0[1]), z);
      }
  }
  std::sort(s.cross.begin(), s.cross.end());
  auto fill = [&](int col, double za, double zb) {
    const int k0 = std::max(0, int(std::ceil((za - kTouchTol - g.origin.z()) / e - 0.5)) - r0[2]);
    const int k1 = std::min(n[2] - 1, int(std::floor((zb + kTouchTol - g.origin.z()) / e - 0.5)) - r0[2]);
    for (int k = k0; k <= k1; ++k) mark[size_t(col) * n[2] + k] = 1;
  };
  for (size_t a = 0; a < s.cross.size();) {
    size_t b = a;
    while (b < s.cross.size() && s.cross[b].first == s.cross[a].first) ++b;
    const int col = s.cross[a].first;
    if ((b - a) % 2 == 1) fill(col, s.cross[a].second, s.cross[b - 1].second);
    else
      for (size_t q = a; q < b; q += 2) fill(col, s.cross[q].second, s.cross[q + 1].second);
    a = b;
  }
}

}  // namespace

void rasterize_mesh(const Mesh& m, const Isometry3d& T, const VoxelGrid& g, MeshScratch& s,
                    std::vector<int64_t>& out, double margin) {
  const size_t nv = m.V.size();
  s.W.resize(nv);
  Vector3d wlo = Vector3d::Constant(std::numeric_limits<double>::infinity()), whi = -wlo;
  for (size_t i = 0; i < nv; ++i) {
    s.W[i] = T * m.V[i];
    wlo = wlo.cwiseMin(s.W[i]);
    whi = whi.cwiseMax(s.W[i]);
  }
  const double e = g.edge, h = 0.5 * e, grow = kTouchTol + std::max(0.0, margin);
  // closed boxes: a geometry extreme exactly on a voxel face meets both voxels
  auto first = [&](double x, int a) { return int(std::floor((x - grow - g.origin[a]) / e)); };
  auto last = [&](double x, int a) { return int(std::floor((x + grow - g.origin[a]) / e)); };
  int r0[3], r1[3], n[3];
  for (int a = 0; a < 3; ++a) {
    r0[a] = std::max(0, first(wlo[a], a));
    r1[a] = std::min(g.shape[a] - 1, last(whi[a], a));
    if (r0[a] > r1[a]) return;
    n[a] = r1[a] - r0[a] + 1;
  }
  s.mark.assign(size_t(n[0]) * n[1] * n[2], 0);
  uint8_t* mark = s.mark.data();
  auto at = [&](int i, int j, int k) -> uint8_t& {
    return mark[(size_t(i - r0[0]) * n[1] + (j - r0[1])) * n[2] + (k - r0[2])];
  };
  for (const auto& t : m.F) {
    const Vector3d &a = s.W[t[0]], &b = s.W[t[1]], &c = s.W[t[2]];
    const Vector3d tlo = a.cwiseMin(b).cwiseMin(c), thi = a.cwiseMax(b).cwiseMax(c);
    int lo[3], hi[3], spread = 0;
    bool empty = false;
    for (int x = 0; x < 3; ++x) {
      const int u0 = first(tlo[x], x), u1 = last(thi[x], x);
      spread += u1 > u0;
      lo[x] = std::max(u0, r0[x]);
      hi[x] = std::min(u1, r1[x]);
      empty |= lo[x] > hi[x];
    }
    if (empty) continue;
    if (spread <= 1) {
      // Bounds one voxel thick in two axes: the triangle is connected, so it meets every
      // voxel of that row (each slab holds one of its points).
      for (int i = lo[0]; i <= hi[0]; ++i)
        for (int j = lo[1]; j <= hi[1]; ++j)
          for (int k = lo[2]; k <= hi[2]; ++k) at(i, j, k) = 1;
      continue;
    }
    const TriAxes ax(a, b, c, h + std::max(0.0, margin));
    for (int i = lo[0]; i <= hi[0]; ++i)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int k = lo[2]; k <= hi[2]; ++k) {
          uint8_t& v = at(i, j, k);
          if (!v && ax.meets(g.lo(i, j, k) + Vector3d::Constant(h))) v = 1;
        }
  }
  if (m.closed) fill_interior(m, g, s, r0, n, mark);
  for (int i = r0[0]; i <= r1[0]; ++i)
    for (int j = r0[1]; j <= r1[1]; ++j) {
      const int64_t base = g.id(i, j, 0);
      for (int k = r0[2]; k <= r1[2]; ++k)
        if (at(i, j, k)) out.push_back(base + g.spread[2][k]);
    }
}

BoxCover cover_boxes(const std::vector<std::pair<const Mesh*, Isometry3d>>& parts, double h) {
  if (!(h > 0)) throw std::invalid_argument("cover cell edge must be positive");
  if (parts.empty()) return {};
  Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& [m, P] : parts)
    for (const auto& v : m->V) {
      const Vector3d w = P * v;
      lo = lo.cwiseMin(w);
      hi = hi.cwiseMax(w);
    }
  VoxelGrid g;
  g.origin = lo - Vector3d::Constant(0.5 * h);
  g.edge = h;
  for (int a = 0; a < 3; ++a) g.shape[a] = int(std::ceil((hi[a] - g.origin[a]) / h + 0.5)) + 1;
  g.morton = false;
  g.finalize();
  MeshScratch s;
  std::vector<int64_t> ids;
  for (const auto& [m, P] : parts) rasterize_mesh(*m, P, g, s, ids);
  const int nx = g.shape[0], ny = g.shape[1], nz = g.shape[2];
  std::vector<uint8_t> occ(size_t(nx) * ny * nz, 0);  // 1 occupied, 2 taken by a box
  for (auto id : ids) occ[size_t(id)] = 1;
  auto cell = [&](int i, int j, int k) -> uint8_t& { return occ[(size_t(i) * ny + j) * nz + k]; };
  auto free_run = [&](int i, int j, int k0, int k1) {
    for (int k = k0; k <= k1; ++k)
      if (cell(i, j, k) != 1) return false;
    return true;
  };
  BoxCover out;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) {
        if (cell(i, j, k) != 1) continue;
        int k1 = k, j1 = j, i1 = i;  // grow along z, then y, then x (greedy)
        while (k1 + 1 < nz && cell(i, j, k1 + 1) == 1) ++k1;
        while (j1 + 1 < ny && free_run(i, j1 + 1, k, k1)) ++j1;
        auto plate = [&](int x) {
          for (int y = j; y <= j1; ++y)
            if (!free_run(x, y, k, k1)) return false;
          return true;
        };
        while (i1 + 1 < nx && plate(i1 + 1)) ++i1;
        for (int x = i; x <= i1; ++x)
          for (int y = j; y <= j1; ++y)
            for (int z = k; z <= k1; ++z) cell(x, y, z) = 2;
        Isometry3d P = Isometry3d::Identity();
        const Vector3d lo = g.lo(i, j, k), hi = g.lo(i1, j1, k1) + Vector3d::Constant(h);
        P.translation() = 0.5 * (lo + hi);
        out.pose.push_back(P);
        out.size.push_back(hi - lo);
      }
  return out;
}

bool mesh_collide(const Mesh& m, const Isometry3d& T, const fcl::CollisionGeometryd* other, const Isometry3d& To,
                  const Vector3d& other_point, const Mesh* other_mesh) {
  const bool both_bvh = other->getObjectType() == fcl::OT_BVH;
  // Triangle-primitive pairs go through GJK, whose two solvers each miss some shallow
  // contacts (see fcl_collide); triangle-triangle pairs are exact.
  for (auto solver : {fcl::GST_INDEP, fcl::GST_LIBCCD}) {
    fcl::CollisionRequestd req;
    req.gjk_solver_type = solver;
    fcl::CollisionResultd res;
    fcl::collide(m.bvh.get(), T, other, To, req, res);
    if (res.isCollision()) return true;
    if (both_bvh) break;
  }
  if (m.closed && m.contains(T.inverse() * other_point)) return true;
  if (other_mesh && other_mesh->closed && other_mesh->contains(To.inverse() * (T * m.V[0]))) return true;
  return false;
}

}  // namespace armdb
