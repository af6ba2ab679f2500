// pybind11 module armdb._core: plain functions over numpy arrays. Work runs without the
// GIL; batched calls split over threads. Each area's bindings are in bind_<area>.cpp.
#include "bind.h"

PYBIND11_MODULE(_core, m) {
  m.doc() = "armdb C++ core: kinematics, exact geometry (analytic + FCL), database builders";
  bind_grids(m);          // the grids and Mesh first: later signatures name them
  bind_mesh(m);
  bind_points(m);         // and Obstacles point clouds
  bind_kinematics(m);     // Chain and Obstacles first: the later signatures name them
  bind_certify(m);
  bind_exact(m);
  bind_endpoint(m);       // after the grids, Chain, Obstacles and Certifier it takes
  bind_search(m);
  bind_builder(m);
  bind_geometry(m);
  bind_chunks(m);
  bind_traj(m);
}
