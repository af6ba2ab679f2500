// NSGA-II's variation and survival over a box (Deb, Pratap, Agarwal, Meyarivan 2002), for
// armdb.traj.nsga2, which runs the loop, evaluates and decides when to stop. Parameters
// are pymoo's NSGA2 defaults; randomness from xoshiro256** whose state the caller keeps.
#pragma once
#include <cstdint>
#include <vector>

namespace armdb::nsga2 {

constexpr double CROSSOVER_PROB = 0.9;   // per mating
constexpr double ETA_CROSSOVER = 15.0;   // SBX distribution index; each variable with probability 1/2
constexpr double ETA_MUTATION = 20.0;    // polynomial mutation; each variable with probability 1/n
constexpr int MAX_MATING_TRIES = 20;     // offspring rounds to replace exact duplicates

struct Rng {
  uint64_t* s;   // 4 words, updated in place
  uint64_t next();
  double uniform();                 // [0, 1)
  uint64_t below(uint64_t n);       // [0, n)
};
void seed_state(uint64_t seed, uint64_t* s);

// Non-domination rank (N) of the rows of F (N, m), minimised: 0 = first front.
void nondominated_ranks(const double* F, int N, int m, int* rank);

// Crowding distance (K) of the rows idx (K) of F (N, m) forming one front: inf at each
// objective's extremes (and for fronts of at most two), else the sum of normalised gaps.
void crowding(const double* F, int m, const int* idx, int K, double* d);

// The n survivors idx (n) of rows with objectives F (N, m) and violations CV (N): feasible
// rows (CV <= 0) by fronts, the last one cut by crowding distance, then infeasible ones by
// violation. rank (n) = inf for the infeasible; crowd (n).
void survive(const double* F, const double* CV, int N, int m, int n, int* idx, double* rank, double* crowd);

// n new rows (out, n x nv; returns how many were made, fewer only when duplicates could not
// be replaced) from the population X (N, nv): binary tournaments by the crowded comparison,
// SBX, polynomial mutation, rows equal to a parent or an earlier child dropped.
int offspring(const double* X, const double* rank, const double* crowd, const double* CV, int N, int nv,
              const double* xl, const double* xu, int n, Rng& rng, double* out);

// Hypervolume of the points F (N, 2), minimised, dominated region bounded by ref (2):
// exact, a sweep in the first objective.
double hypervolume_2d(const double* F, int N, const double* ref);

}  // namespace armdb::nsga2
