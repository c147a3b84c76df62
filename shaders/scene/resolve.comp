#version 460
// Resolve: one invocation per output pixel. Colour averages the ss x ss
// raster samples (Lambert: ambient + directional lights without shadows, plus
// the projector with shadows); depth, normal and instance come from the
// centre sample only (ss is odd), so they are exact, never blended.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "scene/scene_interface.h"
#include "scene/scene_common.glsl"

layout(local_size_x = PX_SCENE_RESOLVE_WG, local_size_y = PX_SCENE_RESOLVE_WG) in;
layout(push_constant) uniform Push { ResolvePush pc; };

layout(buffer_reference, std430, buffer_reference_align = 16) buffer SceneU4 { uvec4 v[]; };

// ---- procedural patterns (deterministic hashes, no textures needed)
uint hash2(ivec2 p, uint seed) {
  uint h = uint(p.x) * 0x8da6b343u ^ uint(p.y) * 0xd8163841u ^ seed * 0xcb1ab31fu;
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  h *= 0x846ca68bu;
  h ^= h >> 16;
  return h;
}
float rnd(ivec2 p, uint seed) { return float(hash2(p, seed) >> 8) * (1.0 / 16777216.0); }
float value_noise(vec2 q, uint seed) {
  vec2 f = floor(q), r = q - f;
  ivec2 i = ivec2(f);
  vec2 w = r * r * (3.0 - 2.0 * r);
  float a = rnd(i, seed), b = rnd(i + ivec2(1, 0), seed), c = rnd(i + ivec2(0, 1), seed), d = rnd(i + ivec2(1, 1), seed);
  return mix(mix(a, b, w.x), mix(c, d, w.x), w.y);
}
float fbm(vec2 q, uint seed) {
  float s = 0.0, amp = 0.5;
  for (int o = 0; o < 4; ++o) {
    s += amp * value_noise(q, seed + uint(o));
    q *= 2.03;
    amp *= 0.5;
  }
  return s / 0.9375;
}

vec4 texel(uvec4 info, int x, int y) {
  x = ((x % int(info.y)) + int(info.y)) % int(info.y);
  y = ((y % int(info.z)) + int(info.z)) % int(info.z);
  return unpackUnorm4x8(PxU32(pc.texels).v[info.x + uint(y) * info.y + uint(x)]);
}
vec3 sample_texture(uint tex, vec2 uv) {
  uvec4 info = SceneU4(pc.tex_info).v[tex];
  vec2 p = uv * vec2(info.yz) - 0.5;
  vec2 f = floor(p), r = p - f;
  int x = int(f.x), y = int(f.y);
  vec4 a = mix(texel(info, x, y), texel(info, x + 1, y), r.x);
  vec4 b = mix(texel(info, x, y + 1), texel(info, x + 1, y + 1), r.x);
  return mix(a, b, r.y).rgb;
}

vec3 albedo(uint mat, vec2 uv) {
  PxVec4 m = PxVec4(pc.materials);
  vec3 c1 = m.v[4 * mat].rgb, c2 = m.v[4 * mat + 1].rgb;
  vec4 p = m.v[4 * mat + 2];
  uvec4 u = SceneU4(pc.materials).v[4 * mat + 3];
  float scale = p.x, detail = p.y;
  vec2 q = uv * scale;
  uint seed = mat * 7919u + 17u;
  vec3 c = c1;
  if (u.x == PX_MAT_TEXTURE) {
    c = c1 * sample_texture(u.y, q);
  } else if (u.x == PX_MAT_CHECKER) {
    ivec2 i = ivec2(floor(q));
    c = ((i.x + i.y) & 1) == 0 ? c1 : c2;
  } else if (u.x == PX_MAT_NOISE) {
    c = mix(c2, c1, fbm(q, seed));
  } else if (u.x == PX_MAT_BRICKS) {
    vec2 b = vec2(q.x, q.y * 2.0);
    float row = floor(b.y);
    b.x += 0.5 * mod(row, 2.0);
    vec2 f = fract(b);
    ivec2 id = ivec2(floor(b));
    bool mortar = f.x < 0.05 || f.y < 0.1;
    c = mortar ? c2 : c1 * (0.75 + 0.5 * rnd(id, seed));
  } else if (u.x == PX_MAT_SPECKLE) {
    vec2 g = q * 4.0;
    ivec2 cell = ivec2(floor(g));
    vec2 centre = vec2(cell) + vec2(rnd(cell, seed), rnd(cell, seed + 1u));
    float rad = 0.15 + 0.25 * rnd(cell, seed + 2u);
    c = distance(g, centre) < rad ? c2 : c1;
  }
  if (detail > 0.0) {
    vec2 qd = q * 4.0 + 13.0;  // two octaves of fine noise
    float n = (value_noise(qd, seed + 101u) + 0.5 * value_noise(qd * 2.03, seed + 102u)) / 1.5;
    c *= 1.0 - detail + detail * 2.0 * n;
  }
  return clamp(c, 0.0, 1.0);
}

// The nearest triangle hit by camera-space ray d (d.z = 1) among those of
// the 3x3 raster samples of ib around rp; z = its depth (1e30: none). Used
// where a ray is not a raster sample ray: distorted views, projector shadows.
uint nearest_hit(View vp, PxU32 ib, uvec2 rp, vec3 d, out float bz) {
  PxVec4 verts = PxVec4(pc.verts);
  uint best = PX_SCENE_NO_TRI;
  bz = 1e30;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      ivec2 q = ivec2(rp) + ivec2(dx, dy);
      if (q.x < 0 || q.y < 0 || q.x >= int(vp.size.z) || q.y >= int(vp.size.w)) continue;
      uint tri = ib.v[uint(q.y) * vp.size.z + uint(q.x)];
      if (tri == PX_SCENE_NO_TRI || tri == best) continue;
      uvec4 t = SceneTris(pc.tris).v[tri];
      vec3 h = intersect(d, xf(vp.w0, vp.w1, vp.w2, verts.v[2 * t.x].xyz), xf(vp.w0, vp.w1, vp.w2, verts.v[2 * t.y].xyz),
                         xf(vp.w0, vp.w1, vp.w2, verts.v[2 * t.z].xyz), false);
      if (h.x >= vp.misc.y && h.x < bz) bz = h.x, best = tri;
    }
  return best;
}

// Light from the projector reaching world point p with normal n: none outside
// its image, facing away, or when a nearer surface lies on its ray (shadow).
vec3 projector_light(vec3 p, vec3 n) {
  if (pc.projector == PX_SCENE_NO_PROJECTOR) return vec3(0.0);
  View pv = load_view(pc.views, pc.projector);
  vec3 q = xf(pv.w0, pv.w1, pv.w2, p);
  if (q.z < pv.misc.y) return vec3(0.0);
  vec3 d = vec3(q.xy / q.z, 1.0);
  vec2 uv = d.xy * pv.k.xy + pv.k.zw;
  if (uv.x < 0.0 || uv.y < 0.0 || uv.x >= float(pv.size.x) || uv.y >= float(pv.size.y)) return vec3(0.0);
  float c = dot(n, normalize(vec3(pv.c0.w, pv.c1.w, pv.c2.w) - p));
  if (c <= 0.0) return vec3(0.0);
  float t;
  nearest_hit(pv, PxU32(pc.pidbuf), uvec2(uv), d, t);
  // p's own triangle answers t = q.z up to rounding; anything clearly nearer shadows it.
  if (t < q.z * (1.0 - 1e-4)) return vec3(0.0);
  float pat = 1.0;
  if (pv.opts.z != 0u) {  // bilinear between pattern pixel centres, clamped at the border
    ivec2 sz = ivec2(pv.size.xy);
    vec2 f = uv - 0.5, f0 = floor(f), r = f - f0;
    ivec2 a = clamp(ivec2(f0), ivec2(0), sz - 1), b = clamp(ivec2(f0) + 1, ivec2(0), sz - 1);
    PxF32 pt = PxF32(pc.pattern);
    float p00 = pt.v[a.y * sz.x + a.x], p10 = pt.v[a.y * sz.x + b.x];
    float p01 = pt.v[b.y * sz.x + a.x], p11 = pt.v[b.y * sz.x + b.x];
    pat = mix(mix(p00, p10, r.x), mix(p01, p11, r.x), r.y);
  }
  return c * pat * PxVec4(pc.env).v[11].rgb;
}

struct Hit {
  vec3 n;
  vec3 color;
  float z;
  uint inst;
};

// Shades triangle `tri` along camera-space ray d (world direction wd).
Hit shade(View vp, uint tri, vec3 d, vec3 wd) {
  PxVec4 verts = PxVec4(pc.verts);
  uvec4 t = SceneTris(pc.tris).v[tri];
  vec4 a0 = verts.v[2 * t.x], a1 = verts.v[2 * t.y], a2 = verts.v[2 * t.z];
  vec4 n0 = verts.v[2 * t.x + 1], n1 = verts.v[2 * t.y + 1], n2 = verts.v[2 * t.z + 1];
  vec3 h = intersect(d, xf(vp.w0, vp.w1, vp.w2, a0.xyz), xf(vp.w0, vp.w1, vp.w2, a1.xyz), xf(vp.w0, vp.w1, vp.w2, a2.xyz), true);
  vec3 b = vec3(1.0 - h.y - h.z, h.y, h.z);
  vec2 uv = b.x * vec2(a0.w, n0.w) + b.y * vec2(a1.w, n1.w) + b.z * vec2(a2.w, n2.w);
  vec3 n = b.x * n0.xyz + b.y * n1.xyz + b.z * n2.xyz;
  vec3 fn = cross(a1.xyz - a0.xyz, a2.xyz - a0.xyz);
  if (dot(n, n) < 1e-12) n = fn;
  n = normalize(n);
  if (dot(fn, wd) > 0.0) n = -n;  // back face seen: two-sided lighting and normals
  Hit r;
  r.n = n;
  r.z = h.x;
  r.inst = t.w & 0xffffu;
  PxVec4 env = PxVec4(pc.env);
  vec3 light = env.v[0].rgb;
  uint nl = uint(env.v[2].w);
  for (uint i = 0; i < nl; ++i) light += max(dot(n, -env.v[3 + 2 * i].xyz), 0.0) * env.v[4 + 2 * i].rgb;
  light += projector_light(xf(vp.c0, vp.c1, vp.c2, d * h.x), n);
  r.color = albedo(t.w >> 16, uv) * light;
  return r;
}

vec3 background(vec3 wd) {
  PxVec4 env = PxVec4(pc.env);
  vec4 b = env.v[1];
  if (uint(b.w) == PX_BG_GRADIENT) {
    float s = clamp(normalize(wd).z, 0.0, 1.0);
    return mix(b.rgb, env.v[2].rgb, s);
  }
  return b.rgb;
}

void main() {
  View vp = load_view(pc.views, pc.view);
  uint w = vp.size.x, h = vp.size.y, rw = vp.size.z;
  uvec2 px = gl_GlobalInvocationID.xy;
  if (px.x >= w || px.y >= h) return;
  uint ss = vp.opts.x;
  bool distorted = vp.opts.y != 0u;
  PxU32 ib = PxU32(pc.idbuf);
  vec4 dist = vp.dist;
  bool transparent = uint(PxVec4(pc.env).v[1].w) == PX_BG_TRANSPARENT;
  vec4 acc = vec4(0.0);
  vec4 geom = vec4(0.0);
  uint inst = 0u;
  for (uint j = 0u; j < ss; ++j) {
    for (uint i = 0u; i < ss; ++i) {
      uvec2 rp;
      vec3 d;
      if (distorted) {
        vec2 pix = vec2(px) + (vec2(i, j) + 0.5) / float(ss);
        vec2 xd = (pix - vec2(vp.k.z, vp.k.w)) / vec2(vp.k.x, vp.k.y);
        vec2 xn = undistort(xd, dist, vp.misc.x);
        d = vec3(xn, 1.0);
        vec2 r = xn * vec2(vp.rk.x, vp.rk.y) + vec2(vp.rk.z, vp.rk.w);
        rp = uvec2(clamp(ivec2(floor(r)), ivec2(0), ivec2(vp.size.z - 1u, vp.size.w - 1u)));
      } else {
        rp = px * ss + uvec2(i, j);
        d = raster_ray(vp, rp.x, rp.y);
      }
      vec3 wd = vec3(dot(vp.c0.xyz, d), dot(vp.c1.xyz, d), dot(vp.c2.xyz, d));
      uint tri = ib.v[rp.y * rw + rp.x];
      if (distorted) {
        float z;
        tri = nearest_hit(vp, ib, rp, d, z);
      }
      bool centre = i == ss / 2u && j == ss / 2u;
      if (tri == PX_SCENE_NO_TRI) {
        acc += transparent ? vec4(0.0) : vec4(background(wd), 1.0);
        continue;
      }
      Hit hit = shade(vp, tri, d, wd);
      acc += vec4(hit.color, 1.0);
      if (centre) {
        float z = distorted ? hit.z : uintBitsToFloat(PxU32(pc.zbuf).v[rp.y * rw + rp.x]);
        geom = vec4(hit.n, z);
        inst = hit.inst;
      }
    }
  }
  acc /= float(ss * ss);
  if (transparent && acc.a > 0.0) acc.rgb /= acc.a;  // straight (not premultiplied) alpha
  uint o = px.y * w + px.x;
  PxVec4(pc.color).v[o] = acc;
  PxVec4(pc.geom).v[o] = geom;
  PxU32(pc.inst).v[o] = inst;
}
