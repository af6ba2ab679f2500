// Chain forward kinematics over joint angles (revolute joints), with mimic bodies
// that follow a chain joint.
#pragma once
#include <Eigen/Geometry>
#include <complex>
#include <memory>
#include <vector>

namespace armdb {

// Robot geometry is one of the first four; PLANE (the half-space z <= 0 of its pose) and
// POINTS (balls about points, points.h) are obstacles only.
enum GeomKind { SPHERE = 0, BOX = 1, CYLINDER = 2, MESH = 3, PLANE = 4, POINTS = 5 };

struct Mesh;  // mesh.h

struct Geom {
  int body;                 // 0 = fixed base, i = body moved by joint i, > n: a mimic body
  int kind;                 // GeomKind
  Eigen::Isometry3d pose;   // in its body frame
  Eigen::Vector3d size;     // sphere (r), box (full edges), cylinder (r, length), axis z
  double bound;             // bounding-sphere radius about pose.translation()
  std::shared_ptr<const Mesh> mesh = nullptr;  // kind MESH, in the pose's frame
};

// A body moved by a mimic joint that follows chain joint `leader`: its frame is
// frame(parent) * origin * motion(axis, multiplier * q[leader] + offset).
struct MimicBody {
  int parent;
  Eigen::Isometry3d origin;
  Eigen::Vector3d axis;
  bool prismatic;
  int leader;
  double multiplier, offset;
  double reach;             // |origin translation| + the largest slide (prismatic)
  int depth = 0;            // it depends on joints 0 .. depth-1 (set by Chain::finalize)
};

struct Chain {
  int n = 0;
  std::vector<Eigen::Isometry3d> origins;  // parent body frame -> joint frame at q = 0
  std::vector<Eigen::Vector3d> axes;       // unit, in the joint frame
  std::vector<MimicBody> mimic;            // bodies n+1 .. n+mimic.size(), parents first
  std::vector<Geom> geoms;                 // the real geometry (exact checks)
  std::vector<Geom> occ;                   // the geometry the database rasterizes (empty: geoms)
  Eigen::Isometry3d tool = Eigen::Isometry3d::Identity();
  std::vector<std::vector<int>> body_geoms;   // geometry indices of each body
  std::vector<std::vector<int>> depth_occ;    // raster geometry indices of each depth 0..n
  std::vector<std::vector<int>> depth_mimic;  // mimic bodies (0-based) of each depth

  int bodies() const { return n + 1 + int(mimic.size()); }
  const std::vector<Geom>& raster() const { return occ.empty() ? geoms : occ; }
  // The chain joints body b depends on: 0 .. depth(b) - 1.
  int depth(int b) const { return b <= n ? b : mimic[b - n - 1].depth; }
  void finalize();
  // frames[0 .. bodies()): world poses of the bodies.
  void fk(const double* q, Eigen::Isometry3d* frames) const;
  // frame of body b from the frame of its parent and joint angle q_b.
  Eigen::Isometry3d step(const Eigen::Isometry3d& parent, int joint, double q) const;
  // The frames of the mimic bodies of depth d, once frames[0..d] and q[0..d-1] are set.
  void mimic_frames(int d, const double* q, Eigen::Isometry3d* frames) const;
  // Upper bound of the distance between the frame origins of bodies a and b: the
  // lengths of the steps along the tree path between them.
  double frame_distance(int a, int b) const;
  int parent(int b) const { return b == 0 ? -1 : (b <= n ? b - 1 : mimic[b - n - 1].parent); }
};

double bounding_radius(int kind, const Eigen::Vector3d& size);

// IK of the TCP from the seed q (updated in place): damped least squares (Levenberg-
// Marquardt, analytic Jacobian, every step clipped to [lo, hi]) for at most `iterations`
// steps or until the error is below tol / 100. R: the TCP's orientation too (nullptr:
// position only), its error a rotation vector weighted by w (m per rad). Returns the
// error's norm, sqrt(|p - TCP(q)|^2 + w^2 angle^2).
double pose_ik(const Chain& c, const Eigen::Vector3d& p, const Eigen::Matrix3d* R, double w, const double* lo,
               const double* hi, double* q, int iterations, double tol);

// The arm of the shipped arm's shape (yaw J1, planar J2-J4, TCP on J5's axis) in its chain
// plane (plan/ik.py's YawPlanarGeometry): a point p1 on J1's axis, the plane's frame
// ex, ey, ez, J2's axis p2 in the plane (z + i x about p1), the TCP's constant lateral
// offset d, the planar link vectors c[0..2] (J2->J3, J3->J4, J4->TCP) and the signs s of
// J2..J4's axes along ey.
struct YawPlanar {
  Eigen::Vector3d p1, ex, ey, ez;
  std::complex<double> p2;
  double d;
  std::complex<double> c[3];
  double s[3];
};

// Every IK branch of TCP position p: shoulder (2, or 1 on the axis) x elbow (2) x n_phi
// approach pitches phi = -pi + 2 pi k / n_phi x the q5 values, in that order; angles wrapped,
// moved by +-2 pi into [lo, hi] where that fits, rows outside the limits dropped, clipped,
// and rows equal to an earlier one at 1e-7 rad (rounded) dropped. Rows of 5 joint angles.
std::vector<double> yaw_planar_ik(const YawPlanar& g, const Eigen::Vector3d& p, int n_phi,
                                  const std::vector<double>& q5, const double* lo, const double* hi);

// The equal pieces a straight joint edge a -> b (n joints) is sampled in, its ends included,
// so that no joint moves more than step between samples: max(1, ceil(max_j |b_j - a_j| /
// step - 1e-9)) (plan/validate.py's edge samples); sample k is a + (k / pieces) (b - a).
int64_t edge_pieces(const double* a, const double* b, int n, double step);

// The TCP's position at joint angles q (F: the chain's body frames, scratch of bodies()).
Eigen::Vector3d tcp_point(const Chain& c, const double* q, Eigen::Isometry3d* F);

// The TCP's path length along the straight joint edge a -> b, sampled at its edge_pieces(step)
// (F: the chain's body frames, q: n joint values; scratch).
double tcp_length(const Chain& c, const double* a, const double* b, double step, std::vector<Eigen::Isometry3d>& F,
                  std::vector<double>& q);

}  // namespace armdb
