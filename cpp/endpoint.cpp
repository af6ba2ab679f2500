#include "endpoint.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

namespace armdb {

CoreChecks::CoreChecks(const Chain& chain, const ChainShapes& shapes, const Obstacles& grown, const Certifier* cert,
                       double max_step)
    : chain_(chain), shapes_(shapes), grown_(grown), cert_(cert), max_step_(max_step) {
  n = chain.n;
  certified = cert != nullptr;
  if (cert_) w_ = cert_->acquire(CertSettings().max_depth);
}

CoreChecks::~CoreChecks() {
  if (w_) cert_->release(std::move(w_));
}

void CoreChecks::axis_distance(const double* q, int m, double* out) {
  n_checks += m;
  for (int i = 0; i < m; ++i) out[i] = axis_distance_sum(chain_, grown_, q + size_t(i) * n, d_);
}

void CoreChecks::self_hits(const double* q, int m, uint8_t* out) {
  n_checks += m;
  for (int i = 0; i < m; ++i) out[i] = hits_self(chain_, shapes_, q + size_t(i) * n, d_);
}

void CoreChecks::obstacle_hits(const double* q, int m, uint8_t* out) {
  n_checks += m;
  for (int i = 0; i < m; ++i) {
    const double* x = q + size_t(i) * n;
    out[i] = cert_ ? cert_->violates(x, w_->F, w_->P, true) : hits_obstacles(chain_, shapes_, grown_, x, d_);
  }
}

bool CoreChecks::collides_one(const double* x) {
  if (hits_self(chain_, shapes_, x, d_)) return true;
  return cert_ ? cert_->violates(x, w_->F, w_->P, false) : hits_obstacles(chain_, shapes_, grown_, x, d_);
}

void CoreChecks::collides(const double* q, int m, uint8_t* out) {
  n_checks += m;
  for (int i = 0; i < m; ++i) out[i] = collides_one(q + size_t(i) * n);
}

void CoreChecks::collides_rolls(const double* q, int m, uint8_t* out) {
  // bodies 0 .. n - 1 do not move with joint n - 1: their pairs' verdicts are every row's
  const bool fixed = m > 1 && (hits_self(chain_, shapes_, q, d_, n) ||
                               (cert_ ? cert_->violates(q, w_->F, w_->P, false, n)
                                      : hits_obstacles(chain_, shapes_, grown_, q, d_, n)));
  if (!fixed) return collides(q, m, out);
  n_checks += m;
  std::fill(out, out + m, uint8_t(1));
}

void CoreChecks::edges_collide(const double* q, const double* targets, int m, uint8_t* out) {
  if (cert_) {     // as a certify_edges call of these m edges certifies them
    std::vector<double> from(size_t(m) * n);
    for (int k = 0; k < m; ++k) std::copy_n(q, n, from.begin() + size_t(k) * n);
    const std::vector<CertResult> res = certify_edges(*cert_, from.data(), targets, m, CertSettings(), 1);
    certs_.assign(size_t(2) * m, 0.0);
    for (int k = 0; k < m; ++k) {
      n_checks += res[size_t(k)].evals;
      out[k] = res[size_t(k)].status != CERT_OK;
      certs_[2 * size_t(k)] = res[size_t(k)].clearance;
      certs_[2 * size_t(k) + 1] = res[size_t(k)].seen;
    }
    return;
  }
  std::vector<double> x(n);
  for (int k = 0; k < m; ++k) {
    const double* b = targets + size_t(k) * n;
    const int64_t steps = edge_pieces(q, b, n, max_step_);
    bool hit = false;
    for (int64_t s = 0; s <= steps; ++s) {
      const double t = double(s) / double(steps);
      for (int j = 0; j < n; ++j) x[j] = q[j] + t * (b[j] - q[j]);
      hit = collides_one(x.data()) || hit;      // every sample is checked, as the batch check does
    }
    n_checks += steps + 1;
    out[k] = hit;
  }
}

bool CoreChecks::edge_certificate(int k, double* cs) const {
  if (!cert_ || k < 0 || 2 * size_t(k) + 1 >= certs_.size()) return false;
  cs[0] = certs_[2 * size_t(k)];
  cs[1] = certs_[2 * size_t(k) + 1];
  return true;
}

SnapBatches::SnapBatches(const JointGrid& g, const uint8_t* blocked, double step, const double* q, int tries)
    : g_(g), blocked_(blocked), step_(step), q_(q), tries_(tries) {}

bool SnapBatches::next(std::vector<int64_t>& cells) {
  const size_t n = g_.values.size();
  for (;;) {
    if (radius_ < 0 || chunk_ == (radius_ == 1 ? 3 : 2)) {
      if (radius_ == 1) return false;
      ++radius_;
      chunk_ = 0;
      free_ = g_.free_near(q_, step_, radius_, blocked_);
    }
    const int64_t len = int64_t(free_.size() / n);
    const int64_t bounds[4] = {0, 1, tries_, len};
    const int64_t lo = std::min(bounds[chunk_], len), hi = std::min(bounds[chunk_ + 1], len);
    ++chunk_;
    if (hi > lo) {
      cells.assign(free_.begin() + lo * int64_t(n), free_.begin() + hi * int64_t(n));
      return true;
    }
  }
}

namespace {

// The first of the grid cells (rows of n) whose edge from q is free: its row, or -1; cert
// (when given) gets its certificate.
int64_t first_free_edge(const JointGrid& g, EndpointChecks& c, const double* q, const std::vector<int64_t>& cells,
                        EdgeCert* cert) {
  const size_t n = g.values.size(), k = cells.size() / n;
  std::vector<double> targets(cells.size());
  for (size_t r = 0; r < k; ++r)
    for (size_t j = 0; j < n; ++j) targets[r * n + j] = g.values[j][size_t(cells[r * n + j])];
  std::vector<uint8_t> hit(k);
  c.edges_collide(q, targets.data(), int(k), hit.data());
  for (size_t r = 0; r < k; ++r)
    if (!hit[r]) {
      double cs[2];
      if (cert && c.edge_certificate(int(r), cs)) *cert = {true, cs[0], cs[1]};
      return int64_t(r);
    }
  return -1;
}

std::vector<int64_t> row(const std::vector<int64_t>& cells, int64_t r, size_t n) {
  return std::vector<int64_t>(cells.begin() + r * int64_t(n), cells.begin() + (r + 1) * int64_t(n));
}

}  // namespace

std::vector<int64_t> snap(const JointGrid& g, const uint8_t* blocked, double step, EndpointChecks& c, const double* q,
                          int tries, EdgeCert* cert) {
  SnapBatches batches(g, blocked, step, q, tries);
  std::vector<int64_t> cells;
  while (batches.next(cells)) {
    const int64_t r = first_free_edge(g, c, q, cells, cert);
    if (r >= 0) return row(cells, r, g.values.size());
  }
  return {};
}

RollPick other_rolls(const JointGrid& g, const uint8_t* blocked, double step, EndpointChecks& c, const double* cands,
                     const std::vector<int64_t>& order, const std::vector<uint8_t>& free, const std::vector<double>& q5,
                     int max_snaps, int tries) {
  const int n = c.n, k = int(q5.size());
  RollPick out;
  if (k == 0) return out;
  std::vector<double> qs(size_t(k) * n);
  std::vector<uint8_t> hit(static_cast<size_t>(k));
  int tried = 0;
  for (const int64_t i : order) {
    if (free[size_t(i)]) continue;
    for (int r = 0; r < k; ++r) {
      std::copy_n(cands + size_t(i) * n, n, qs.begin() + size_t(r) * n);
      qs[size_t(r) * n + n - 1] = q5[size_t(r)];
    }
    c.collides_rolls(qs.data(), k, hit.data());
    const int r = int(std::find(hit.begin(), hit.end(), 0) - hit.begin());
    if (r == k) continue;
    std::vector<double> q(qs.begin() + size_t(r) * n, qs.begin() + size_t(r + 1) * n);
    EdgeCert cert;
    auto cell = snap(g, blocked, step, c, q.data(), tries, &cert);
    out.rolled = true;
    if (!cell.empty()) {
      out.index = i, out.q = std::move(q), out.cell = std::move(cell), out.cert = cert;
      return out;
    }
    if (++tried >= max_snaps) break;
  }
  return out;
}

EndpointPick choose_endpoint(const JointGrid* g, const uint8_t* blocked, double step, EndpointChecks& c,
                             const double* cands, int m, const double* lo, const double* hi, const double* prefer,
                             int max_snaps, int tries) {
  const int n = c.n;
  EndpointPick pick;
  pick.free.assign(m, 0);
  pick.dis.resize(m);
  c.axis_distance(cands, m, pick.dis.data());

  // the ranking: (near a limit, Eq. (1) descending within 1e-9 m, distance to prefer, index)
  const double margin = g ? step / 2 : 0.0;
  std::vector<std::tuple<bool, double, double, int>> key(m);
  for (int i = 0; i < m; ++i) {
    const double* x = cands + size_t(i) * n;
    double room = std::numeric_limits<double>::infinity(), near = 0.0;
    for (int j = 0; j < n; ++j) {
      room = std::min(room, std::min(x[j] - lo[j], hi[j] - x[j]));
      if (prefer) near += (x[j] - prefer[j]) * (x[j] - prefer[j]);
    }
    key[i] = {room < margin, -std::nearbyint(pick.dis[i] / 1e-9), std::sqrt(near), i};
  }
  std::sort(key.begin(), key.end());
  std::vector<int> order(m);
  for (int k = 0; k < m; ++k) order[k] = std::get<3>(key[k]);
  pick.order.assign(order.begin(), order.end());

  std::vector<uint8_t> unchecked(m, 1), self_free(m, 1), clear(m, 1), hit;
  std::vector<double> batch;
  const bool screen = g && c.certified;
  int screened = 0, snaps = 0;
  std::vector<int64_t> cells;
  for (int k = 0; k < m; ++k) {
    const int i = order[k];
    if (screen && k >= screened) {      // the next batch along the ranking: 1, 1, 2, 4, ...
      const int end = std::min(m, std::max(2 * screened, screened + 1));
      std::vector<int> nxt(order.begin() + screened, order.begin() + end);
      for (int pass = 0; pass < 2 && !nxt.empty(); ++pass) {
        batch.resize(nxt.size() * size_t(n));
        for (size_t r = 0; r < nxt.size(); ++r) std::copy_n(cands + size_t(nxt[r]) * n, n, batch.begin() + r * n);
        hit.resize(nxt.size());
        if (pass == 0) c.self_hits(batch.data(), int(nxt.size()), hit.data());
        else c.obstacle_hits(batch.data(), int(nxt.size()), hit.data());
        std::vector<int> kept;
        for (size_t r = 0; r < nxt.size(); ++r) {
          (pass == 0 ? self_free : clear)[nxt[r]] = !hit[r];
          if (!hit[r]) kept.push_back(nxt[r]);
        }
        nxt.swap(kept);
      }
      screened = std::max(2 * screened, screened + 1);
    }
    if (!(self_free[i] && clear[i])) {  // in contact: checked, not free
      unchecked[i] = 0;
      continue;
    }
    const double* q = cands + size_t(i) * n;
    uint8_t in_contact;
    if (!g) {                           // nothing to snap to: q itself stands
      unchecked[i] = 0;
      c.collides(q, 1, &in_contact);
      pick.free[i] = !in_contact;
      if (pick.free[i]) {
        pick.index = i;
        return pick;
      }
      continue;
    }
    SnapBatches batches(*g, blocked, step, q, tries);
    if (!batches.next(cells)) continue; // no free grid point in reach: left unchecked
    unchecked[i] = 0;
    // Certified, the first batch's edge before q itself: an edge certified from q certifies
    // q's obstacle pairs (screened already) as collides does, which adds the self contact
    // (screened too), so where it is certified q is free.
    bool first_tried = false;
    if (c.certified) {
      const int64_t r = first_free_edge(*g, c, q, cells, &pick.cert);
      if (r >= 0) {
        pick.free[i] = 1;
        pick.index = i;
        pick.cell = row(cells, r, size_t(n));
        return pick;
      }
      first_tried = true;
    }
    c.collides(q, 1, &in_contact);
    pick.free[i] = !in_contact;
    if (pick.free[i]) {
      for (bool have = !first_tried || batches.next(cells); have; have = batches.next(cells)) {
        const int64_t r = first_free_edge(*g, c, q, cells, &pick.cert);
        if (r >= 0) {
          pick.index = i;
          pick.cell = row(cells, r, size_t(n));
          return pick;
        }
      }
    }
    snaps += pick.free[i];
    if (snaps >= max_snaps) return pick;
  }
  // nothing chose: tell "every candidate collides" from "none snaps"
  if (std::none_of(pick.free.begin(), pick.free.end(), [](uint8_t f) { return f; })) {
    std::vector<int> u;
    for (int i = 0; i < m; ++i)
      if (unchecked[i]) u.push_back(i);
    if (!u.empty()) {
      batch.resize(u.size() * size_t(n));
      for (size_t r = 0; r < u.size(); ++r) std::copy_n(cands + size_t(u[r]) * n, n, batch.begin() + r * n);
      hit.resize(u.size());
      c.collides(batch.data(), int(u.size()), hit.data());
      for (size_t r = 0; r < u.size(); ++r) pick.free[u[r]] = !hit[r];
    }
  }
  return pick;
}

}  // namespace armdb
