#include "shortcut.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "kinematics.h"

namespace armdb {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The path being shortened: vertices P (m x n) and per edge its certificate and TCP length.
struct Path {
  int n = 0;
  std::vector<double> P, clear, seen, L;
  int64_t m() const { return int64_t(P.size()) / n; }
  const double* at(int64_t i) const { return P.data() + size_t(i) * n; }
  double* at(int64_t i) { return P.data() + size_t(i) * n; }
};

double norm_diff(const double* a, const double* b, int n) {
  double s = 0.0;
  for (int j = 0; j < n; ++j) s += (a[j] - b[j]) * (a[j] - b[j]);
  return std::sqrt(s);
}

double total(const std::vector<double>& x) { return std::accumulate(x.begin(), x.end(), 0.0); }

double joint_length(const Path& p) {
  double s = 0.0;
  for (int64_t i = 0; i + 1 < p.m(); ++i) s += norm_diff(p.at(i + 1), p.at(i), p.n);
  return s;
}

struct Passes {
  const Certifier& C;
  const ShortcutParams& prm;
  const double *lo, *hi;
  int n;
  ShortcutResult& out;
  std::vector<Eigen::Isometry3d> F;
  std::vector<double> q;

  double tcp(const double* a, const double* b) { return tcp_length(C.chain, a, b, prm.tcp_step, F, q); }

  Eigen::Vector3d point(const double* x) {
    F.resize(C.chain.bodies());
    return tcp_point(C.chain, x, F.data());
  }

  // Certify the edges qa[i] -> qb[i] (E x n) in one batch, as a certify_edges call does.
  void certify(const std::vector<double>& qa, const std::vector<double>& qb, std::vector<uint8_t>& ok,
               std::vector<double>& cl, std::vector<double>& se) {
    const int64_t E = int64_t(qa.size()) / n;
    const std::vector<CertResult> res = certify_edges(C, qa.data(), qb.data(), E, CertSettings(), prm.threads);
    ok.resize(size_t(E)), cl.resize(size_t(E)), se.resize(size_t(E));
    for (int64_t i = 0; i < E; ++i) {
      ok[size_t(i)] = res[size_t(i)].status == CERT_OK;
      cl[size_t(i)] = res[size_t(i)].clearance;
      se[size_t(i)] = res[size_t(i)].seen;
      out.evals += res[size_t(i)].evals;
    }
    out.n_edges += E;
  }

  // Edge a -> b as k equal pieces: their starts and ends (k x n each; the last ends at b exactly).
  void split_edge(const double* a, const double* b, int64_t k, double* qa, double* qb) const {
    for (int64_t i = 0; i < k; ++i)
      for (int j = 0; j < n; ++j) {
        const double d = b[j] - a[j];
        qa[size_t(i) * n + j] = a[j] + double(i) / double(k) * d;
        qb[size_t(i) * n + j] = i + 1 == k ? b[j] : a[j] + double(i + 1) / double(k) * d;
      }
  }

  // One edge a -> b; as pieces (prm.split > 0) when `pieces`: accepted when every piece is,
  // its certificate theirs merged, and theirs kept (ShortcutResult::pieces).
  bool edge(const double* a, const double* b, bool pieces, double& cl, double& se) {
    std::vector<double> qa(a, a + n), qb(b, b + n);
    int64_t k = 1;
    if (pieces && prm.split > 0) {
      k = edge_pieces(a, b, n, prm.split);
      qa.resize(size_t(k) * n), qb.resize(size_t(k) * n);
      split_edge(a, b, k, qa.data(), qb.data());
    }
    std::vector<uint8_t> ok;
    std::vector<double> c0, c1;
    certify(qa, qb, ok, c0, c1);
    const bool all = std::all_of(ok.begin(), ok.end(), [](uint8_t x) { return x != 0; });
    cl = *std::min_element(c0.begin(), c0.end());
    se = *std::min_element(c1.begin(), c1.end());
    if (all && k > 1) out.pieces.push_back({std::vector<double>(a, a + n), std::vector<double>(b, b + n), c0, c1});
    return all;
  }

  // Vertices that coincide with the one before them dropped, with the zero-length edge to
  // them (the exact goal stays: the vertex before it goes instead).
  void drop_repeats(Path& p) {
    std::vector<int64_t> edge;
    for (int64_t i = 0; i + 1 < p.m(); ++i)
      if (norm_diff(p.at(i + 1), p.at(i), n) > prm.same_tol) edge.push_back(i);
    if (int64_t(edge.size()) == p.m() - 1) return;
    std::vector<int64_t> vert{0};
    for (int64_t e : edge) vert.push_back(e + 1);
    if (vert.back() != p.m() - 1 && vert.size() > 1) vert.back() = p.m() - 1;
    Path r;
    r.n = n;
    for (int64_t v : vert) r.P.insert(r.P.end(), p.at(v), p.at(v) + n);
    for (int64_t e : edge) r.clear.push_back(p.clear[e]), r.seen.push_back(p.seen[e]), r.L.push_back(p.L[e]);
    p = std::move(r);
  }

  void greedy(Path& p, double l_goal) {
    const int64_t m = p.m();
    std::vector<double> cumL(size_t(m), 0.0);
    for (int64_t i = 1; i < m; ++i) cumL[i] = cumL[i - 1] + p.L[i - 1];
    Path r;
    r.n = n;
    r.P.assign(p.at(0), p.at(0) + n);
    int64_t i = 0;
    while (i < m - 1) {
      int64_t nxt = i + 1;
      double c_cl = p.clear[i], c_se = p.seen[i], l_nxt = p.L[i];
      // the goal alone first, then the others farthest first
      for (int pass = 0; pass < 2 && nxt == i + 1; ++pass) {
        const bool first = pass == 0;
        const int64_t j_hi = first ? m - 1 : m - 2, j_lo = first ? m - 1 : i + 2;
        for (int64_t j = j_hi; j >= j_lo && j >= i + 2; --j) {
          const double l = first && i == 0 ? l_goal : tcp(p.at(i), p.at(j));
          if (!(l <= cumL[j] - cumL[i])) continue;
          double cl, se;
          if (edge(p.at(i), p.at(j), first, cl, se)) {
            nxt = j, c_cl = cl, c_se = se, l_nxt = l;
            break;
          }
        }
      }
      r.P.insert(r.P.end(), p.at(nxt), p.at(nxt) + n);
      r.clear.push_back(c_cl), r.seen.push_back(c_se), r.L.push_back(l_nxt);
      i = nxt;
    }
    p = std::move(r);
  }

  // Corner cuts (plan/shortcut.py's _cut); returns the vertices cut.
  int cut(Path& p) {
    const int64_t m = p.m(), K = m - 2;
    const auto& f = prm.cut_steps;
    const int Fn = int(f.size());
    if (K < 1) return 0;
    std::vector<double> u(size_t(K * Fn) * n), w(size_t(K * Fn) * n), lt(size_t(K * Fn) * 3);
    std::vector<uint8_t> todo(size_t(K * Fn), 0);
    for (int64_t k = 0; k < K; ++k) {
      const double *a = p.at(k), *v = p.at(k + 1), *b = p.at(k + 2);
      const double jl = norm_diff(a, v, n) + norm_diff(b, v, n);
      for (int t = 0; t < Fn; ++t) {
        double* uk = &u[size_t(k * Fn + t) * n];
        double* wk = &w[size_t(k * Fn + t) * n];
        for (int j = 0; j < n; ++j) uk[j] = v[j] + f[t] * (a[j] - v[j]), wk[j] = v[j] + f[t] * (b[j] - v[j]);
        double* l3 = &lt[size_t(k * Fn + t) * 3];
        l3[0] = tcp(uk, wk), l3[1] = tcp(uk, v), l3[2] = tcp(v, wk);
        const double saved_j = f[t] * jl - norm_diff(wk, uk, n);
        todo[size_t(k * Fn + t)] = l3[0] <= l3[1] + l3[2] &&
                                   l3[1] + l3[2] - l3[0] + prm.tcp_per_rad * saved_j > prm.cut_min_gain;
      }
    }
    std::vector<int> choice(size_t(K), -1);
    std::vector<double> ccl(size_t(K), 0.0), cse(size_t(K), 0.0);
    for (;;) {
      std::vector<int64_t> ks;
      std::vector<int> fs;
      std::vector<double> qa, qb;
      for (int64_t k = 0; k < K; ++k)
        for (int t = 0; t < Fn; ++t)
          if (todo[size_t(k * Fn + t)]) {      // each vertex's first candidate left
            todo[size_t(k * Fn + t)] = 0;
            ks.push_back(k), fs.push_back(t);
            qa.insert(qa.end(), &u[size_t(k * Fn + t) * n], &u[size_t(k * Fn + t) * n] + n);
            qb.insert(qb.end(), &w[size_t(k * Fn + t) * n], &w[size_t(k * Fn + t) * n] + n);
            break;
          }
      if (ks.empty()) break;
      std::vector<uint8_t> ok;
      std::vector<double> c0, c1;
      certify(qa, qb, ok, c0, c1);
      for (size_t r = 0; r < ks.size(); ++r)
        if (ok[r]) {
          choice[ks[r]] = fs[r], ccl[ks[r]] = c0[r], cse[ks[r]] = c1[r];
          for (int t = 0; t < Fn; ++t) todo[size_t(ks[r] * Fn + t)] = 0;
        }
    }
    const int cuts = int(std::count_if(choice.begin(), choice.end(), [](int c) { return c >= 0; }));
    if (!cuts) return 0;
    auto cut_at = [&](int64_t k) { return k >= 1 && k <= K && choice[k - 1] >= 0; };   // vertex k of p
    Path r;
    r.n = n;
    r.P.assign(p.at(0), p.at(0) + n);
    std::vector<int64_t> unknown;                      // pieces of edges: measured after
    for (int64_t k = 1; k < m; ++k) {
      const int64_t e = k - 1;
      if (cut_at(e) || cut_at(k)) {                    // the middle piece of edge e: its clearance holds
        r.clear.push_back(p.clear[e]), r.seen.push_back(kInf), r.L.push_back(0.0);
        unknown.push_back(int64_t(r.L.size()) - 1);
      } else {
        r.clear.push_back(p.clear[e]), r.seen.push_back(p.seen[e]), r.L.push_back(p.L[e]);
      }
      if (cut_at(k)) {
        const size_t at = size_t(e * Fn + choice[e]);
        r.P.insert(r.P.end(), &u[at * n], &u[at * n] + n);
        r.P.insert(r.P.end(), &w[at * n], &w[at * n] + n);
        r.clear.push_back(ccl[e]), r.seen.push_back(cse[e]), r.L.push_back(lt[at * 3]);
      } else {
        r.P.insert(r.P.end(), p.at(k), p.at(k) + n);
      }
    }
    for (int64_t e : unknown) r.L[e] = tcp(r.at(e), r.at(e + 1));
    // the pieces are measured apart: the whole path must not have grown by their sampling
    const double Ln = total(r.L), Lo = total(p.L);
    if (!(Ln <= Lo && Ln + prm.tcp_per_rad * joint_length(r) < Lo + prm.tcp_per_rad * joint_length(p))) return 0;
    p = std::move(r);
    drop_repeats(p);
    return cuts;
  }

  // For each vertex k in ks: its relax candidates (plan/shortcut.py's _candidates) within
  // the limits, appended to v (rows) with their owner (index into ks).
  void candidates(const Path& p, const std::vector<int64_t>& ks, std::vector<double>& v, std::vector<int64_t>& owner) {
    const auto& f = prm.relax_steps;
    std::vector<double> x(static_cast<size_t>(n)), cand(static_cast<size_t>(n));
    for (size_t o = 0; o < ks.size(); ++o) {
      const int64_t k = ks[o];
      const double *a = p.at(k - 1), *vk = p.at(k), *b = p.at(k + 1);
      const Eigen::Vector3d pa = point(a), pv = point(vk), pb = point(b);
      Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, n);
      for (int j = 0; j < n; ++j) {
        std::copy_n(vk, n, x.data());
        x[j] += prm.jac_eps;
        J.col(j) = (point(x.data()) - pv) / prm.jac_eps;
      }
      const Eigen::Vector3d ab = pb - pa;
      const Eigen::Vector3d u = ab / std::max(ab.norm(), 1e-12);
      const Eigen::Vector3d dx = pa + (pv - pa).dot(u) * u - pv;   // v's TCP to the line
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
      const Eigen::VectorXd sv = svd.singularValues();
      Eigen::VectorXd inv = Eigen::VectorXd::Zero(sv.size());
      for (Eigen::Index i = 0; i < sv.size(); ++i)
        if (sv[i] > prm.jac_rcond * sv.maxCoeff()) inv[i] = 1.0 / sv[i];
      const Eigen::MatrixXd Jp = svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
      Eigen::VectorXd mid(n);
      for (int j = 0; j < n; ++j) mid[j] = (a[j] + b[j]) / 2 - vk[j];
      const Eigen::VectorXd step = mid + Jp * (dx - J * mid);
      for (int kind = 0; kind < 2; ++kind)
        for (double ft : f) {
          bool inside = true;
          for (int j = 0; j < n; ++j) {
            cand[j] = vk[j] + ft * (kind == 0 ? mid[j] : step[j]);
            inside = inside && cand[j] >= lo[j] && cand[j] <= hi[j];
          }
          if (!inside) continue;
          v.insert(v.end(), cand.begin(), cand.end());
          owner.push_back(int64_t(o));
        }
    }
  }

  // Move each vertex of ks (no two adjacent) to its best accepted candidate; moved per ks.
  std::vector<uint8_t> move_vertices(Path& p, const std::vector<int64_t>& ks) {
    std::vector<double> v;
    std::vector<int64_t> owner;
    candidates(p, ks, v, owner);
    const int64_t S = int64_t(owner.size());
    std::vector<double> l0(static_cast<size_t>(S)), l1(static_cast<size_t>(S)), newl(static_cast<size_t>(S));
    std::vector<int64_t> good;
    for (int64_t s = 0; s < S; ++s) {
      const int64_t k = ks[owner[s]];
      const double *a = p.at(k - 1), *b = p.at(k + 1), *vs = v.data() + s * n;
      l0[s] = tcp(a, vs), l1[s] = tcp(vs, b), newl[s] = l0[s] + l1[s];
      const double old_l = p.L[k - 1] + p.L[k];
      const double old_j = norm_diff(p.at(k), a, n) + norm_diff(b, p.at(k), n);
      if (newl[s] <= old_l && newl[s] + prm.tcp_per_rad * (norm_diff(vs, a, n) + norm_diff(b, vs, n)) <
                                  old_l + prm.tcp_per_rad * old_j - prm.relax_min_gain)
        good.push_back(s);
    }
    // per vertex, the shortest TCP path first (stable)
    std::stable_sort(good.begin(), good.end(), [&](int64_t x, int64_t y) {
      return owner[x] != owner[y] ? owner[x] < owner[y] : newl[x] < newl[y];
    });
    std::vector<int64_t> rank(good.size());
    for (size_t g = 0; g < good.size(); ++g) rank[g] = g && owner[good[g]] == owner[good[g - 1]] ? rank[g - 1] + 1 : 0;
    std::vector<uint8_t> moved(ks.size(), 0);
    const int64_t depths = good.empty() ? 0 : *std::max_element(rank.begin(), rank.end()) + 1;
    for (int64_t depth = 0; depth < depths; ++depth) {
      std::vector<int64_t> sel;
      for (size_t g = 0; g < good.size(); ++g)
        if (rank[g] == depth && !moved[owner[good[g]]]) sel.push_back(good[g]);
      if (sel.empty()) break;
      // a -> v, v -> b, interleaved: each pair of edges shares its end v
      std::vector<double> qa, qb;
      for (int64_t s : sel) {
        const int64_t k = ks[owner[s]];
        const double* vs = v.data() + s * n;
        qa.insert(qa.end(), p.at(k - 1), p.at(k - 1) + n), qb.insert(qb.end(), vs, vs + n);
        qa.insert(qa.end(), vs, vs + n), qb.insert(qb.end(), p.at(k + 1), p.at(k + 1) + n);
      }
      std::vector<uint8_t> ok;
      std::vector<double> c0, c1;
      certify(qa, qb, ok, c0, c1);
      for (size_t t = 0; t < sel.size(); ++t) {
        if (!(ok[2 * t] && ok[2 * t + 1])) continue;
        const int64_t s = sel[t], k = ks[owner[s]];
        std::copy_n(v.data() + s * n, n, p.at(k));
        p.L[k - 1] = l0[s], p.L[k] = l1[s];
        p.clear[k - 1] = c0[2 * t], p.seen[k - 1] = c1[2 * t];
        p.clear[k] = c0[2 * t + 1], p.seen[k] = c1[2 * t + 1];
        moved[owner[s]] = 1;
      }
    }
    return moved;
  }

  // Edges on which a joint moves more than prm.split split into equal pieces, each with its
  // certificate (kept where the greedy pass certified the edge as these pieces, else
  // certified now, all in one batch) and TCP length; an edge whose pieces are not all
  // accepted stays whole (plan/shortcut.py's _densify).
  void densify(Path& p) {
    const int64_t E = p.m() - 1;
    std::vector<int64_t> k(static_cast<size_t>(E)), first(static_cast<size_t>(E) + 1, 0);
    for (int64_t e = 0; e < E; ++e) {
      k[e] = edge_pieces(p.at(e), p.at(e + 1), n, prm.split);
      first[e + 1] = first[e] + (k[e] > 1 ? k[e] : 0);
    }
    const int64_t S = first[E];
    if (S == 0) return;
    const size_t Sn = static_cast<size_t>(S);
    std::vector<double> pa(Sn * n), pb(Sn * n), cl(Sn), se(Sn), lp(Sn);
    std::vector<uint8_t> ok(Sn, 1), todo(Sn, 0);
    for (int64_t e = 0; e < E; ++e) {
      if (k[e] == 1) continue;
      const double *a = p.at(e), *b = p.at(e + 1);
      split_edge(a, b, k[e], &pa[size_t(first[e]) * n], &pb[size_t(first[e]) * n]);
      const auto kept = std::find_if(out.pieces.rbegin(), out.pieces.rend(), [&](const ShortcutPieces& pc) {
        return std::equal(a, a + n, pc.qa.begin()) && std::equal(b, b + n, pc.qb.begin());
      });                                    // the last one, as _densify's dict keeps it
      for (int64_t i = 0; i < k[e]; ++i) {
        const size_t s = size_t(first[e] + i);
        if (kept != out.pieces.rend()) cl[s] = kept->clearance[size_t(i)], se[s] = kept->seen[size_t(i)];
        else todo[s] = 1;
      }
    }
    std::vector<double> qa, qb;
    for (int64_t s = 0; s < S; ++s)
      if (todo[s]) qa.insert(qa.end(), &pa[size_t(s) * n], &pa[size_t(s) * n] + n),
                   qb.insert(qb.end(), &pb[size_t(s) * n], &pb[size_t(s) * n] + n);
    if (!qa.empty()) {
      std::vector<uint8_t> o;
      std::vector<double> c0, c1;
      certify(qa, qb, o, c0, c1);
      for (int64_t s = 0, r = 0; s < S; ++s)
        if (todo[s]) ok[s] = o[r], cl[s] = c0[r], se[s] = c1[r], ++r;
    }
    for (int64_t s = 0; s < S; ++s) lp[s] = tcp(&pa[size_t(s) * n], &pb[size_t(s) * n]);
    Path r;
    r.n = n;
    r.P.assign(p.at(0), p.at(0) + n);
    for (int64_t e = 0; e < E; ++e) {
      const int64_t f = first[e];
      if (k[e] > 1 && std::all_of(ok.begin() + f, ok.begin() + f + k[e], [](uint8_t x) { return x != 0; })) {
        r.P.insert(r.P.end(), pb.begin() + f * n, pb.begin() + (f + k[e]) * n);
        r.clear.insert(r.clear.end(), cl.begin() + f, cl.begin() + f + k[e]);
        r.seen.insert(r.seen.end(), se.begin() + f, se.begin() + f + k[e]);
        r.L.insert(r.L.end(), lp.begin() + f, lp.begin() + f + k[e]);
      } else {
        r.P.insert(r.P.end(), p.at(e + 1), p.at(e + 1) + n);
        r.clear.push_back(p.clear[e]), r.seen.push_back(p.seen[e]), r.L.push_back(p.L[e]);
      }
    }
    p = std::move(r);
  }

  // Relax rounds (plan/shortcut.py's _relax); returns the moves.
  int relax(Path& p) {
    int moves = 0, clock = 0;
    const int64_t m = p.m();
    std::vector<int64_t> changed(size_t(m), 0), failed(size_t(m), -1);
    for (int round = 0; round < prm.relax_rounds; ++round) {
      int moved = 0;
      for (int first = 1; first <= 2; ++first) {
        ++clock;
        std::vector<int64_t> ks;
        for (int64_t k = first; k < m - 1; k += 2)
          if (failed[k] <= std::max({changed[k - 1], changed[k], changed[k + 1]})) ks.push_back(k);
        if (ks.empty()) continue;
        const auto ok = move_vertices(p, ks);
        for (size_t i = 0; i < ks.size(); ++i) {
          (ok[i] ? changed : failed)[ks[i]] = clock;
          moved += ok[i];
        }
      }
      moves += moved;
      if (!moved) break;
    }
    drop_repeats(p);
    return moves;
  }
};

}  // namespace

ShortcutResult shortcut_passes(const Certifier& c, const std::vector<double>& P, const std::vector<double>& clear,
                               const std::vector<double>& seen, const std::vector<double>& L, double l_goal,
                               const double* lo, const double* hi, const ShortcutParams& prm) {
  ShortcutResult out;
  Passes run{c, prm, lo, hi, c.chain.n, out, {}, {}};
  Path p;
  p.n = c.chain.n;
  p.P = P, p.clear = clear, p.seen = seen, p.L = L;
  if (p.m() > 2) run.greedy(p, l_goal);
  if (p.m() > 2) {
    out.cuts = run.cut(p);
    out.moves = run.relax(p);
    out.cuts += run.cut(p);
  }
  if (prm.densify && prm.split > 0 && p.m() > 1) run.densify(p);
  out.P = std::move(p.P), out.clear = std::move(p.clear), out.seen = std::move(p.seen), out.L = std::move(p.L);
  return out;
}

}  // namespace armdb
