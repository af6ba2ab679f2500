// Triangle meshes: held once in their own frame, posed by a rigid transform. Occupancy of
// a voxel grid with no false negatives (surface by triangle-box separating axes, interior
// of closed meshes by column crossings), point containment, and the FCL BVH used by the
// exact checks.
#pragma once
#include <fcl/config.h>
#include <fcl/geometry/collision_geometry.h>

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "geometry.h"

namespace armdb {

constexpr double kOuterTol = 1e-9;     // m: Mesh's check that its outer polytope holds the hull
constexpr double kOuterSlack = 1e-8;   // m: what the certifier grows an outer polytope by for it

// The bounding volumes of a BVH's internal nodes in the order FCL's build fits them
// (kFitCols doubles each: OBBRSS axes column-major, OBB centre and half extents, RSS origin,
// rectangle and radius). Given them, a build replays them instead of fitting (FCL fits a
// node by a Jacobi eigen-decomposition of its covariance), 4-5x faster, bit for bit the
// same tree. kFitsFormat names what makes two builds' fits the same.
constexpr int kFitCols = 21;
inline constexpr const char* kFitsFormat = "fcl " FCL_VERSION " OBBRSS mean-split 21";
struct BvhFits {
  const double* replay = nullptr;  // rows x kFitCols, or null: fit
  int64_t rows = 0;
  std::vector<double>* record = nullptr;  // where a build that fits appends them (may be null)
  bool replayed = false;           // out: the build used `replay` (it matched the tree)
};

struct Mesh {
  std::vector<Eigen::Vector3d> V;
  std::vector<std::array<int, 3>> F;
  bool closed = false;                       // watertight (decided by the caller)
  Eigen::Vector3d lo, hi;                    // local bounds of the vertices
  Eigen::Vector3d center;                    // centre of the local bounds
  double radius = 0;                         // every vertex lies within this of center
  std::shared_ptr<fcl::CollisionGeometryd> bvh;  // fcl::BVHModel<OBBRSS>, mesh frame
  std::vector<Eigen::Vector3d> support;      // the convex hull's vertices (or all vertices)
  std::shared_ptr<fcl::CollisionGeometryd> hull;  // fcl::Convex of the hull, mesh frame (or null)
  // A convex polytope of few vertices that holds the hull (a coarse first bound), or empty
  std::vector<Eigen::Vector3d> outer;
  std::shared_ptr<fcl::CollisionGeometryd> outer_hull;  // fcl::Convex of it (null when empty)

  // Throws std::invalid_argument on bad indices, non-finite vertices or no triangles.
  // support: indices of the convex hull's vertices (empty: every vertex); hull_faces: the
  // hull's triangles in vertex indices (empty: no fcl::Convex; each must use support's).
  // outer, outer_faces, outer_planes: a convex polytope (its vertices, its boundary's
  // triangles and their planes n . x + b = 0, n unit and outward) that must hold every
  // support vertex (checked within kOuterTol: std::invalid_argument otherwise); needs a hull.
  // fits: the BVH's fits to replay (fitted where they do not match: too few, too many, not
  // finite or axes not orthonormal) and where to record them.
  Mesh(std::vector<Eigen::Vector3d> V, std::vector<std::array<int, 3>> F, bool closed,
       const std::vector<int>& support = {}, const std::vector<std::array<int, 3>>& hull_faces = {},
       std::vector<Eigen::Vector3d> outer = {}, const std::vector<std::array<int, 3>>& outer_faces = {},
       const std::vector<Eigen::Vector4d>& outer_planes = {}, BvhFits* fits = nullptr);

  // The index of a vertex of the hull (`support`; outer: of `outer`) farthest along the
  // local direction l, climbed over their triangles' vertex graph from vertex `from` to one
  // no neighbour beats: on a convex polytope, the farthest (to rounding). Scans every vertex
  // where there are no hull faces.
  int climb(const Eigen::Vector3d& l, int from, bool outer) const;

  // The lowest world z of the mesh posed by T; lowest_along: the smallest n . x (world n).
  double lowest(const Eigen::Isometry3d& T) const { return lowest_along(T, Eigen::Vector3d::UnitZ()); }
  double lowest_along(const Eigen::Isometry3d& T, const Eigen::Vector3d& n) const;
  // The lowest world z of the outer polytope posed by T (of the hull where it has none).
  double lowest_outer(const Eigen::Isometry3d& T) const;

  // Closed meshes: is the local point inside (or on) the surface? Parity of the crossings
  // of a perturbed line along local z; the triangles are bucketed over local (x, y).
  bool contains(const Eigen::Vector3d& p) const;

 private:
  void set_outer(const std::vector<std::array<int, 3>>& faces, const std::vector<Eigen::Vector4d>& planes);
  // the vertex graphs of the hull and of the outer polytope (CSR: vertex i's neighbours are
  // adj[start[i]] .. adj[start[i + 1] - 1]; empty without faces)
  std::vector<int> hull_start_, hull_adj_, outer_start_, outer_adj_;
  int nb_[2] = {1, 1};
  double b0_[2] = {0, 0}, bs_[2] = {1, 1};
  std::vector<int> bstart_, btri_;           // CSR: bucket -> triangles
};

// Scratch of one thread for rasterize_mesh (kept between calls; no allocation once grown).
struct MeshScratch {
  std::vector<Eigen::Vector3d> W;            // posed vertices
  std::vector<uint8_t> mark;                 // voxels of the posed bounds
  std::vector<std::pair<int, double>> cross; // (column, z) crossings of column centre lines
};

// Does the triangle (a, b, c) meet the closed box [lo, hi]? All 13 separating axes, each
// gap below kTouchTol counted as contact.
bool triangle_meets_box(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                        const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);

// Append the ids of every voxel of g (closed boxes) the posed mesh meets: every voxel its
// surface meets and, for closed meshes, every voxel inside. Ids come out ascending in
// (i, j, k) order (ascending ids for x-major grids). margin > 0: every voxel that comes
// within margin of the surface along every axis (the boxes grown by margin on each side:
// a superset of the voxels within distance margin).
void rasterize_mesh(const Mesh& m, const Eigen::Isometry3d& T, const VoxelGrid& g, MeshScratch& s,
                    std::vector<int64_t>& out, double margin = 0.0);

// Boxes (pose, full edges; in the frame the parts are posed in, its axes) whose union
// covers the solid parts: the cells of a grid of edge h that a part meets, merged into
// larger boxes. A conservative stand-in for the meshes in rasterization: it adds at most
// h*sqrt(3) around their surfaces.
struct BoxCover {
  std::vector<Eigen::Isometry3d> pose;
  std::vector<Eigen::Vector3d> size;
};
BoxCover cover_boxes(const std::vector<std::pair<const Mesh*, Eigen::Isometry3d>>& parts, double h);

// FCL contact of a posed mesh with a posed FCL geometry (primitive or mesh), including
// containment, which FCL's surface test misses: a closed mesh that holds `other_point`
// (any point of the other body, world frame) or a closed `other_mesh` that holds a vertex
// of this one.
bool mesh_collide(const Mesh& m, const Eigen::Isometry3d& T, const fcl::CollisionGeometryd* other,
                  const Eigen::Isometry3d& To, const Eigen::Vector3d& other_point, const Mesh* other_mesh);

}  // namespace armdb
