#pragma once
// Procedural primitives for the scene model (scene.cpp's "plane", "box",
// "sphere" and "cylinder" shapes), in object space (+Z up), with uv in
// metres along the surface.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "scene/scene.h"

namespace px::scene {

// A triangle list under construction.
struct MeshBuilder {
  std::vector<Vertex> v;
  std::vector<uint32_t> idx;
  // Grid over a parallelogram origin + s*du + t*dv, s,t in [0,1], nu x nv cells.
  void quad(Eigen::Vector3f o, Eigen::Vector3f du, Eigen::Vector3f dv, int nu, int nv);
};

// sx x sy in the z = 0 plane, centred; cells of about 0.25 m.
void make_plane(MeshBuilder& m, double sx, double sy);
// An axis-aligned box of size s, centred.
void make_box(MeshBuilder& m, Eigen::Vector3d s);
// A UV sphere of radius r with seg latitude bands and 2 seg longitudes.
void make_sphere(MeshBuilder& m, double r, int seg);
// A capped cylinder along z, radius r, height h, seg sides.
void make_cylinder(MeshBuilder& m, double r, double h, int seg);

}  // namespace px::scene
