// Trajectory kernels: rest-to-rest quintic B-spline fits, their timed samples, the
// recursive Newton-Euler inverse dynamics, and NSGA-II's objectives and constraints of a
// whole population (armdb.traj.optimize). The numpy code in armdb.traj.bspline,
// armdb.traj.limits and armdb.model.dynamics is the reference; this follows it step by step.
#pragma once
#include <Eigen/Dense>
#include <vector>

namespace armdb::traj {

constexpr int DEGREE = 5;
constexpr int MAX_JOINTS = 32;

// The inertial chain: joint i moves body i + 1; its frame is the joint frame after the
// joint rotation (as in armdb.model.dynamics).
struct Dynamics {
  int n = 0;
  std::vector<Eigen::Matrix3d> R0;        // parent body frame -> joint frame at q = 0
  std::vector<Eigen::Vector3d> p;         // joint origin in the parent body frame
  std::vector<Eigen::Vector3d> axis;      // unit, joint frame
  std::vector<double> mass;               // of body i + 1
  std::vector<Eigen::Vector3d> com;       // body frame
  std::vector<Eigen::Matrix3d> inertia;   // about the com, body axes
  Eigen::Vector3d gravity{0.0, 0.0, -9.81};
  // finalize(): first moments m c, and per joint R0, R0 [a]x, R0 a a^T and the inertia
  // about the body frame origin, row-major, PACKED doubles a joint
  static constexpr int PACKED = 36;
  std::vector<Eigen::Vector3d> mc;
  std::vector<double> packed;
  void finalize();
};

// Joint torques tau (n) of one state; gravity left out when with_gravity is false.
void rnea(const Dynamics& d, const double* q, const double* qd, const double* qdd, bool with_gravity,
          double* tau);

// Knot vector (f + 12) of waypoint parameters u (f), as bspline.knots_from_params.
void knots_from_params(const double* u, int f, double* knots);

// Rest-to-rest interpolation of waypoints P (f, J) at parameters u (f): knots (f + 12),
// control points ctrl (f + 6, J). Banded elimination without pivoting (bspline.py's
// solve_banded_batch); false if a pivot is not a positive-or-negative finite number.
bool fit(const double* P, int f, int J, const double* u, double* knots, double* ctrl, std::vector<double>& work);

// Power-basis form of every nonempty span of a spline with n control points: on span s,
// C(a_s + h_s tau) = sum_k e[(s * 6 + k) * J + j] tau^k. e (ns * 6 * J), a, h (ns); ns = n - 5.
void span_polynomials(const double* knots, const double* ctrl, int n, int J, double* e, double* a, double* h,
                      std::vector<double>& work);

// Samples of one timed spline: S equal steps in every span plus the end (M = ns S + 1),
// quadrature weights w (limits.span_grid), time derivatives; torques at every stride-th
// sample (Mt = (M - 1) / stride + 1) when a Dynamics is given.
struct Samples {
  int M = 0, J = 0, Mt = 0;
  std::vector<double> u, w, q, qd, qdd, qddd, tau;   // (M), (M), (M, J) x 4, (Mt, J)
};
void sample(const double* e, const double* a, const double* h, int ns, int J, double T, int S,
            const Dynamics* dyn, int stride, Samples& s);

// Parameter derivatives 0..nder (nder <= 3) at u (M) of a spline in power-basis form:
// D ((nder + 1) * M * J); u's span is found among the span starts a (u past the ends
// extrapolates the first or last span).
void evaluate(const double* e, const double* a, const double* h, int ns, int J, const double* u, int M, int nder,
              double* D);

// Gravity torques g (J) and torque bounds s (J) at u: s_j is the largest 1/T^2 with
// |g_j + hdyn_j / T^2| <= effort_j, hdyn the inverse dynamics of (q, dq/du, d2q/du2)
// without gravity (inf where hdyn_j = 0 or the effort is unlimited; assumes |g| <= effort).
void torque_bounds(const Dynamics& d, const double* effort, const double* e, const double* a, const double* h,
                   int ns, double u, double* g, double* s);

// The least bound of joint[k] met by golden-section searches for a minimum in every
// [lo[k], hi[k]], each until its bracket is narrower than xtol.
double least_torque_bound(const Dynamics& d, const double* effort, const double* e, const double* a,
                          const double* h, int ns, const double* lo, const double* hi, const int* joint, int K,
                          double xtol);

// The limits of RobotModel: each (J); inf where none is given.
struct Limits {
  std::vector<double> velocity, acceleration, jerk, effort, lower, upper;
};

enum Objective { JERK = 0, ENERGY = 1, TIME = 2, WORK = 3 };
constexpr int N_CONSTRAINTS = 5;   // velocity, acceleration, jerk, torque, position

// optimize.KnotProblem.evaluate_batch for one sampled trajectory: F (nobj), G (5).
void objectives(const Samples& s, double T, const Limits& lim, const int* obj, int nobj, double margin, int stride,
                double* F, double* G);

}  // namespace armdb::traj
