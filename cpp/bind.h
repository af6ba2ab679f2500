// The areas of the armdb._core bindings, one function each (bind_<area>.cpp); module.cpp
// calls them in order.
#pragma once

#include <pybind11/pybind11.h>

void bind_grids(pybind11::module_& m);
void bind_kinematics(pybind11::module_& m);
void bind_exact(pybind11::module_& m);
void bind_search(pybind11::module_& m);
void bind_builder(pybind11::module_& m);
void bind_geometry(pybind11::module_& m);
void bind_chunks(pybind11::module_& m);
void bind_traj(pybind11::module_& m);
void bind_certify(pybind11::module_& m);
void bind_mesh(pybind11::module_& m);
void bind_points(pybind11::module_& m);
void bind_endpoint(pybind11::module_& m);
