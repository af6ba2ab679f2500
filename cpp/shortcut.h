// The shortcut's passes over a validated joint path (plan/shortcut.py has the method):
// greedy straight edges from the start, corner cuts, relax moves, corner cuts again, each
// accepted edge certified (Certifier::edge) and each kept change shortening the TCP path.
// Then, with `densify`, the re-densifying (plan/shortcut.py's _densify); the random
// shortcuts stay in Python (which then re-densifies itself).
#pragma once
#include <cstdint>
#include <vector>

#include "certify.h"

namespace armdb {

struct ShortcutParams {
  double tcp_step = 0.0;        // rad: TCP lengths sampled this far apart per joint (tcp_length)
  double split = 0.0;           // rad, > 0: a greedy edge to the goal is certified as pieces this long
  bool densify = false;         // after the passes: edges longer than `split` split into pieces
  double tcp_per_rad = 0.3;     // m/rad: objective = TCP length + tcp_per_rad x joint length
  double same_tol = 1e-12;      // rad: points this close are one vertex
  std::vector<double> cut_steps, relax_steps;
  double cut_min_gain = 1e-4, relax_min_gain = 1e-3;
  int relax_rounds = 1;
  double jac_eps = 1e-6, jac_rcond = 1e-3;
  int threads = 0;
};

// A greedy edge to the goal certified as pieces: its pieces' certificates (clearance, seen).
struct ShortcutPieces {
  std::vector<double> qa, qb, clearance, seen;
};

struct ShortcutResult {
  std::vector<double> P;            // M' x n vertices, row-major
  std::vector<double> clear, seen;  // per edge: its certificate (nan: unknown)
  std::vector<double> L;            // per edge: its TCP length (m)
  int cuts = 0, moves = 0;
  int64_t n_edges = 0, evals = 0;   // edges (pieces) certified, configurations evaluated
  std::vector<ShortcutPieces> pieces;
};

// P: M x n; clear, seen, L: M - 1 per edge; l_goal: the TCP length of start -> goal; lo, hi:
// the joint limits.
ShortcutResult shortcut_passes(const Certifier& c, const std::vector<double>& P, const std::vector<double>& clear,
                               const std::vector<double>& seen, const std::vector<double>& L, double l_goal,
                               const double* lo, const double* hi, const ShortcutParams& prm);

}  // namespace armdb
