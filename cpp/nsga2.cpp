#include "nsga2.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace armdb::nsga2 {

namespace {

inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

inline uint64_t splitmix(uint64_t& x) {
  uint64_t z = (x += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

constexpr double INF = std::numeric_limits<double>::infinity();

inline bool dominates(const double* a, const double* b, int m) {
  bool better = false;
  for (int k = 0; k < m; ++k) {
    if (a[k] > b[k]) return false;
    better |= a[k] < b[k];
  }
  return better;
}

// the winner of a binary tournament: less violation if either is infeasible, else lower
// rank, then larger crowding distance; a coin decides ties
int tournament(const double* rank, const double* crowd, const double* CV, int N, Rng& rng) {
  const int a = int(rng.below(N)), b = int(rng.below(N));
  const bool coin = rng.uniform() < 0.5;
  if (CV[a] > 0 || CV[b] > 0) {
    if (CV[a] != CV[b]) return CV[a] < CV[b] ? a : b;
  } else if (rank[a] != rank[b]) {
    return rank[a] < rank[b] ? a : b;
  } else if (crowd[a] != crowd[b]) {
    return crowd[a] > crowd[b] ? a : b;
  }
  return coin ? a : b;
}

inline double spread(double u, double alpha) {
  const double e = 1.0 / (ETA_CROSSOVER + 1.0);
  return u <= 1.0 / alpha ? std::pow(u * alpha, e) : std::pow(1.0 / (2.0 - u * alpha), e);
}

// bounded simulated binary crossover of p1, p2 into c1, c2
void sbx(const double* p1, const double* p2, int nv, const double* xl, const double* xu, Rng& rng, double* c1,
         double* c2) {
  const bool cross = rng.uniform() < CROSSOVER_PROB;
  for (int v = 0; v < nv; ++v) {
    c1[v] = p1[v];
    c2[v] = p2[v];
    if (!cross || rng.uniform() >= 0.5) continue;
    const double y1 = std::min(p1[v], p2[v]), y2 = std::max(p1[v], p2[v]), gap = y2 - y1;
    if (!(gap > 1e-14)) continue;
    const double u = rng.uniform();
    const double e = -(ETA_CROSSOVER + 1.0);
    const double b1 = 1.0 + 2.0 * (y1 - xl[v]) / gap, b2 = 1.0 + 2.0 * (xu[v] - y2) / gap;
    double lo = 0.5 * (y1 + y2 - spread(u, 2.0 - std::pow(b1, e)) * gap);
    double hi = 0.5 * (y1 + y2 + spread(u, 2.0 - std::pow(b2, e)) * gap);
    lo = std::clamp(lo, xl[v], xu[v]);
    hi = std::clamp(hi, xl[v], xu[v]);
    const bool swap = rng.uniform() < 0.5;
    c1[v] = swap ? hi : lo;
    c2[v] = swap ? lo : hi;
  }
}

// bounded polynomial mutation, each variable with probability 1 / nv
void mutate(double* x, int nv, const double* xl, const double* xu, Rng& rng) {
  const double p = 1.0 / (ETA_MUTATION + 1.0);
  for (int v = 0; v < nv; ++v) {
    if (rng.uniform() >= 1.0 / nv) continue;
    const double u = rng.uniform(), span = xu[v] - xl[v];
    if (!(span > 0)) continue;
    double dq;
    if (u <= 0.5) {
      const double val = 2.0 * u + (1.0 - 2.0 * u) * std::pow(1.0 - (x[v] - xl[v]) / span, ETA_MUTATION + 1.0);
      dq = std::pow(val, p) - 1.0;
    } else {
      const double val = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * std::pow(1.0 - (xu[v] - x[v]) / span, ETA_MUTATION + 1.0);
      dq = 1.0 - std::pow(val, p);
    }
    x[v] = std::clamp(x[v] + dq * span, xl[v], xu[v]);
  }
}

bool seen_row(const std::vector<double>& rows, int nv, const double* x) {
  for (size_t r = 0; r + nv <= rows.size(); r += nv)
    if (std::equal(x, x + nv, rows.begin() + r)) return true;
  return false;
}

}  // namespace

uint64_t Rng::next() {
  const uint64_t result = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
  s[2] ^= s[0];
  s[3] ^= s[1];
  s[1] ^= s[2];
  s[0] ^= s[3];
  s[2] ^= t;
  s[3] = rotl(s[3], 45);
  return result;
}

double Rng::uniform() { return double(next() >> 11) * 0x1.0p-53; }

uint64_t Rng::below(uint64_t n) { return uint64_t((__uint128_t(next()) * n) >> 64); }

void seed_state(uint64_t seed, uint64_t* s) {
  for (int i = 0; i < 4; ++i) s[i] = splitmix(seed);
}

void nondominated_ranks(const double* F, int N, int m, int* rank) {
  std::vector<char> dom(size_t(N) * N, 0);
  std::vector<int> count(N, 0), current, next;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j)
      if (i != j && dominates(F + size_t(i) * m, F + size_t(j) * m, m)) {
        dom[size_t(i) * N + j] = 1;
        ++count[j];
      }
  for (int i = 0; i < N; ++i) {
    rank[i] = -1;
    if (count[i] == 0) current.push_back(i);
  }
  for (int r = 0; !current.empty(); ++r) {
    next.clear();
    for (int i : current) rank[i] = r;
    for (int i : current)
      for (int j = 0; j < N; ++j)
        if (dom[size_t(i) * N + j] && --count[j] == 0) next.push_back(j);
    std::sort(next.begin(), next.end());
    current.swap(next);
  }
}

void crowding(const double* F, int m, const int* idx, int K, double* d) {
  std::fill(d, d + K, K <= 2 ? INF : 0.0);
  if (K <= 2) return;
  std::vector<int> order(K);
  for (int k = 0; k < m; ++k) {
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return F[size_t(idx[a]) * m + k] < F[size_t(idx[b]) * m + k]; });
    auto f = [&](int t) { return F[size_t(idx[order[t]]) * m + k]; };
    const double span = f(K - 1) - f(0);
    d[order[0]] = d[order[K - 1]] = INF;
    if (span > 0)
      for (int t = 1; t < K - 1; ++t) d[order[t]] += (f(t + 1) - f(t - 1)) / span;
  }
}

void survive(const double* F, const double* CV, int N, int m, int n, int* idx, double* rank, double* crowd) {
  std::vector<int> feas, infeas;
  for (int i = 0; i < N; ++i) (CV[i] <= 0 ? feas : infeas).push_back(i);
  std::vector<double> Ff(feas.size() * m);
  for (size_t a = 0; a < feas.size(); ++a) std::copy(F + size_t(feas[a]) * m, F + size_t(feas[a] + 1) * m, Ff.begin() + a * m);
  std::vector<int> r(feas.size());
  nondominated_ranks(Ff.data(), int(feas.size()), m, r.data());
  int kept = 0;
  std::vector<int> front;
  std::vector<double> d;
  for (int k = 0; kept < n && !feas.empty(); ++k) {
    front.clear();
    for (size_t a = 0; a < feas.size(); ++a)
      if (r[a] == k) front.push_back(feas[a]);
    if (front.empty()) break;
    d.resize(front.size());
    crowding(F, m, front.data(), int(front.size()), d.data());
    std::vector<int> order(front.size());
    std::iota(order.begin(), order.end(), 0);
    if (int(front.size()) > n - kept)
      std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return d[a] > d[b]; });
    for (size_t t = 0; t < order.size() && kept < n; ++t, ++kept) {
      idx[kept] = front[order[t]];
      rank[kept] = k;
      crowd[kept] = d[order[t]];
    }
  }
  std::stable_sort(infeas.begin(), infeas.end(), [&](int a, int b) { return CV[a] < CV[b]; });
  for (size_t t = 0; t < infeas.size() && kept < n; ++t, ++kept) {
    idx[kept] = infeas[t];
    rank[kept] = INF;
    crowd[kept] = 0.0;
  }
}

int offspring(const double* X, const double* rank, const double* crowd, const double* CV, int N, int nv,
              const double* xl, const double* xu, int n, Rng& rng, double* out) {
  std::vector<double> seen(X, X + size_t(N) * nv), c1(nv), c2(nv);
  int made = 0;
  for (int round = 0; round < MAX_MATING_TRIES && made < n; ++round) {
    const int pairs = (n - made + 1) / 2;
    for (int k = 0; k < pairs && made < n; ++k) {
      const int a = tournament(rank, crowd, CV, N, rng), b = tournament(rank, crowd, CV, N, rng);
      sbx(X + size_t(a) * nv, X + size_t(b) * nv, nv, xl, xu, rng, c1.data(), c2.data());
      for (double* c : {c1.data(), c2.data()}) {
        mutate(c, nv, xl, xu, rng);
        if (made < n && !seen_row(seen, nv, c)) {
          std::copy(c, c + nv, out + size_t(made) * nv);
          seen.insert(seen.end(), c, c + nv);
          ++made;
        }
      }
    }
  }
  return made;
}

double hypervolume_2d(const double* F, int N, const double* ref) {
  std::vector<int> in;
  for (int i = 0; i < N; ++i)
    if (F[2 * i] < ref[0] && F[2 * i + 1] < ref[1]) in.push_back(i);
  std::sort(in.begin(), in.end(), [&](int a, int b) {
    return F[2 * a] != F[2 * b] ? F[2 * a] < F[2 * b] : F[2 * a + 1] < F[2 * b + 1];
  });
  double hv = 0.0, best = ref[1];
  for (size_t t = 0; t < in.size(); ++t) {
    const double y = F[2 * in[t] + 1];
    if (y >= best) continue;                         // dominated by an earlier point
    size_t nx = t + 1;                               // the next point that lowers the staircase
    while (nx < in.size() && F[2 * in[nx] + 1] >= y) ++nx;
    const double x_next = nx < in.size() ? F[2 * in[nx]] : ref[0];
    hv += (x_next - F[2 * in[t]]) * (ref[1] - y);
    best = y;
  }
  return hv;
}

}  // namespace armdb::nsga2
