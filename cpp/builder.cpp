#include "builder.h"

#include <fcl/geometry/shape/box.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "mesh.h"

namespace armdb {

using Eigen::Isometry3d;
using Eigen::Vector3d;

int64_t JointGrid::size() const { return size_from(0); }

std::vector<int64_t> JointGrid::free_near(const double* q, double step, int radius, const uint8_t* blocked) const {
  const int n = int(values.size());
  std::vector<int64_t> lo(n), len(n), stride(n), inner(n);   // box corner and sizes; grid and box strides
  int64_t cells = 1;
  for (int i = n - 1; i >= 0; --i) {
    const int64_t m = int64_t(values[i].size());
    const double f = (q[i] - values[i][0]) / step;
    lo[i] = std::max<int64_t>(int64_t(std::floor(f + 1e-9)) - radius, 0);
    len[i] = std::max<int64_t>(std::min<int64_t>(int64_t(std::ceil(f - 1e-9)) + radius, m - 1) - lo[i] + 1, 0);
    stride[i] = i == n - 1 ? 1 : stride[i + 1] * int64_t(values[i + 1].size());
    inner[i] = cells;
    cells *= len[i];
  }
  std::vector<std::pair<int64_t, int64_t>> keyed;   // (squared distance in kSnapTie units, box cell)
  std::vector<int64_t> k(n, 0);                     // the box cell's index, C order
  for (int64_t c = 0; c < cells; ++c) {
    int64_t id = 0;
    double d2 = 0.0;
    for (int i = 0; i < n; ++i) {
      id += (lo[i] + k[i]) * stride[i];
      const double e = values[i][lo[i] + k[i]] - q[i];
      d2 += e * e;
    }
    if (!blocked[id]) keyed.emplace_back(std::llround(d2 / kSnapTie), c);
    for (int i = n - 1; i >= 0 && ++k[i] == len[i]; --i) k[i] = 0;
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<int64_t> out;
  out.reserve(keyed.size() * n);
  for (const auto& kc : keyed)
    for (int i = 0; i < n; ++i) out.push_back(lo[i] + kc.second / inner[i] % len[i]);
  return out;
}
int64_t JointGrid::size_from(int j) const {
  int64_t s = 1;
  for (size_t k = j; k < values.size(); ++k) s *= int64_t(values[k].size());
  return s;
}

CSR pairs_to_csr(int64_t rows, const std::vector<Pair>& pairs) {
  CSR out;
  out.indptr.assign(rows + 1, 0);
  for (const auto& p : pairs) ++out.indptr[p.first + 1];
  for (int64_t r = 0; r < rows; ++r) out.indptr[r + 1] += out.indptr[r];
  out.ids.resize(pairs.size());
  // indptr[r] serves as row r's write cursor, then is shifted back: no second array
  for (const auto& p : pairs) out.ids[out.indptr[p.first]++] = p.second;
  for (int64_t r = rows; r > 0; --r) out.indptr[r] = out.indptr[r - 1];
  out.indptr[0] = 0;
  return out;
}

CSR merge_csr(const std::vector<const CSR*>& parts) {
  CSR out;
  if (parts.empty()) return out;
  const int64_t rows = int64_t(parts[0]->indptr.size()) - 1;
  out.indptr.assign(rows + 1, 0);
  size_t total = 0;
  for (auto* p : parts) total += p->ids.size();
  out.ids.resize(total);
  int64_t w = 0;
  for (int64_t r = 0; r < rows; ++r) {
    out.indptr[r] = w;
    for (auto* p : parts) {
      const int64_t a = p->indptr[r], b = p->indptr[r + 1];
      std::copy(p->ids.begin() + a, p->ids.begin() + b, out.ids.begin() + w);
      w += b - a;
    }
  }
  out.indptr[rows] = w;
  return out;
}

namespace {

void sorted_union(const std::vector<const std::vector<int64_t>*>& lists, std::vector<int64_t>& out) {
  out.clear();
  for (auto* l : lists) out.insert(out.end(), l->begin(), l->end());
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
}

// Rasterize one raster geometry posed at P (meshes through the mesh kernel).
void rasterize_geom(const Geom& ge, const Isometry3d& P, const VoxelGrid& vg, MeshScratch& ms,
                    std::vector<int64_t>& out) {
  if (ge.kind == MESH) rasterize_mesh(*ge.mesh, P, vg, ms, out);
  else rasterize(ge.kind, P, ge.size, ge.bound, vg, out);
}

struct Raster {
  const Chain& c;
  const JointGrid& g;
  const VoxelGrid& vg;
  int n, n23;
  std::vector<Isometry3d> F;
  std::vector<double> q;
  std::vector<std::vector<int64_t>> lists;  // voxels of each depth's geometry at the current prefix
  std::vector<int64_t> u;
  std::vector<Pair> p23, p45;
  std::vector<const std::vector<int64_t>*> ls;
  MeshScratch ms;
  int lo[2], hi[2];         // index ranges of joints 1 and 2; the others run over all values
  const Cancel* cancel;

  Raster(const Chain& c_, const JointGrid& g_, const VoxelGrid& vg_, int i1, int q2_lo, int q2_hi,
         const Cancel* cancel_)
      : c(c_), g(g_), vg(vg_), n(c_.n), n23(std::min(3, c_.n)), F(c_.bodies()), q(c_.n, 0.0), lists(c_.n + 1),
        lo{i1, q2_lo}, hi{i1 + 1, q2_hi}, cancel(cancel_) {
    F[0] = Isometry3d::Identity();
  }

  void body(int d) {
    lists[d].clear();
    const auto& R = c.raster();
    for (int gi : c.depth_occ[d]) rasterize_geom(R[gi], F[R[gi].body] * R[gi].pose, vg, ms, lists[d]);
  }

  void emit(int b0, int b1, int64_t id, std::vector<Pair>& pairs) {
    ls.clear();
    for (int b = b0; b <= b1; ++b) ls.push_back(&lists[b]);
    sorted_union(ls, u);
    for (int64_t v : u) pairs.emplace_back(uint32_t(v), uint32_t(id));
  }

  void rec(int d, int64_t prefix) {
    const int nk = int(g.values[d].size());
    const int k0 = d < 2 ? lo[d] : 0, k1 = d < 2 ? std::min(hi[d], nk) : nk;
    for (int k = k0; k < k1; ++k) {
      if (d + 2 < n) poll(cancel);
      q[d] = g.values[d][k];
      F[d + 1] = c.step(F[d], d, q[d]);
      if (!c.mimic.empty()) c.mimic_frames(d + 1, q.data(), F.data());
      body(d + 1);
      const int64_t id = prefix * nk + k;
      if (d + 1 == n23) emit(1, n23, id, p23);
      if (d + 1 == n) {
        if (n > 3) emit(4, n, id, p45);
      } else {
        rec(d + 1, id);
      }
    }
  }
};

}  // namespace

TaskResult raster_task(const Chain& c, const ChainShapes& cs, const JointGrid& g, const VoxelGrid& vg, int i1,
                       int q2_lo, int q2_hi, bool self, const Cancel* cancel) {
  // Rasterize with x-major ids (each body's voxels come out sorted, which keeps the
  // per-configuration unions cheap), then renumber the pairs into vg's ids.
  VoxelGrid flat = vg;
  flat.morton = false;
  flat.finalize();
  if (std::max(vg.size(), flat.size()) > int64_t(UINT32_MAX))
    throw std::invalid_argument("the voxel grid has more than 2^32 voxel ids");
  Raster r(c, g, flat, i1, q2_lo, q2_hi, cancel);
  r.rec(0, 0);
  if (vg.morton) {
    int i, j, k;
    for (auto* ps : {&r.p23, &r.p45})
      for (auto& p : *ps) {
        flat.index(p.first, i, j, k);
        p.first = uint32_t(vg.id(i, j, k));
      }
  }
  TaskResult out;
  out.layer23 = pairs_to_csr(vg.size(), r.p23);
  out.layer45 = pairs_to_csr(vg.size(), r.p45);
  if (self) out.self = self_task(c, cs, g, i1, q2_lo, q2_hi, cancel);
  return out;
}

std::vector<uint8_t> self_task(const Chain& c, const ChainShapes& cs, const JointGrid& g, int i1, int q2_lo,
                               int q2_hi, const Cancel* cancel) {
  const int n = c.n;
  const int64_t per_q2 = n > 1 ? g.size_from(2) : 1;
  const int64_t first = n > 1 ? int64_t(q2_lo) * per_q2 : 0;
  const int64_t m = n > 1 ? int64_t(std::max(0, q2_hi - q2_lo)) * per_q2 : 1;
  std::vector<uint8_t> out(m, 0);
  std::vector<double> q(n);
  ChainData data;
  q[0] = g.values[0][i1];
  for (int64_t t = 0; t < m; ++t) {
    if ((t & 1023) == 0) poll(cancel);
    int64_t r = first + t;
    for (int j = n - 1; j >= 1; --j) {
      const int64_t s = int64_t(g.values[j].size());
      q[j] = g.values[j][r % s];
      r /= s;
    }
    out[t] = hits_self(c, cs, q.data(), data) ? 1 : 0;
  }
  return out;
}

double rest_reach(const Chain& c, int body) {
  double best = 0.0;
  for (const auto& ge : c.raster()) {
    if (ge.body < body) continue;
    double d = 0.0;
    for (int k = body; k < ge.body; ++k) d += c.origins[k].translation().norm();
    best = std::max(best, d + ge.pose.translation().norm() + ge.bound);
  }
  return best;
}

namespace {
// n unit; a mesh by its bounding sphere (about its pose's origin)
double extent_along(const Geom& ge, const Vector3d& n) {
  return ge.kind == MESH ? ge.bound : half_extent(ge.kind, ge.pose.linear(), ge.size, n);
}
}  // namespace

double plane_halfwidth(const Chain& c) {
  // Bodies >= 2 in joint 2's frame: while every joint rotates about an axis parallel to
  // joint 2's, offsets along that axis are fixed; after the first other axis, only
  // distances are.
  if (c.n < 2) return 0.0;
  Vector3d nloc = c.axes[1];
  bool exact = true;
  double lat = 0.0, W = 0.0;
  for (int b = 2; b <= c.n; ++b) {
    for (int gi : c.depth_occ[b]) {
      const Geom& ge = c.raster()[gi];
      const double w = exact ? std::abs(nloc.dot(ge.pose.translation())) + extent_along(ge, nloc)
                             : ge.pose.translation().norm() + ge.bound;
      W = std::max(W, lat + w);
    }
    if (b < c.n) {
      const Vector3d t = c.origins[b].translation();
      lat += exact ? std::abs(nloc.dot(t)) : t.norm();
      if (exact) {
        nloc = c.origins[b].linear().transpose() * nloc;
        if (c.axes[b].cross(nloc).norm() > 1e-9) exact = false;
      }
    }
  }
  return W;
}

namespace {

struct VoxelSearch {
  const Chain& c;
  const JointGrid& g;
  int n, scheme;
  std::vector<std::vector<int>> groups;
  std::vector<double> reach;  // reach[b]: rest_reach(c, b)
  double W;
  // current voxel
  Vector3d lo, hi, vc;
  double hd;
  std::shared_ptr<fcl::Boxd> vbox;
  Isometry3d vT;
  std::vector<uint8_t> m23, m45;
  std::vector<int64_t> t23, t45;  // touched
  std::vector<Isometry3d> F;
  std::vector<int> idx;
  std::vector<std::shared_ptr<fcl::CollisionGeometryd>> shapes;  // of the raster geometry
  VoxelGrid one;                                                // the current voxel alone
  MeshScratch ms;
  std::vector<int64_t> mesh_ids;
  const Cancel* cancel;

  VoxelSearch(const Chain& c_, const JointGrid& g_, int scheme_, double edge, const Cancel* cancel_)
      : c(c_), g(g_), n(c_.n), scheme(scheme_), F(c_.n + 1), idx(c_.n, 0), cancel(cancel_) {
    for (const auto& ge : c.raster())
      shapes.push_back(ge.kind == MESH ? ge.mesh->bvh : make_shape(ge.kind, ge.size));
    one.edge = edge;
    one.shape[0] = one.shape[1] = one.shape[2] = 1;
    one.finalize();
    std::vector<int> a, b2, b3;
    const int split = (scheme == S_1_234_5) ? 4 : 3;
    groups.push_back({0});
    for (int j = 1; j < std::min(split, n); ++j) a.push_back(j);
    for (int j = split; j < n; ++j) b2.push_back(j);
    if (!a.empty()) groups.push_back(a);
    if (!b2.empty()) groups.push_back(b2);
    for (int b = 0; b <= n; ++b) reach.push_back(rest_reach(c, b));
    W = plane_halfwidth(c);
    m23.assign(n >= 3 ? g.size() / g.size_from(3) : 0, 0);
    m45.assign(g.size(), 0);
    F[0] = Isometry3d::Identity();
    vbox = std::make_shared<fcl::Boxd>(edge, edge, edge);
    hd = 0.5 * std::sqrt(3.0) * edge;
  }

  bool body_meets(int b) {
    for (int gi : c.depth_occ[b]) {
      const Geom& ge = c.raster()[gi];
      const Isometry3d P = F[b] * ge.pose;
      if ((P.translation() - vc).norm() > ge.bound + hd + kTouchTol) continue;
      if (ge.kind != MESH ? meets_box(ge.kind, P, ge.size, lo, hi) : mesh_meets_voxel(ge, P)) return true;
    }
    return false;
  }

  // A mesh against the current voxel: the mesh kernel on a one-voxel grid.
  bool mesh_meets_voxel(const Geom& ge, const Isometry3d& P) {
    one.origin = lo;
    mesh_ids.clear();
    rasterize_mesh(*ge.mesh, P, one, ms, mesh_ids);
    return !mesh_ids.empty();
  }

  bool body_meets_fcl(int b) {
    for (int gi : c.depth_occ[b]) {
      const Geom& ge = c.raster()[gi];
      const Isometry3d P = F[b] * ge.pose;
      if (ge.kind == MESH) {
        if ((P.translation() - vc).norm() > ge.bound + hd + kTouchTol) continue;
        if (mesh_collide(*ge.mesh, P, vbox.get(), vT, vc, nullptr)) return true;
        continue;
      }
      const AABB bb = world_aabb(ge.kind, P, ge.size);
      if ((bb.lo.array() > hi.array() + kTouchTol).any() || (bb.hi.array() < lo.array() - kTouchTol).any()) continue;
      if (fcl_collide(shapes[gi].get(), P, vbox.get(), vT)) return true;
    }
    return false;
  }

  int64_t prefix_id(int upto) const {  // id over joints 0..upto-1
    int64_t id = 0;
    for (int j = 0; j < upto; ++j) id = id * int64_t(g.values[j].size()) + idx[j];
    return id;
  }

  void hit(int b) {
    if (b <= 3) {
      // body b depends on joints 0..b-1 only: every (q1,q2,q3) with this prefix is hit
      const int n3 = std::min(3, n);
      int64_t span = 1;
      for (int j = b; j < n3; ++j) span *= int64_t(g.values[j].size());
      const int64_t base = prefix_id(b) * span;
      for (int64_t id = base; id < base + span; ++id)
        if (!m23[id]) { m23[id] = 1; t23.push_back(id); }
    } else {
      const int64_t base = prefix_id(b) * g.size_from(b);
      for (int64_t id = base; id < base + g.size_from(b); ++id)
        if (!m45[id]) { m45[id] = 1; t45.push_back(id); }
    }
  }

  // Enumerate the joints of group L as one unit, then prune and descend.
  void level(int L, int q1_lo, int q1_hi) {
    const auto& G = groups[L];
    std::vector<int> k(G.size(), 0);
    std::vector<int> kmax;
    for (int j : G) kmax.push_back(int(g.values[j].size()));
    if (G[0] == 0) { k[0] = q1_lo; kmax[0] = q1_hi; }
    while (true) {
      for (size_t t = 0; t < G.size(); ++t) idx[G[t]] = k[t];
      for (int j : G) {
        F[j + 1] = c.step(F[j], j, g.values[j][idx[j]]);
        if (body_meets(j + 1)) hit(j + 1);
      }
      if (L + 1 < int(groups.size())) {
        const int j0 = groups[L + 1][0];
        const Isometry3d J = F[j0] * c.origins[j0];
        const Vector3d d = vc - J.translation();
        bool near = d.norm() <= reach[j0 + 1] + hd + kTouchTol;
        if (near && j0 == 1) near = std::abs((J.linear() * c.axes[1]).dot(d)) <= W + hd + kTouchTol;
        if (near) level(L + 1, q1_lo, q1_hi);
      }
      // odometer over the group's joints, last fastest
      int t = int(G.size()) - 1;
      while (t >= 0) {
        if (++k[t] < kmax[t]) break;
        k[t] = (t == 0 && G[0] == 0) ? q1_lo : 0;
        --t;
      }
      if (t < 0) break;
    }
  }

  void brute(int d, int q1_lo, int q1_hi) {
    const int lo_k = d == 0 ? q1_lo : 0, hi_k = d == 0 ? q1_hi : int(g.values[d].size());
    for (int k = lo_k; k < hi_k; ++k) {
      if (d < 2) poll(cancel);
      idx[d] = k;
      F[d + 1] = c.step(F[d], d, g.values[d][k]);
      if (d + 1 < n) { brute(d + 1, q1_lo, q1_hi); continue; }
      for (int b = 1; b <= n; ++b)
        if (body_meets_fcl(b)) hit(b);
    }
  }

  void run(const Vector3d& lo_, double edge, int q1_lo, int q1_hi) {
    lo = lo_;
    hi = lo_ + Vector3d::Constant(edge);
    vc = lo_ + Vector3d::Constant(0.5 * edge);
    vT = Isometry3d::Identity();
    vT.translation() = vc;
    for (auto id : t23) m23[id] = 0;
    for (auto id : t45) m45[id] = 0;
    t23.clear();
    t45.clear();
    if (scheme == S_BRUTE) brute(0, q1_lo, q1_hi);
    else level(0, q1_lo, q1_hi);
    std::sort(t23.begin(), t23.end());
    std::sort(t45.begin(), t45.end());
  }
};

}  // namespace

VoxelSets voxel_task(const Chain& c, const JointGrid& g, const VoxelGrid& vg,
                     const std::vector<int64_t>& voxels, int scheme, int q1_lo, int q1_hi, const Cancel* cancel) {
  if (!c.mimic.empty()) throw std::invalid_argument("the voxel-centric schemes do not handle mimic bodies; use raster");
  VoxelSearch s(c, g, scheme, vg.edge, cancel);
  std::vector<Pair> p23, p45;
  for (size_t r = 0; r < voxels.size(); ++r) {
    poll(cancel);
    int i, j, k;
    if (!vg.index(voxels[r], i, j, k)) continue;   // a Morton id that is no voxel: empty row
    s.run(vg.lo(i, j, k), vg.edge, q1_lo, q1_hi);
    for (auto id : s.t23) p23.emplace_back(uint32_t(r), uint32_t(id));
    for (auto id : s.t45) p45.emplace_back(uint32_t(r), uint32_t(id));
  }
  return {pairs_to_csr(int64_t(voxels.size()), p23), pairs_to_csr(int64_t(voxels.size()), p45)};
}

std::vector<int64_t> voxelize(int kind, const Isometry3d& T, const Vector3d& size, const VoxelGrid& vg) {
  std::vector<int64_t> out;
  rasterize(kind, T, size, bounding_radius(kind, size), vg, out);
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<int64_t> voxelize_all(const int* kinds, const double* poses, const double* sizes, size_t m,
                                  const Isometry3d& W, const VoxelGrid& vg, const int32_t* cols) {
  std::vector<int64_t> out;
  for (size_t i = 0; i < m; ++i) {
    const Vector3d s(sizes[3 * i], sizes[3 * i + 1], sizes[3 * i + 2]);
    rasterize(kinds[i], W * pose_of(poses + 16 * i), s, bounding_radius(kinds[i], s), vg, out, cols);
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

}  // namespace armdb
