layout(constant_id = PX_SPEC_VIEW_BIND) const uint BIND = 0;
layout(set = 0, binding = 0, scalar) readonly buffer Pos { vec3 pos_b[]; };
layout(set = 0, binding = 1, std430) buffer Depth { uint depth_b[]; };
layout(set = 0, binding = 2, std430) readonly buffer Rgba { uint rgba_b[]; };
layout(set = 0, binding = 3, std430) buffer Color { uint color_b[]; };
// Accessors; BIND folds at pipeline creation.
vec3 ld_pos(uint i) { return BIND != 0u ? pos_b[pc.first + i] : PxVec3(pc.pos).v[i]; }
uint ld_rgba(uint i) { return BIND != 0u ? rgba_b[pc.first + i] : PxU32(pc.rgba).v[i]; }
uint ld_depth(uint k) { return BIND != 0u ? depth_b[k] : PxU32(pc.depth).v[k]; }
void st_color(uint k, uint c) {
  if (BIND != 0u) color_b[k] = c;
  else PxU32(pc.color).v[k] = c;
}
void min_depth(uint k, uint key) {
  if (BIND != 0u) atomicMin(depth_b[k], key);
  else atomicMin(PxU32(pc.depth).v[k], key);
}

// A monotone integer key of depth z > 0: log2(z) in [-64, 64) at 2^-25 steps
// (float's relative precision). Not the float's bits: here, on llvmpipe
// (Mesa 22.3.6), atomicMin(v[k], floatBitsToUint(z)) left v untouched while
// the same call with an integer-converted value worked (scene/raster.comp's
// float-bits z-buffer does work; the cause was not found).
uint view_depth_key(float z) { return uint(clamp((log2(z) + 64.0) * 33554432.0, 0.0, 4294967040.0)); }

// Projection of point i for points_depth / points_color: false when behind
// the camera or off the image; else the square's first pixel and z.
bool view_project(uint i, out ivec2 p0, out float z) {
  vec3 p = ld_pos(i);
  vec3 c = vec3(dot(vec3(pc.r[0], pc.r[1], pc.r[2]), p) + pc.r[3],
                dot(vec3(pc.r[4], pc.r[5], pc.r[6]), p) + pc.r[7],
                dot(vec3(pc.r[8], pc.r[9], pc.r[10]), p) + pc.r[11]);
  z = c.z;
  if (!(z > 1e-6)) return false;
  float u = pc.fx * c.x / z + pc.cx, v = pc.fy * c.y / z + pc.cy;
  if (!(u > -1e6 && u < 1e6 && v > -1e6 && v < 1e6)) return false;
  p0 = ivec2(floor(u), floor(v)) - ivec2((pc.size - 1u) / 2u);
  int s = int(pc.size);
  return p0.x + s > 0 && p0.y + s > 0 && p0.x < int(pc.width) && p0.y < int(pc.height);
}
