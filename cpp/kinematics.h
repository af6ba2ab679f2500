// Chain forward kinematics over joint angles (revolute joints), with mimic bodies
// that follow a chain joint.
#pragma once
#include <Eigen/Geometry>
#include <memory>
#include <vector>

namespace armdb {

enum GeomKind { SPHERE = 0, BOX = 1, CYLINDER = 2, MESH = 3 };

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

// Position-only IK of the TCP from the seed q (updated in place): damped least squares
// (Levenberg-Marquardt, analytic Jacobian, every step clipped to [lo, hi]) for at most
// `iterations` steps or until the error is below tol / 100. Returns |p - TCP(q)|.
double position_ik(const Chain& c, const Eigen::Vector3d& p, const double* lo, const double* hi, double* q,
                   int iterations, double tol);

}  // namespace armdb
