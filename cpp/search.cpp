#include "search.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>
#include <tuple>
#include <unordered_map>
#ifdef __SSE2__
#include <emmintrin.h>
#endif

namespace armdb {

namespace {

// The number of nonzero bytes of b[0..n), and of those where z (when given) is zero.
inline void count_row(const uint8_t* b, const uint8_t* z, int64_t n, int32_t& all, int32_t& own) {
  int64_t j = 0;
  int32_t a = 0, o = 0;
#ifdef __SSE2__
  // 16 bytes at a time: each clamped to 0/1, summed by psadbw
  const __m128i one = _mm_set1_epi8(1), zero = _mm_setzero_si128();
  __m128i sa = zero, so = zero;
  for (; j + 16 <= n; j += 16) {
    const __m128i v = _mm_min_epu8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(b + j)), one);
    sa = _mm_add_epi64(sa, _mm_sad_epu8(v, zero));
    if (z) {
      const __m128i w = _mm_min_epu8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(z + j)), one);
      so = _mm_add_epi64(so, _mm_sad_epu8(_mm_andnot_si128(w, v), zero));
    }
  }
  a = int32_t(_mm_cvtsi128_si32(sa) + _mm_cvtsi128_si32(_mm_srli_si128(sa, 8)));
  o = int32_t(_mm_cvtsi128_si32(so) + _mm_cvtsi128_si32(_mm_srli_si128(so, 8)));
#endif
  for (; j < n; ++j) {
    a += b[j] != 0;
    if (z) o += (b[j] != 0) & (z[j] == 0);
  }
  all = a;
  own = z ? o : a;
}

}  // namespace

void point_counts(const uint8_t* blocked, const uint8_t* base, int64_t n123, int64_t n45, int32_t* count,
                  uint8_t* dead) {
  for (int64_t i = 0; i < n123; ++i) {
    int32_t all, own;
    count_row(blocked + i * n45, base ? base + i * n45 : nullptr, n45, all, own);
    count[i] = own;
    dead[i] = all == n45;
  }
}

std::vector<int64_t> astar3(const double* cost, const uint8_t* allowed, const int n[3], int64_t s, int64_t g,
                            double e2, const EdgeSet& forbidden) {
  // Work on a grid padded by one never-allowed layer on every side: no bounds checks.
  const int p0 = n[0] + 2, p1 = n[1] + 2, p2 = n[2] + 2;
  const int64_t P = int64_t(p0) * p1 * p2, q1 = int64_t(p1) * p2, q2 = p2;
  auto pad = [&](int64_t v) { return (v / (int64_t(n[1]) * n[2]) + 1) * q1 + (v / n[2] % n[1] + 1) * q2 + v % n[2] + 1; };
  auto unpad = [&](int64_t v) {
    return ((v / q1 - 1) * n[1] + (v / q2 % p1 - 1)) * n[2] + (v % q2 - 1);
  };
  const double r2 = std::sqrt(2.0), r3 = std::sqrt(3.0);
  int64_t off[26];
  double len[26];
  int k = 0;
  for (int da = -1; da <= 1; ++da)
    for (int db = -1; db <= 1; ++db)
      for (int dc = -1; dc <= 1; ++dc) {
        if ((da | db | dc) == 0) continue;
        const int m = std::abs(da) + std::abs(db) + std::abs(dc);
        off[k] = da * q1 + db * q2 + dc;
        len[k++] = e2 * (m == 1 ? 1.0 : m == 2 ? r2 : r3);
      }
  const int64_t S = pad(s), G = pad(g);
  std::vector<double> c(P, 0.0), h(P, 0.0), best(P, std::numeric_limits<double>::infinity());
  std::vector<uint8_t> open_ok(P, 0);  // may be entered and not yet closed
  std::vector<int64_t> pred(P, -1);
  // Look-ahead: every move enters a point that may be entered, paying its cost (>= cmin)
  // and its step length; at least Chebyshev-distance moves and octile-distance steps remain.
  // Both bounds are consistent, so the first time the goal is popped its path is F-optimal.
  const int64_t N = int64_t(n[0]) * n[1] * n[2];
  double cmin = cost[g];
  for (int64_t v = 0; v < N; ++v)
    if (allowed[v]) cmin = std::min(cmin, cost[v]);
  cmin = std::max(cmin, 0.0);
  const int g0 = int(g / (int64_t(n[1]) * n[2])), g1 = int(g / n[2] % n[1]), g2 = int(g % n[2]);
  for (int a = 0; a < n[0]; ++a)
    for (int b = 0; b < n[1]; ++b)
      for (int cc = 0; cc < n[2]; ++cc) {
        const int64_t v = (int64_t(a) * n[1] + b) * n[2] + cc, pv = (a + 1) * q1 + (b + 1) * q2 + cc + 1;
        int d[3] = {std::abs(a - g0), std::abs(b - g1), std::abs(cc - g2)};
        std::sort(d, d + 3);
        h[pv] = e2 * (r3 * d[0] + r2 * (d[1] - d[0]) + (d[2] - d[1])) + cmin * d[2];
        c[pv] = cost[v];
        open_ok[pv] = allowed[v] || v == g;
      }
  using Item = std::pair<double, int64_t>;  // (f, padded id)
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  best[S] = 0.0;
  heap.push({h[S], S});
  open_ok[S] = 1;
  while (!heap.empty()) {
    const int64_t u = heap.top().second;
    heap.pop();
    if (!open_ok[u]) continue;  // closed already
    if (u == G) break;
    open_ok[u] = 0;
    const double bu = best[u];
    for (int e = 0; e < 26; ++e) {
      const int64_t v = u + off[e];
      if (!open_ok[v]) continue;
      const double nc = bu + c[v] + len[e];
      if (nc < best[v] && (forbidden.empty() || !forbidden.has(unpad(u), unpad(v)))) {
        best[v] = nc;
        pred[v] = u;
        heap.push({nc + h[v], v});
      }
    }
  }
  std::vector<int64_t> path;
  if (!std::isfinite(best[G])) return path;
  for (int64_t v = G; v != -1; v = pred[v]) path.push_back(unpad(v));
  std::reverse(path.begin(), path.end());
  return path;
}

WristGrid::WristGrid(const std::vector<int>& d) : dims(d), stride(d.size()) {
  const int m = int(d.size());
  size = 1;
  for (int i = m - 1; i >= 0; --i) {
    stride[i] = size;
    size *= d[i];
  }
  // every offset in {-1, 0, 1}^m, lexicographic: offset o's base-3 digits, the first axis
  // most significant
  int n_off = 1;
  for (int i = 0; i < m; ++i) n_off *= 3;
  for (int o = 0; o < n_off; ++o)
    for (int i = 0, p = n_off / 3; i < m; ++i, p /= 3) offsets.push_back(o / p % 3 - 1);
}

bool WristGrid::step(const int* x, int o, int* y) const {
  const int m = int(dims.size());
  for (int i = 0; i < m; ++i) {
    y[i] = x[i] + offsets[o * m + i];
    if (y[i] < 0 || y[i] >= dims[i]) return false;
  }
  return true;
}

int64_t WristGrid::flat(const int* x) const {
  int64_t f = 0;
  for (size_t i = 0; i < dims.size(); ++i) f += x[i] * stride[i];
  return f;
}

void WristGrid::coords(int64_t f, int* x) const {
  for (size_t i = 0; i < dims.size(); ++i) {
    x[i] = int(f / stride[i]);
    f %= stride[i];
  }
}

namespace {

constexpr int64_t kFar = std::numeric_limits<int64_t>::max();   // no obstacle on the line yet

// One grid line: d[q] = min over p with f[p] < kFar of f[p] + (q - p)^2, kFar when no p.
// v, z: scratch of n entries (the parabolas of the lower envelope and where each begins).
// The envelope's boundaries are rationals of small integers, so the doubles compare them
// exactly (equal ones round alike; distinct ones differ by far more than a rounding).
void edt_line(const int64_t* f, int n, int64_t* d, int* v, double* z) {
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (f[q] == kFar) continue;
    double s = 0.0;
    while (k >= 0) {
      const int p = v[k];
      s = double((f[q] + int64_t(q) * q) - (f[p] + int64_t(p) * p)) / (2.0 * (q - p));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = k == 0 ? -std::numeric_limits<double>::infinity() : s;
  }
  if (k < 0) {
    std::fill(d, d + n, kFar);
    return;
  }
  for (int q = 0, j = 0; q < n; ++q) {
    while (j < k && z[j + 1] < q) ++j;
    const int64_t e = q - v[j];
    d[q] = f[v[j]] + e * e;
  }
}

}  // namespace

void wrist_obstacles(const uint8_t* points, int K, const WristGrid& wg, uint8_t* obstacle) {
  const int m = int(wg.dims.size());
  const int64_t M = wg.size;
  // a cell by its first corner (all coordinates below dims - 1); its 2^m corners' offsets
  std::vector<int64_t> base, corner(size_t(1) << m, 0);
  for (int c = 0; c < (1 << m); ++c)
    for (int a = 0; a < m; ++a)
      if (c >> a & 1) corner[size_t(c)] += wg.stride[a];
  std::vector<int> x(m, 0);
  for (int64_t i = 0; i < M; ++i) {
    bool cell = true;
    for (int a = 0; a < m; ++a) cell = cell && x[a] < wg.dims[a] - 1;
    if (cell) base.push_back(i);
    for (int a = m - 1; a >= 0 && ++x[a] == wg.dims[a]; --a) x[a] = 0;
  }
  const int need = std::max(1, 1 << (m - 1));
  std::vector<uint8_t> sq(size_t(K) * base.size());
  for (int k = 0; k < K; ++k)
    for (size_t c = 0; c < base.size(); ++c) {
      const uint8_t* p = points + k * M + base[c];
      int n = 0;
      for (const int64_t o : corner) n += p[o] != 0;
      sq[size_t(k) * base.size() + c] = n >= need;
    }
  for (int k = 0; k < K; ++k) {
    uint8_t* ob = obstacle + k * M;
    const uint8_t* own = points + k * M;
    for (int64_t i = 0; i < M; ++i) ob[i] = own[i] != 0;
    const bool inner = K > 2 && k > 0 && k < K - 1;
    for (size_t c = 0; c < base.size(); ++c) {
      const size_t at = size_t(k) * base.size() + c;
      if (!(sq[at] || (inner && (sq[at - base.size()] || sq[at + base.size()])))) continue;
      for (const int64_t o : corner) ob[base[c] + o] = 1;
    }
  }
}

void slice_edt(const uint8_t* obstacle, int K, const WristGrid& wg, double* dist) {
  const int m = int(wg.dims.size());
  const int64_t M = wg.size;
  const int n_max = m ? *std::max_element(wg.dims.begin(), wg.dims.end()) : 1;
  std::vector<int64_t> sq(M), line(n_max), out(n_max);
  std::vector<int> v(n_max);
  std::vector<double> z(n_max);
  for (int k = 0; k < K; ++k) {
    const uint8_t* ob = obstacle + k * M;
    for (int64_t i = 0; i < M; ++i) sq[i] = ob[i] ? 0 : kFar;
    for (int a = 0; a < m; ++a) {
      // the lines along axis a: every index with coordinate a = 0
      const int n = wg.dims[a];
      const int64_t st = wg.stride[a];
      for (int64_t i = 0; i < M; ++i) {
        if (i / st % n) continue;
        for (int q = 0; q < n; ++q) line[q] = sq[i + q * st];
        edt_line(line.data(), n, out.data(), v.data(), z.data());
        for (int q = 0; q < n; ++q) sq[i + q * st] = out[q];
      }
    }
    double* dk = dist + k * M;
    for (int64_t i = 0; i < M; ++i)
      dk[i] = sq[i] == kFar ? std::numeric_limits<double>::infinity() : std::sqrt(double(sq[i]));
  }
}

bool wrist_greedy(const uint8_t* maps, const double* dist, int K, const WristGrid& wg, const int* w0, const int* goal,
                  double cap, const int64_t* cell, const EdgeSet& forbidden, std::vector<int>& out) {
  // candidates: stay, then the other offsets in lexicographic order
  const int m = int(wg.dims.size()), n_off = wg.n_offsets(), stay = n_off / 2;
  const int64_t M = wg.size;
  std::vector<int> x(w0, w0 + m), y(m), best(m);
  out.assign(w0, w0 + m);
  for (int k = 1; k < K; ++k) {
    const int left = K - 1 - k;
    const int64_t base = int64_t(k) * M, from = cell[k - 1] * M + wg.flat(x.data());
    bool found = false;
    double bsafe = 0, btogo = 0;
    for (int c = 0; c < n_off; ++c) {
      const int o = c == 0 ? stay : (c <= stay ? c - 1 : c);
      if (!wg.step(x.data(), o, y.data())) continue;
      const int64_t b = wg.flat(y.data());
      if (maps[base + b]) continue;
      int cheb = 0;
      double togo2 = 0;
      for (int i = 0; i < m; ++i) {
        const int d = std::abs(y[i] - goal[i]);
        cheb = std::max(cheb, d);
        togo2 += double(d) * d;
      }
      if (cheb > left) continue;
      if (!forbidden.empty() && forbidden.has(from, cell[k] * M + b)) continue;
      const double safe = std::min(dist[base + b], cap), togo = std::sqrt(togo2);
      // larger clearance first, then nearer the goal; stay and then order break ties
      if (!found || safe > bsafe || (safe == bsafe && togo < btogo)) {
        found = true;
        best = y;
        bsafe = safe;
        btogo = togo;
      }
    }
    if (!found) return false;
    x = best;
    out.insert(out.end(), x.begin(), x.end());
  }
  return true;
}

bool wrist_dp(const uint8_t* maps, const double* dist, int K, const WristGrid& wg, const int* w0, const int* goal,
              double cap, const int64_t* cell, const EdgeSet& forbidden, double pause_cost, std::vector<int>& out,
              int& kmax) {
  const int m = int(wg.dims.size()), n_off = wg.n_offsets(), stay = n_off / 2;
  const int64_t M = wg.size, N = K * M;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> best(N, inf);
  std::vector<int64_t> pred(N, -1);
  std::vector<uint8_t> done(N, 0);
  auto pen = [&](int64_t st) { return std::max(0.0, cap - std::min(dist[st], cap)); };
  const int64_t S = wg.flat(w0), G = (K - 1) * M + wg.flat(goal);
  using Item = std::pair<double, int64_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  kmax = 0;
  out.clear();
  if (maps[S]) return false;
  best[S] = 0.0;
  heap.push({0.0, S});
  auto relax = [&](int64_t u, int64_t v, double w, int ku, int kv) {
    if (done[v] || maps[v]) return;
    const double nc = best[u] + w;
    if (nc < best[v] && (forbidden.empty() || !forbidden.has(cell[ku] * M + u % M, cell[kv] * M + v % M))) {
      best[v] = nc;
      pred[v] = u;
      heap.push({nc, v});
    }
  };
  std::vector<int> x(m), y(m);
  while (!heap.empty()) {
    const int64_t u = heap.top().second;
    heap.pop();
    if (done[u]) continue;
    done[u] = 1;
    const int k = int(u / M);
    wg.coords(u % M, x.data());
    kmax = std::max(kmax, k);
    if (u == G) break;
    for (int o = 0; o < n_off; ++o) {
      if (!wg.step(x.data(), o, y.data())) continue;
      const bool moved = o != stay;
      const int64_t b = wg.flat(y.data());
      if (k + 1 < K) {
        const int64_t v = (k + 1) * M + b;
        relax(u, v, pen(v) + (moved ? 1e-3 : 0.0) + 1e-6, k, k + 1);
      }
      if (moved) relax(u, k * M + b, pause_cost + pen(k * M + b), k, k);
    }
  }
  if (!done[G]) return false;
  std::vector<int64_t> seq;
  for (int64_t v = G; v != -1; v = pred[v]) seq.push_back(v);
  for (auto it = seq.rbegin(); it != seq.rend(); ++it) {
    out.push_back(int(*it / M));
    wg.coords(*it % M, x.data());
    out.insert(out.end(), x.begin(), x.end());
  }
  return true;
}

namespace {

// SplitMix64: a small, well-mixed generator; seeded by the caller's numpy Generator.
struct Rng {
  uint64_t x;
  uint64_t next() {
    uint64_t z = (x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return double(next() >> 11) * 0x1.0p-53; }
  int64_t below(int64_t m) { return int64_t((unsigned __int128)next() * uint64_t(m) >> 64); }
};

// Exact nearest neighbour among points added one by one (Bentley-Saxe: static KD-trees of
// sizes 2^k, merged on insertion). Ties go to the lowest index, as a linear scan's do.
class NearestIndex {
 public:
  NearestIndex(const std::vector<int64_t>& pts, int d) : pts_(pts), d_(d) {}

  void insert(int64_t idx) {
    std::vector<int64_t> merged{idx};
    size_t k = 0;
    for (; k < blocks_.size() && !blocks_[k].empty(); ++k) {
      merged.insert(merged.end(), blocks_[k].begin(), blocks_[k].end());
      blocks_[k].clear();
    }
    if (k == blocks_.size()) {
      blocks_.emplace_back();
      dims_.emplace_back();
    }
    dims_[k].assign(merged.size(), 0);
    build(merged, dims_[k], 0, int64_t(merged.size()));
    blocks_[k] = std::move(merged);
  }

  // (index, squared distance) of the nearest point to t
  std::pair<int64_t, int64_t> nearest(const int64_t* t) const {
    int64_t best = -1, bd = std::numeric_limits<int64_t>::max();
    for (size_t k = 0; k < blocks_.size(); ++k)
      if (!blocks_[k].empty()) search(blocks_[k], dims_[k], 0, int64_t(blocks_[k].size()), t, best, bd);
    return {best, bd};
  }

 private:
  int64_t c(int64_t idx, int i) const { return pts_[idx * d_ + i]; }

  void build(std::vector<int64_t>& ix, std::vector<uint8_t>& dim, int64_t lo, int64_t hi) {
    if (hi - lo <= 8) return;  // leaves are scanned
    int bi = 0;
    int64_t spread = -1;
    for (int i = 0; i < d_; ++i) {
      int64_t mn = c(ix[lo], i), mx = mn;
      for (int64_t j = lo + 1; j < hi; ++j) {
        mn = std::min(mn, c(ix[j], i));
        mx = std::max(mx, c(ix[j], i));
      }
      if (mx - mn > spread) {
        spread = mx - mn;
        bi = i;
      }
    }
    const int64_t mid = (lo + hi) / 2;
    std::nth_element(ix.begin() + lo, ix.begin() + mid, ix.begin() + hi,
                     [&](int64_t a, int64_t b) { return c(a, bi) < c(b, bi); });
    dim[mid] = uint8_t(bi);
    build(ix, dim, lo, mid);
    build(ix, dim, mid + 1, hi);
  }

  void consider(int64_t idx, const int64_t* t, int64_t& best, int64_t& bd) const {
    int64_t s2 = 0;
    for (int i = 0; i < d_; ++i) s2 += (t[i] - c(idx, i)) * (t[i] - c(idx, i));
    if (s2 < bd || (s2 == bd && idx < best)) {
      bd = s2;
      best = idx;
    }
  }

  void search(const std::vector<int64_t>& ix, const std::vector<uint8_t>& dim, int64_t lo, int64_t hi,
              const int64_t* t, int64_t& best, int64_t& bd) const {
    if (hi - lo <= 8) {
      for (int64_t j = lo; j < hi; ++j) consider(ix[j], t, best, bd);
      return;
    }
    const int64_t mid = (lo + hi) / 2, p = ix[mid];
    const int i = dim[mid];
    consider(p, t, best, bd);
    const int64_t diff = t[i] - c(p, i);
    // points left of mid have coordinate <= c(p, i), right of it >= c(p, i)
    if (diff <= 0) {
      search(ix, dim, lo, mid, t, best, bd);
      if (diff * diff <= bd) search(ix, dim, mid + 1, hi, t, best, bd);
    } else {
      search(ix, dim, mid + 1, hi, t, best, bd);
      if (diff * diff <= bd) search(ix, dim, lo, mid, t, best, bd);
    }
  }

  const std::vector<int64_t>& pts_;
  int d_;
  std::vector<std::vector<int64_t>> blocks_;
  std::vector<std::vector<uint8_t>> dims_;
};

}  // namespace

RrtResult rrt_grid(const uint8_t* blocked, const std::vector<int64_t>& dims, const std::vector<int64_t>& start,
                   const std::vector<int64_t>& goal, uint64_t seed, int64_t iterations, double goal_bias,
                   bool axis_steps, const EdgeSet& forbidden, bool kd_tree) {
  const int d = int(dims.size());
  std::vector<int64_t> stride(d, 1);
  int64_t total = 1;
  for (int i = d - 1; i >= 0; --i) {
    stride[i] = total;
    total *= dims[i];
  }
  auto flat = [&](const int64_t* x) {
    int64_t f = 0;
    for (int i = 0; i < d; ++i) f += x[i] * stride[i];
    return f;
  };
  RrtResult res;
  const int64_t sid = flat(start.data()), gid = flat(goal.data());
  if (sid == gid) {
    res.path = {sid};
    return res;
  }
  const int64_t cap = std::min(iterations + 1, total);
  std::vector<int64_t> nodes(start);  // (n, d) row-major
  std::vector<int64_t> ids{sid}, parent{-1};
  std::unordered_map<int64_t, int64_t> in_tree{{sid, 0}};
  NearestIndex index(nodes, d);
  if (kd_tree) index.insert(0);
  Rng rng{seed};
  std::vector<int64_t> tgt(d), nw(d);
  std::vector<double> ties(d);
  auto finish = [&](int64_t leaf) {
    for (int64_t v = leaf; v >= 0; v = parent[v]) res.path.push_back(ids[v]);
    std::reverse(res.path.begin(), res.path.end());
  };
  for (int64_t it = 0; it < iterations; ++it) {
    const bool to_goal = rng.uniform() < goal_bias;
    for (int i = 0; i < d; ++i) {
      tgt[i] = to_goal ? goal[i] : rng.below(dims[i]);
      ties[i] = rng.uniform() * 1e-3;
    }
    const int64_t n = int64_t(ids.size());
    int64_t near = 0, bestd = std::numeric_limits<int64_t>::max();
    if (kd_tree) {
      std::tie(near, bestd) = index.nearest(tgt.data());
    } else {
      for (int64_t j = 0; j < n; ++j) {
        const int64_t* p = &nodes[j * d];
        int64_t s2 = 0;
        for (int i = 0; i < d; ++i) s2 += (tgt[i] - p[i]) * (tgt[i] - p[i]);
        if (s2 < bestd) {
          bestd = s2;
          near = j;
        }
      }
    }
    if (bestd == 0) continue;
    const int64_t* p = &nodes[near * d];
    std::copy(p, p + d, nw.begin());
    if (axis_steps) {
      int k = -1;
      double bk = -1;
      for (int i = 0; i < d; ++i) {
        const double v = double(std::abs(tgt[i] - p[i])) + ties[i];
        if (v > bk) {
          bk = v;
          k = i;
        }
      }
      nw[k] += tgt[k] > p[k] ? 1 : -1;
    } else {
      for (int i = 0; i < d; ++i) nw[i] += (tgt[i] > p[i]) - (tgt[i] < p[i]);
    }
    const int64_t fid = flat(nw.data());
    if (blocked[fid] || in_tree.count(fid) || forbidden.has(ids[near], fid)) continue;
    nodes.insert(nodes.end(), nw.begin(), nw.end());
    if (kd_tree) index.insert(n);
    ids.push_back(fid);
    parent.push_back(near);
    in_tree.emplace(fid, n);
    res.iterations = it + 1;
    res.nodes = n + 1;
    if (fid == gid) {
      finish(n);
      return res;
    }
    if (n + 1 >= cap) return res;
  }
  res.iterations = iterations;
  res.nodes = int64_t(ids.size());
  return res;
}

}  // namespace armdb
