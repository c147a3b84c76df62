// Ray generation, random numbers and the occupancy lookup shared by march and composite.
uint px_hash(uint x) {
  x ^= x >> 16; x *= 0x7feb352du;
  x ^= x >> 15; x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}
float px_u01(inout uint s) {
  s = px_hash(s + 0x9e3779b9u);
  return float(s >> 8) * (1.0 / 16777216.0);
}

layout(buffer_reference, scalar, buffer_reference_align = 4) buffer CamRef { NerfCamera c[]; };

// Pixel (px, py) in image coordinates (x right, y down, pixel centres at +0.5)
// to a unit direction in grid space; undistorts by fixed-point iteration.
void px_camera_ray(NerfCamera cam, vec2 pix, out vec3 o, out vec3 d) {
  vec2 xd = vec2((pix.x - cam.cx) / cam.fx, (pix.y - cam.cy) / cam.fy);
  vec2 xu = xd;
  if (cam.k1 != 0.0 || cam.k2 != 0.0 || cam.p1 != 0.0 || cam.p2 != 0.0) {
    for (int it = 0; it < 10; ++it) {
      float r2 = dot(xu, xu);
      float rad = 1.0 + r2 * (cam.k1 + r2 * cam.k2);
      vec2 tang = vec2(2.0 * cam.p1 * xu.x * xu.y + cam.p2 * (r2 + 2.0 * xu.x * xu.x),
                       cam.p1 * (r2 + 2.0 * xu.y * xu.y) + 2.0 * cam.p2 * xu.x * xu.y);
      xu = (xd - tang) / rad;
    }
  }
  vec3 dc = vec3(xu.x, -xu.y, -1.0);
  d = normalize(vec3(dot(vec3(cam.c2w[0], cam.c2w[1], cam.c2w[2]), dc),
                     dot(vec3(cam.c2w[4], cam.c2w[5], cam.c2w[6]), dc),
                     dot(vec3(cam.c2w[8], cam.c2w[9], cam.c2w[10]), dc)));
  o = vec3(cam.c2w[3], cam.c2w[7], cam.c2w[11]);
}
