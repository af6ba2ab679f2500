// Step 1's choice of a start or goal configuration among IK candidates (plan/ik.py's
// choose_configuration, pass 1) and the snapping of a configuration to a free grid point,
// over the checks a scene's checker answers (cspace/exact.py's Checker).
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "builder.h"
#include "certify.h"
#include "exact.h"

namespace armdb {

// The checks, for m configurations (rows of n) at a time; out: one byte (or double) each.
struct EndpointChecks {
  virtual ~EndpointChecks() = default;
  virtual void axis_distance(const double* q, int m, double* out) = 0;   // Eq. (1)
  virtual void self_hits(const double* q, int m, uint8_t* out) = 0;
  virtual void obstacle_hits(const double* q, int m, uint8_t* out) = 0;
  virtual void collides(const double* q, int m, uint8_t* out) = 0;
  // collides() of m rows that differ in the last joint alone (the same count of checks).
  virtual void collides_rolls(const double* q, int m, uint8_t* out) { collides(q, m, out); }
  // Whether each straight edge q -> targets[k] (rows of n) is not free (certified: not
  // certified). Every edge is checked.
  virtual void edges_collide(const double* q, const double* targets, int m, uint8_t* out) = 0;
  // The certificate (clearance, seen) of edge k of the last edges_collide call, where the
  // checks certify it on the core's geometry; false otherwise.
  virtual bool edge_certificate(int /*k*/, double* /*cs*/) const { return false; }
  int n = 0;                // joints
  bool certified = false;   // the checker certifies: candidates are screened first
};

// The checks of a scene on the core's own geometry: FCL's self and floor contact, and
// either the certifier (certified) or FCL against the grown obstacles with edges sampled
// every max_step rad (sampled). Counts the configurations it evaluates (n_checks).
struct CoreChecks final : EndpointChecks {
  CoreChecks(const Chain& chain, const ChainShapes& shapes, const Obstacles& grown, const Certifier* cert,
             double max_step);
  ~CoreChecks() override;
  void axis_distance(const double* q, int m, double* out) override;
  void self_hits(const double* q, int m, uint8_t* out) override;
  void obstacle_hits(const double* q, int m, uint8_t* out) override;
  void collides(const double* q, int m, uint8_t* out) override;
  // The geometry the last joint does not move first, once: where it collides, every row does.
  void collides_rolls(const double* q, int m, uint8_t* out) override;
  void edges_collide(const double* q, const double* targets, int m, uint8_t* out) override;
  bool edge_certificate(int k, double* cs) const override;
  int64_t n_checks = 0;

 private:
  bool collides_one(const double* q);
  const Chain& chain_;
  const ChainShapes& shapes_;
  const Obstacles& grown_;
  const Certifier* cert_;
  double max_step_;
  ChainData d_;
  std::unique_ptr<CertScratch> w_;
  std::vector<double> certs_;   // (clearance, seen) of each edge of the last edges_collide call
};

// A free snap edge's certificate: its certified obstacle clearance and the closest
// distance its certification saw (CertResult's clearance and seen), when known.
struct EdgeCert {
  bool known = false;
  double clearance = 0.0, seen = 0.0;
};

// Where a configuration snaps to: the free grid indices (rows of n) snap checks, in the
// order it checks them and in the batches it checks them in: the floor/ceil box around q,
// then that box grown by one layer, each nearest first (JointGrid::free_near); of each
// box the nearest one, then the next `tries` - 1, and of the grown box every other one.
class SnapBatches {
 public:
  SnapBatches(const JointGrid& g, const uint8_t* blocked, double step, const double* q, int tries);
  // The next non-empty batch (rows of n), or false when there is none.
  bool next(std::vector<int64_t>& cells);

 private:
  const JointGrid& g_;
  const uint8_t* blocked_;
  double step_;
  const double* q_;
  int tries_, radius_ = -1, chunk_ = 0;
  std::vector<int64_t> free_;
};

// The nearest free grid index (n) whose straight segment from q is free, or empty; cert
// (when given) gets that segment's certificate.
std::vector<int64_t> snap(const JointGrid& g, const uint8_t* blocked, double step, EndpointChecks& c, const double* q,
                          int tries, EdgeCert* cert = nullptr);

// Pass 1 of Step 1's choice among the m candidates (rows of n): ranked by the joint-limit
// margin (within half a step of a limit last), Eq. (1) descending (values within 1e-9 m
// tie), then the distance to `prefer` (null: none); each in turn screened (certified: FCL's
// self contact, then the certified obstacle pairs, in batches of 1, 1, 2, 4, ... along the
// ranking), checked and snapped, until one snaps or max_snaps free ones did not. Without a
// grid (null) a free candidate stands as it is.
struct EndpointPick {
  int64_t index = -1;              // the chosen candidate, -1: none
  std::vector<int64_t> cell;       // its grid index (empty without a grid)
  EdgeCert cert;                   // the certificate of the segment from it to that grid point
  std::vector<uint8_t> free;       // the candidates found free (every one checked when none is)
  std::vector<double> dis;         // Eq. (1) of every candidate
  std::vector<int64_t> order;      // the ranking (candidate indices, preferred first)
};
EndpointPick choose_endpoint(const JointGrid* g, const uint8_t* blocked, double step, EndpointChecks& c,
                             const double* cands, int m, const double* lo, const double* hi, const double* prefer,
                             int max_snaps, int tries);

// Pass 2 of Step 1's choice (plan/ik.py's choose_configuration): the candidates pass 1 did
// not find free, in the ranking's order, each with the first of the roll values q5 (the last
// joint) it is free with (all of one candidate's checked in one call), snapped until one
// snaps or max_snaps of them with a free roll did not.
struct RollPick {
  int64_t index = -1;              // the candidate, -1: none
  std::vector<double> q;           // it with the roll it is free with
  std::vector<int64_t> cell;       // its grid index
  EdgeCert cert;
  bool rolled = false;             // some candidate was free with a roll
};
RollPick other_rolls(const JointGrid& g, const uint8_t* blocked, double step, EndpointChecks& c, const double* cands,
                     const std::vector<int64_t>& order, const std::vector<uint8_t>& free, const std::vector<double>& q5,
                     int max_snaps, int tries);

}  // namespace armdb
