// armdb._core bindings of the mesh kernel (mesh.h): Mesh, box covers, mesh contact tests.
#include <algorithm>
#include <optional>
#include <stdexcept>

#include "bind.h"
#include "bind_common.h"
#include "exact.h"
#include "mesh.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

Isometry3d pose_of(const Arr<double>& a, const char* what) {
  check_shape(a, {4, 4}, what);
  return iso(a.data());
}

Vector3d vec3(const Arr<double>& a, const char* what) {
  if (a.size() != 3) throw std::invalid_argument(std::string(what) + ": need 3 numbers");
  return Vector3d(a.data()[0], a.data()[1], a.data()[2]);
}

// Triangles (M, 3) of vertex indices below nv; `what` names them in errors.
std::vector<std::array<int, 3>> triangles(const Arr<int64_t>& F, py::ssize_t nv, const std::string& what) {
  if (F.ndim() != 2 || F.shape(1) != 3) throw std::invalid_argument(what + "s: need shape (M, 3)");
  std::vector<std::array<int, 3>> fs(F.shape(0));
  for (py::ssize_t i = 0; i < F.shape(0); ++i)
    for (int k = 0; k < 3; ++k) {
      const int64_t x = F.at(i, k);
      if (x < 0 || x >= nv) throw std::invalid_argument("mesh " + what + " index out of range");
      fs[i][k] = int(x);
    }
  return fs;
}

std::vector<Vector3d> points3(const Arr<double>& V, const char* what) {
  if (V.ndim() != 2 || V.shape(1) != 3) throw std::invalid_argument(std::string(what) + ": need shape (N, 3)");
  std::vector<Vector3d> vs(V.shape(0));
  for (py::ssize_t i = 0; i < V.shape(0); ++i) vs[i] = Vector3d(V.at(i, 0), V.at(i, 1), V.at(i, 2));
  return vs;
}

std::shared_ptr<Mesh> build_mesh(Arr<double> V, Arr<int64_t> F, bool closed, const std::vector<int>& support,
                                 const std::optional<Arr<int64_t>>& hull_faces, const std::optional<Arr<double>>& outer,
                                 const std::optional<Arr<int64_t>>& outer_faces,
                                 const std::optional<Arr<double>>& outer_planes, BvhFits* fits) {
  auto vs = points3(V, "vertices");
  auto fs = triangles(F, V.shape(0), "face");
  const auto hf = hull_faces ? triangles(*hull_faces, V.shape(0), "hull face") : std::vector<std::array<int, 3>>{};
  if (bool(outer) != bool(outer_faces) || bool(outer) != bool(outer_planes))
    throw std::invalid_argument("outer, outer_faces and outer_planes go together");
  auto ov = outer ? points3(*outer, "outer") : std::vector<Vector3d>{};
  const auto of = outer ? triangles(*outer_faces, outer->shape(0), "outer face") : std::vector<std::array<int, 3>>{};
  std::vector<Eigen::Vector4d> op;
  if (outer_planes) {
    const auto& P = *outer_planes;
    if (P.ndim() != 2 || P.shape(1) != 4) throw std::invalid_argument("outer_planes: need shape (Q, 4)");
    for (py::ssize_t i = 0; i < P.shape(0); ++i) op.emplace_back(P.at(i, 0), P.at(i, 1), P.at(i, 2), P.at(i, 3));
  }
  py::gil_scoped_release nogil;           // the BVH's build: other meshes build beside it (shapes.build_cores)
  return std::make_shared<Mesh>(std::move(vs), std::move(fs), closed, support, hf, std::move(ov), of, op, fits);
}

std::shared_ptr<Mesh> make_mesh(Arr<double> V, Arr<int64_t> F, bool closed, std::vector<int> support,
                                std::optional<Arr<int64_t>> hull_faces, std::optional<Arr<double>> outer,
                                std::optional<Arr<int64_t>> outer_faces, std::optional<Arr<double>> outer_planes) {
  return build_mesh(V, F, closed, support, hull_faces, outer, outer_faces, outer_planes, nullptr);
}

// make_mesh replaying the BVH's fits (K, kFitCols) where given, and (mesh, the fits it
// recorded) back; None in their place when the replay matched.
py::tuple mesh_and_fits(Arr<double> V, Arr<int64_t> F, bool closed, std::vector<int> support,
                        std::optional<Arr<int64_t>> hull_faces, std::optional<Arr<double>> outer,
                        std::optional<Arr<int64_t>> outer_faces, std::optional<Arr<double>> outer_planes,
                        std::optional<Arr<double>> fits) {
  std::vector<double> rec;
  BvhFits f;
  f.record = &rec;
  if (fits) {
    if (fits->ndim() != 2 || fits->shape(1) != kFitCols)
      throw std::invalid_argument("bvh fits: need shape (K, " + std::to_string(kFitCols) + ")");
    f.replay = fits->data();
    f.rows = fits->shape(0);
  }
  auto m = build_mesh(V, F, closed, support, hull_faces, outer, outer_faces, outer_planes, &f);
  if (f.replayed) return py::make_tuple(m, py::none());
  const py::ssize_t rows = py::ssize_t(rec.size() / kFitCols);
  return py::make_tuple(m, to_numpy(std::move(rec)).reshape({rows, py::ssize_t(kFitCols)}));
}

}  // namespace

void bind_mesh(py::module_& m) {
  m.attr("BVH_FITS_FORMAT") = kFitsFormat;
  m.def("mesh_and_fits", &mesh_and_fits, py::arg("vertices"), py::arg("faces"), py::arg("closed"),
        py::arg("support"), py::arg("hull_faces"), py::arg("outer"), py::arg("outer_faces"), py::arg("outer_planes"),
        py::arg("fits"),
        "(Mesh(...), fits): the mesh with its BVH built from `fits` (K, 21), the volumes a build "
        "recorded for its internal nodes in FCL's order, when they match its tree (bit for bit the "
        "build that fits them); else fitted, and the fits it recorded returned (None when replayed).");
  py::class_<Mesh, std::shared_ptr<Mesh>>(m, "Mesh", "A triangle mesh in its own frame (held once, posed per call).")
      .def(py::init(&make_mesh), py::arg("vertices"), py::arg("faces"), py::arg("closed"),
           py::arg("support") = std::vector<int>{}, py::arg("hull_faces") = py::none(),
           py::arg("outer") = py::none(), py::arg("outer_faces") = py::none(), py::arg("outer_planes") = py::none(),
           "vertices (N, 3) m, faces (M, 3) vertex indices, closed: watertight (the interior counts), "
           "support: indices of the convex hull's vertices (default: all), hull_faces: the hull's "
           "triangles (K, 3) in vertex indices, all in support (default: none; the exact checks then "
           "bound the mesh by its BVH alone). outer (P, 3), outer_faces (Q, 3), outer_planes (Q, 4): "
           "a convex polytope of few vertices holding the hull (its boundary's triangles and their "
           "planes n . x + b = 0, n unit and outward: qhull's equations), the certified checks' "
           "first bound (default: none); checked to hold every hull vertex.")
      .def("lowest", [](const Mesh& x, Arr<double> pose) { return x.lowest(pose_of(pose, "pose")); },
           "The lowest world z of the posed mesh.")
      .def_property_readonly("n_vertices", [](const Mesh& x) { return x.V.size(); })
      .def_property_readonly("n_triangles", [](const Mesh& x) { return x.F.size(); })
      .def_property_readonly("closed", [](const Mesh& x) { return x.closed; })
      .def_property_readonly("has_hull", [](const Mesh& x) { return bool(x.hull); })
      .def_property_readonly("n_outer", [](const Mesh& x) { return x.outer.size(); },
                             "Vertices of the outer polytope (0: none).")
      .def_property_readonly("bounds", [](const Mesh& x) {
        return py::make_tuple(std::vector<double>{x.lo[0], x.lo[1], x.lo[2]}, std::vector<double>{x.hi[0], x.hi[1], x.hi[2]});
      })
      .def_property_readonly("radius", [](const Mesh& x) { return x.radius; },
                             "Every vertex lies within this of the centre of the bounds.")
      .def("voxelize", [](const Mesh& x, Arr<double> pose, const VoxelGrid& g, double margin) {
        const Isometry3d T = pose_of(pose, "pose");
        std::vector<int64_t> ids;
        {
          py::gil_scoped_release nogil;
          MeshScratch s;
          rasterize_mesh(x, T, g, s, ids, margin);
          std::sort(ids.begin(), ids.end());
        }
        return py::array_t<int64_t>(py::ssize_t(ids.size()), ids.data());
      }, py::arg("pose"), py::arg("grid"), py::arg("margin") = 0.0,
         "Sorted ids of the voxels (closed boxes) the posed mesh meets: surface, and interior when closed; "
         "margin: the voxels grown by it on each side.")
      .def("climb", [](const Mesh& x, Arr<double> dirs, bool outer, int start) {
        if (dirs.ndim() != 2 || dirs.shape(1) != 3) throw std::invalid_argument("directions: need shape (N, 3)");
        if (outer && x.outer.empty()) throw std::invalid_argument("the mesh has no outer polytope");
        py::array_t<int64_t> out(dirs.shape(0));
        for (py::ssize_t i = 0; i < dirs.shape(0); ++i)
          out.mutable_at(i) = x.climb(Vector3d(dirs.at(i, 0), dirs.at(i, 1), dirs.at(i, 2)), start, outer);
        return out;
      }, py::arg("directions"), py::arg("outer") = false, py::arg("start") = 0,
         "For each local direction, the index (into support, or the outer polytope's vertices) of "
         "the vertex the certifier's GJK climbs to from vertex `start`: the farthest along it.")
      .def("contains", [](const Mesh& x, Arr<double> pts, Arr<double> pose) {
        if (pts.ndim() != 2 || pts.shape(1) != 3) throw std::invalid_argument("points: need shape (N, 3)");
        const Isometry3d Ti = pose_of(pose, "pose").inverse();
        py::array_t<bool> out(pts.shape(0));
        bool* o = out.mutable_data();
        for (py::ssize_t i = 0; i < pts.shape(0); ++i)
          o[i] = x.contains(Ti * Vector3d(pts.at(i, 0), pts.at(i, 1), pts.at(i, 2)));
        return out;
      }, py::arg("points"), py::arg("pose"), "Closed meshes: which world points lie inside the posed mesh.")
      ;

  m.def("cover_boxes", [](std::vector<std::shared_ptr<Mesh>> meshes, std::vector<Arr<double>> poses, double h) {
    if (meshes.size() != poses.size()) throw std::invalid_argument("one pose per mesh is needed");
    std::vector<std::pair<const Mesh*, Isometry3d>> parts;
    for (size_t i = 0; i < meshes.size(); ++i) parts.emplace_back(meshes[i].get(), pose_of(poses[i], "pose"));
    BoxCover c;
    {
      py::gil_scoped_release nogil;
      c = cover_boxes(parts, h);
    }
    const py::ssize_t k = py::ssize_t(c.pose.size());
    py::array_t<double> P({k, py::ssize_t(4), py::ssize_t(4)}), S({k, py::ssize_t(3)});
    for (py::ssize_t i = 0; i < k; ++i) {
      for (int r = 0; r < 4; ++r)
        for (int q = 0; q < 4; ++q) P.mutable_at(i, r, q) = c.pose[i].matrix()(r, q);
      for (int q = 0; q < 3; ++q) S.mutable_at(i, q) = c.size[i][q];
    }
    return py::make_tuple(P, S);
  }, py::arg("meshes"), py::arg("poses"), py::arg("h"),
     "Boxes (poses (K, 4, 4), full edges (K, 3)) in the frame the meshes are posed in, covering the solid meshes.");

  m.def("mesh_collide", [](const Mesh& a, Arr<double> pa, int kind, Arr<double> size, Arr<double> pb) {
    const Isometry3d Ta = pose_of(pa, "mesh pose"), Tb = pose_of(pb, "primitive pose");
    auto b = make_shape(kind, vec3(size, "size"));
    return mesh_collide(a, Ta, b.get(), Tb, Tb.translation(), nullptr);
  }, py::arg("mesh"), py::arg("pose"), py::arg("kind"), py::arg("size"), py::arg("other_pose"),
     "FCL BVH: does the posed mesh touch the posed primitive (containment included)?");
  m.def("mesh_mesh_collide", [](const Mesh& a, Arr<double> pa, const Mesh& b, Arr<double> pb) {
    const Isometry3d Ta = pose_of(pa, "pose"), Tb = pose_of(pb, "other pose");
    return mesh_collide(a, Ta, b.bvh.get(), Tb, Tb * b.V[0], &b);
  }, py::arg("mesh"), py::arg("pose"), py::arg("other"), py::arg("other_pose"),
     "FCL BVH: do two posed meshes touch (containment included)?");
  m.def("mesh_distance", [](const Mesh& a, Arr<double> pa, int kind, Arr<double> size, Arr<double> pb) {
    auto b = make_shape(kind, vec3(size, "size"));
    return fcl_distance(a.bvh.get(), pose_of(pa, "mesh pose"), b.get(), pose_of(pb, "primitive pose"));
  }, py::arg("mesh"), py::arg("pose"), py::arg("kind"), py::arg("size"), py::arg("other_pose"),
     "FCL BVH: distance between the surfaces of a posed mesh and a posed primitive.");
  m.def("mesh_mesh_distance", [](const Mesh& a, Arr<double> pa, const Mesh& b, Arr<double> pb) {
    return fcl_distance(a.bvh.get(), pose_of(pa, "pose"), b.bvh.get(), pose_of(pb, "other pose"));
  }, py::arg("mesh"), py::arg("pose"), py::arg("other"), py::arg("other_pose"),
     "FCL BVH: distance between the surfaces of two posed meshes.");
  m.def("triangle_meets_box", [](Arr<double> a, Arr<double> b, Arr<double> c, Arr<double> lo, Arr<double> hi) {
    return triangle_meets_box(vec3(a, "a"), vec3(b, "b"), vec3(c, "c"), vec3(lo, "lo"), vec3(hi, "hi"));
  }, "Separating axes (13, closed box, kTouchTol): does the triangle meet the box [lo, hi]?");
}
