// Database builders. The OCQD has two layers: layer23 maps a voxel to the (q1,q2,q3) ids
// whose bodies 1-3 meet it; layer45 maps a voxel to the full-grid ids whose bodies 4..n
// meet it. SCQD flags full-grid ids in self-collision or below the floor.
#pragma once
#include <cstdint>
#include <vector>

#include "cancel.h"
#include "exact.h"
#include "geometry.h"
#include "kinematics.h"

namespace armdb {

struct JointGrid {
  std::vector<std::vector<double>> values;  // rad, per joint
  int64_t size() const;
  int64_t size_from(int j) const;  // product of the sizes of joints j..n-1
  // The free grid indices (rows of n) in the floor/ceil box around q (rad; the grid spaced
  // `step` from each joint's first value) grown by `radius` cells an axis, nearest to q
  // first; squared distances within kSnapTie rad^2 tie, in C order. blocked: C order.
  std::vector<int64_t> free_near(const double* q, double step, int radius, const uint8_t* blocked) const;
};
constexpr double kSnapTie = 1e-12;

struct CSR {
  std::vector<int64_t> indptr;
  std::vector<uint32_t> ids;
};

// (row, value); rows (voxel ids) fit 32 bits: 8 bytes a pair, the bulk of a task's memory.
using Pair = std::pair<uint32_t, uint32_t>;

// Build a CSR over `rows` rows from (row, value) pairs; values within a row keep their order.
CSR pairs_to_csr(int64_t rows, const std::vector<Pair>& pairs);
// Concatenate CSRs row by row, in order (values of part 0 first).
CSR merge_csr(const std::vector<const CSR*>& parts);

struct TaskResult {
  CSR layer23, layer45;
  std::vector<uint8_t> self;  // one byte per config of the q1 slice
};

// Configuration-centric ("raster"): every configuration with q1 = values[0][i1] and q2 index
// in [q2_lo, q2_hi) enumerates the voxels its bodies meet; ids are full-grid ids. `self`:
// also the SCQD flags of those configurations. Polls `cancel` (may be null).
TaskResult raster_task(const Chain& c, const ChainShapes& cs, const JointGrid& g, const VoxelGrid& vg, int i1,
                       int q2_lo, int q2_hi, bool self, const Cancel* cancel);

enum Scheme { S_1_23_45 = 0, S_1_234_5 = 1, S_BRUTE = 2 };

// Voxel-centric: the collision sets of the given voxels, as CSRs over those voxels
// (row r = voxels[r]); only configurations with q1 index in [q1_lo, q1_hi).
struct VoxelSets { CSR layer23, layer45; };
VoxelSets voxel_task(const Chain& c, const JointGrid& g, const VoxelGrid& vg,
                     const std::vector<int64_t>& voxels, int scheme, int q1_lo, int q1_hi, const Cancel* cancel);

// Self-collision and floor flags of the configs with q1 = values[0][i1] and q2 index in
// [q2_lo, q2_hi), in C order.
std::vector<uint8_t> self_task(const Chain& c, const ChainShapes& cs, const JointGrid& g, int i1, int q2_lo,
                               int q2_hi, const Cancel* cancel);

// Voxels a posed primitive meets.
std::vector<int64_t> voxelize(int kind, const Eigen::Isometry3d& T, const Eigen::Vector3d& size, const VoxelGrid& vg);

// The sorted, distinct ids of the voxels m primitives posed W * poses[i] (4x4, row-major)
// meet (kinds[i], sizes[i] (3)), within cols when given (rasterize's).
std::vector<int64_t> voxelize_all(const int* kinds, const double* poses, const double* sizes, size_t m,
                                  const Eigen::Isometry3d& W, const VoxelGrid& vg, const int32_t* cols = nullptr);

// Bounds used by the voxel-centric schemes (exposed for tests).
double rest_reach(const Chain& c, int body);      // bodies >= body lie within this of joint `body`'s origin
double plane_halfwidth(const Chain& c);           // bodies >= 2 lie within this of joint 2's plane

}  // namespace armdb
