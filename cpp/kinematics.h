// Serial-chain forward kinematics over joint angles (revolute joints).
#pragma once
#include <Eigen/Geometry>
#include <vector>

namespace armdb {

enum GeomKind { SPHERE = 0, BOX = 1, CYLINDER = 2 };

struct Geom {
  int body;                 // 0 = fixed base, i = body moved by joint i
  int kind;                 // GeomKind
  Eigen::Isometry3d pose;   // in its body frame
  Eigen::Vector3d size;     // sphere (r), box (full edges), cylinder (r, length), axis z
  double bound;             // bounding-sphere radius about pose.translation()
};

struct Chain {
  int n = 0;
  std::vector<Eigen::Isometry3d> origins;  // parent body frame -> joint frame at q = 0
  std::vector<Eigen::Vector3d> axes;       // unit, in the joint frame
  std::vector<Geom> geoms;
  Eigen::Isometry3d tool = Eigen::Isometry3d::Identity();
  std::vector<std::vector<int>> body_geoms;  // geometry indices of each body

  void finalize();
  // frames[0..n]: world poses of bodies 0..n.
  void fk(const double* q, Eigen::Isometry3d* frames) const;
  // frame of body b from the frame of its parent and joint angle q_b.
  Eigen::Isometry3d step(const Eigen::Isometry3d& parent, int joint, double q) const;
};

double bounding_radius(int kind, const Eigen::Vector3d& size);

// Position-only IK of the TCP from the seed q (updated in place): damped least squares
// (Levenberg-Marquardt, analytic Jacobian, every step clipped to [lo, hi]) for at most
// `iterations` steps or until the error is below tol / 100. Returns |p - TCP(q)|.
double position_ik(const Chain& c, const Eigen::Vector3d& p, const double* lo, const double* hi, double* q,
                   int iterations, double tol);

}  // namespace armdb
