cmake_minimum_required(VERSION 3.18)
project(armdb_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
# Debian's libfcl-dev ships a CMake package config; fall back to pkg-config.
find_package(fcl QUIET CONFIG)
if(NOT fcl_FOUND)
  pkg_check_modules(FCL REQUIRED IMPORTED_TARGET fcl)
  add_library(fcl ALIAS PkgConfig::FCL)
endif()

# libdeflate: inflates HDF5's deflate chunks about 3x as fast as zlib (db/database.py).
pkg_check_modules(DEFLATE REQUIRED IMPORTED_TARGET libdeflate)

pybind11_add_module(_core
  cpp/module.cpp
  cpp/bind_kinematics.cpp
  cpp/bind_exact.cpp
  cpp/bind_search.cpp
  cpp/bind_builder.cpp
  cpp/bind_geometry.cpp
  cpp/bind_chunks.cpp
  cpp/bind_traj.cpp
  cpp/bind_certify.cpp
  cpp/bind_endpoint.cpp
  cpp/certify.cpp
  cpp/shortcut.cpp
  cpp/endpoint.cpp
  cpp/kinematics.cpp
  cpp/geometry.cpp
  cpp/exact.cpp
  cpp/builder.cpp
  cpp/chunks.cpp
  cpp/search.cpp
  cpp/traj.cpp
  cpp/nsga2.cpp
  cpp/mesh.cpp
  cpp/bind_mesh.cpp
  cpp/points.cpp
  cpp/bind_points.cpp
)
target_include_directories(_core PRIVATE cpp)
target_link_libraries(_core PRIVATE Eigen3::Eigen fcl Threads::Threads PkgConfig::DEFLATE)
target_compile_options(_core PRIVATE -O3 -Wall)
install(TARGETS _core DESTINATION armdb)
