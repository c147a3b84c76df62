#include "nerf/dataset.h"

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/image_io.h"

namespace px::nerf {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

float num(const json& j, const char* key, const std::string& where, float def, bool required = false) {
  auto it = j.find(key);
  if (it == j.end()) {
    if (required) fail(where, std::string(key) + ": missing");
    return def;
  }
  if (!it->is_number()) fail(where, std::string(key) + ": not a number");
  return it->get<float>();
}

Dataset parse(const fs::path& path, int width, int height, int downscale) {
  const std::string where = path.string();
  json j;
  try {
    j = json::parse(read_text(path));
  } catch (const json::exception& e) {
    fail(where, std::string("JSON: ") + e.what());
  }
  Dataset d;
  d.aabb_scale = num(j, "aabb_scale", where, 1.f);
  {
    float l = std::log2(d.aabb_scale);
    if (d.aabb_scale < 1 || l != std::floor(l) || d.aabb_scale > 128) fail(where, "aabb_scale: must be a power of two in [1, 128]");
  }
  d.scale = num(j, "scale", where, 0.33f);
  if (auto it = j.find("offset"); it != j.end()) {
    if (!it->is_array() || it->size() != 3) fail(where, "offset: must be [x, y, z]");
    for (int k = 0; k < 3; ++k) d.offset[k] = (*it)[k].get<float>();
  }
  if (!j.contains("frames") || !j["frames"].is_array() || j["frames"].empty()) fail(where, "frames: missing or empty");
  for (size_t fi = 0; fi < j["frames"].size(); ++fi) {
    const json& f = j["frames"][fi];
    std::string fw = where + ": frames[" + std::to_string(fi) + "]";
    if (!f.contains("file_path") || !f["file_path"].is_string()) fail(fw, "file_path: missing");
    if (!f.contains("transform_matrix") || !f["transform_matrix"].is_array() || f["transform_matrix"].size() < 3)
      fail(fw, "transform_matrix: missing or not 4x4");
    NerfCamera c{};
    const json& M = f["transform_matrix"];
    for (int r = 0; r < 3; ++r) {
      if (!M[r].is_array() || M[r].size() != 4) fail(fw, "transform_matrix: not 4x4");
      for (int k = 0; k < 4; ++k) c.c2w[r * 4 + k] = M[r][k].get<float>();
      c.c2w[r * 4 + 3] = c.c2w[r * 4 + 3] * d.scale + d.offset[r];
    }
    // Intrinsics: per frame or global.
    auto get = [&](const char* k, float def) { return f.contains(k) ? num(f, k, fw, def) : num(j, k, where, def); };
    float w = get("w", 0), h = get("h", 0);
    d.files.push_back(f["file_path"].get<std::string>());
    c.width = uint32_t(w);
    c.height = uint32_t(h);
    c.fx = get("fl_x", 0);
    c.fy = get("fl_y", 0);
    c.cx = get("cx", w * 0.5f);
    c.cy = get("cy", h * 0.5f);
    c.k1 = get("k1", 0);
    c.k2 = get("k2", 0);
    c.p1 = get("p1", 0);
    c.p2 = get("p2", 0);
    if (c.fx == 0) {
      float ax = get("camera_angle_x", 0);
      if (ax <= 0 || ax >= 3.14f) fail(where, "camera_angle_x: missing or out of range (and no fl_x)");
      c.fx = -1.f - ax;  // resolved once the width is known (negative marks "from angle")
    }
    d.cameras.push_back(c);
  }
  (void)width;
  (void)height;
  (void)downscale;
  return d;
}

void finish_intrinsics(NerfCamera& c, uint32_t w, uint32_t h) {
  if (c.width == 0 || c.height == 0) {
    c.cx = w * 0.5f;
    c.cy = h * 0.5f;
  } else if (c.width != w || c.height != h) {
    float sx = float(w) / c.width, sy = float(h) / c.height;
    c.cx *= sx;
    c.cy *= sy;
    if (c.fx > 0) {
      c.fx *= sx;
      c.fy *= sy;
    }
  }
  if (c.fx < 0) {
    float ax = -c.fx - 1.f;
    c.fx = 0.5f * w / std::tan(0.5f * ax);
  }
  if (c.fy <= 0) c.fy = c.fx;
  c.width = w;
  c.height = h;
}

fs::path image_path(const fs::path& dir, const std::string& file) {
  fs::path p = dir / file;
  if (fs::exists(p)) return p;
  for (const char* ext : {".png", ".jpg", ".jpeg", ".PNG", ".JPG"}) {
    fs::path q = dir / (file + ext);
    if (fs::exists(q)) return q;
  }
  return p;
}

}  // namespace

Dataset load_dataset(const std::string& dir, const std::string& split, bool load_images, int downscale) {
  if (downscale < 1) fail(dir, "downscale: must be >= 1");
  fs::path json_path = fs::path(dir) / ("transforms_" + split + ".json");
  if (split.empty() || !fs::exists(json_path)) json_path = fs::path(dir) / "transforms.json";
  if (!fs::exists(json_path)) fail(dir, "transforms_" + split + ".json / transforms.json: not found");
  Dataset d = parse(json_path, 0, 0, downscale);
  fs::path base = json_path.parent_path();
  // Frames whose image file is missing are skipped (instant-ngp's fox lists
  // 67 frames for 50 photos), with a warning.
  {
    std::vector<NerfCamera> cams;
    std::vector<std::string> files;
    for (size_t i = 0; i < d.cameras.size(); ++i) {
      if (!fs::exists(image_path(base, d.files[i]))) continue;
      cams.push_back(d.cameras[i]);
      files.push_back(d.files[i]);
    }
    if (cams.size() != d.cameras.size())
      log::warn("%s: %zu of %zu frames have no image file; skipped", json_path.c_str(), d.cameras.size() - cams.size(),
                d.cameras.size());
    if (cams.empty()) fail(json_path.string(), "frames: no frame has an existing image file");
    d.cameras = std::move(cams);
    d.files = std::move(files);
  }
  uint32_t offset = 0;
  for (size_t i = 0; i < d.cameras.size(); ++i) {
    NerfCamera& c = d.cameras[i];
    fs::path ip = image_path(base, d.files[i]);
    d.files[i] = ip.string();
    if (!load_images) {
      if (c.width == 0) fail(json_path.string(), "w/h: needed when images are not loaded");
      finish_intrinsics(c, c.width / downscale, c.height / downscale);
      continue;
    }
    ImageU8 im = io::read_image_u8(ip.string(), 4);
    int w = im.width() / downscale, h = im.height() / downscale;
    int src_c = 4;
    if (i == 0) {
      ImageU8 probe = io::read_image_u8(ip.string());
      d.has_alpha = probe.channels() == 4 || probe.channels() == 2;
    }
    finish_intrinsics(c, uint32_t(w), uint32_t(h));
    c.image_offset = offset;
    offset += uint32_t(w) * uint32_t(h);
    d.pixels.reserve(size_t(offset));
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        uint32_t acc[4] = {0, 0, 0, 0};
        for (int dy = 0; dy < downscale; ++dy)
          for (int dx = 0; dx < downscale; ++dx)
            for (int k = 0; k < src_c; ++k) acc[k] += im.at(x * downscale + dx, y * downscale + dy, k);
        uint32_t n = uint32_t(downscale * downscale);
        d.pixels.push_back(pack_rgba(uint8_t(acc[0] / n), uint8_t(acc[1] / n), uint8_t(acc[2] / n), uint8_t(acc[3] / n)));
      }
  }
  return d;
}

Dataset load_cameras(const std::string& json_path, int width, int height) {
  Dataset d = parse(json_path, width, height, 1);
  fs::path base = fs::path(json_path).parent_path();
  for (size_t i = 0; i < d.cameras.size(); ++i) {
    NerfCamera& c = d.cameras[i];
    uint32_t w = width > 0 ? uint32_t(width) : c.width, h = height > 0 ? uint32_t(height) : c.height;
    if (w == 0 || h == 0) {
      // NeRF-synthetic files carry no size: take it from the image when present.
      fs::path ip = image_path(base, d.files[i]);
      if (!fs::exists(ip)) fail(json_path, "w/h: missing; pass --width/--height");
      ImageU8 im = io::read_image_u8(ip.string());
      w = w ? w : uint32_t(im.width());
      h = h ? h : uint32_t(im.height());
    }
    finish_intrinsics(c, w, h);
  }
  return d;
}

}  // namespace px::nerf
