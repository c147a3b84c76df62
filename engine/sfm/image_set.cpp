#include "sfm/image_set.h"

#include <algorithm>
#include <cmath>
#include <exiv2/exiv2.hpp>
#include <filesystem>
#include <map>
#include <sstream>
#include <tuple>

#include "core/error.h"
#include "core/log.h"
#include "core/progress.h"
#include "io/image_io.h"

namespace fs = std::filesystem;

namespace px::sfm {

namespace {

// Comma-separated numbers in the model's order, or an error naming --camera-params.
std::vector<double> parse_params(const std::string& text, CameraModel model) {
  std::vector<double> p;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    size_t used = 0;
    double v = 0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    check_option(used > 0 && item.find_first_not_of(" \t", used) == std::string::npos, "camera_params",
                 "'" + item + "' is not a number");
    p.push_back(v);
  }
  check_option(int(p.size()) == model_params(model), "camera_params",
               strf("%s takes %d parameters, %zu given", model_name(model), model_params(model), p.size()));
  return p;
}

bool is_image_name(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e == ".jpg" || e == ".jpeg" || e == ".png";
}

void image_size(const std::string& path, int& w, int& h) {
  const io::ImageInfo i = io::read_image_info(path);  // the readers' checks, not bare stbi_info
  w = i.width, h = i.height;
}

std::string trimmed(std::string s) {
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  return s;
}

}  // namespace

void ImageSetOptions::check() const {
  if (!camera_params.empty()) parse_params(camera_params, model);
  check_option(mask_dir.empty() || fs::is_directory(mask_dir), "mask_dir",
               "'" + mask_dir + "' is not a folder");
}

ExifInfo read_exif(const std::string& path) {
  static const bool muted = [] {
    Exiv2::LogMsg::setLevel(Exiv2::LogMsg::mute);  // exiv2 would print its own warnings
    return true;
  }();
  (void)muted;
  ExifInfo info;
  try {
    auto image = Exiv2::ImageFactory::open(path);
    image->readMetadata();
    const Exiv2::ExifData& exif = image->exifData();
    auto tag = [&](const char* key) -> const Exiv2::Exifdatum* {
      auto it = exif.findKey(Exiv2::ExifKey(key));
      return it != exif.end() && it->count() > 0 ? &*it : nullptr;
    };
    auto positive = [&](const char* key) -> std::optional<double> {
      auto* d = tag(key);
      if (!d) return std::nullopt;
      double v = d->toFloat();
      return v > 0 && std::isfinite(v) ? std::optional(v) : std::nullopt;
    };
    if (auto* d = tag("Exif.Image.Make")) info.make = trimmed(d->toString());
    if (auto* d = tag("Exif.Image.Model")) info.model = trimmed(d->toString());
    info.focal_mm = positive("Exif.Photo.FocalLength");
    info.focal_35mm = positive("Exif.Photo.FocalLengthIn35mmFilm");
    info.plane_x_res = positive("Exif.Photo.FocalPlaneXResolution");
    if (auto* d = tag("Exif.Photo.FocalPlaneResolutionUnit")) info.plane_unit = int(d->toLong());
    if (auto v = positive("Exif.Photo.PixelXDimension")) info.pixel_x_dim = int(*v);
  } catch (const Exiv2::AnyError& e) {
    log::warn("%s: EXIF not readable (%s); using the default focal", path.c_str(), e.what());
  }
  return info;
}

std::optional<double> exif_focal(const ExifInfo& exif, int width, int height) {
  if (exif.focal_mm && exif.plane_x_res) {
    double unit_mm = 0;
    switch (exif.plane_unit) {
      case 2:
        unit_mm = 25.4;
        break;
      case 3:
        unit_mm = 10;
        break;
      case 4:
        unit_mm = 1;
        break;
      case 5:
        unit_mm = 1e-3;
        break;
      default:
        break;  // 1 = no unit: the resolution says nothing about size
    }
    // The resolution refers to the camera's full-size image; scale to this file's width.
    double full_width = exif.pixel_x_dim ? *exif.pixel_x_dim : width;
    if (unit_mm > 0) return *exif.focal_mm * (*exif.plane_x_res / unit_mm) * (width / full_width);
  }
  if (exif.focal_35mm) return *exif.focal_35mm / 36.0 * std::max(width, height);
  return std::nullopt;
}

double default_focal(int width, int height) { return 1.2 * std::max(width, height); }

ImageSet scan_images(const std::string& dir, const ImageSetOptions& opt) {
  opt.check();
  if (!fs::is_directory(dir)) fail(dir, "not a folder");
  ImageSet set;
  set.root = dir;
  std::error_code ec;
  fs::path masks = opt.mask_dir.empty() ? fs::path() : fs::weakly_canonical(opt.mask_dir, ec);
  std::vector<std::string> names;
  try {
    for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it) {
      if (it->is_directory() && !masks.empty() && fs::weakly_canonical(it->path(), ec) == masks) {
        it.disable_recursion_pending();  // masks kept inside the image folder are not images
        continue;
      }
      if (it->is_regular_file() && is_image_name(it->path()))
        names.push_back(it->path().lexically_relative(dir).generic_string());
    }
  } catch (const fs::filesystem_error& e) {
    fail(dir, std::string("cannot list the folder: ") + e.code().message());
  }
  if (names.empty()) fail(dir, "no images (.jpg, .jpeg, .png) in this folder");
  std::sort(names.begin(), names.end());

  std::vector<double> fixed;
  if (!opt.camera_params.empty()) fixed = parse_params(opt.camera_params, opt.model);
  using Key = std::tuple<std::string, std::string, std::string, int, int>;
  std::map<Key, int> camera_of;
  Progress progress("images", names.size(), "img");
  for (const std::string& name : names) {
    ImageEntry e;
    e.name = name;
    e.path = (fs::path(dir) / name).string();
    image_size(e.path, e.width, e.height);
    ExifInfo exif = read_exif(e.path);
    Key key = opt.single_camera ? Key{}
                                : Key{fs::path(name).parent_path().generic_string(), exif.make, exif.model,
                                      e.width, e.height};
    auto [it, fresh] = camera_of.emplace(key, int(set.cameras.size()));
    if (fresh) {
      std::optional<double> f = exif_focal(exif, e.width, e.height);
      Camera c = Camera::make(opt.model, e.width, e.height, f ? *f : default_focal(e.width, e.height));
      c.id = uint32_t(set.cameras.size() + 1);
      c.prior_focal = f.has_value();
      if (!fixed.empty()) c.params = fixed, c.prior_focal = true;
      set.cameras.push_back(c);
    }
    const Camera& cam = set.cameras[size_t(it->second)];
    if (cam.width != e.width || cam.height != e.height)
      fail(e.path, strf("single_camera: image is %dx%d, the first image %dx%d", e.width, e.height, cam.width,
                        cam.height));
    e.camera = it->second;
    if (!opt.mask_dir.empty()) {
      fs::path m = fs::path(opt.mask_dir) / (name + ".png");
      if (fs::exists(m)) {
        int w = 0, h = 0;
        image_size(m.string(), w, h);
        if (w != e.width || h != e.height)
          fail(m.string(), strf("mask is %dx%d, image %s is %dx%d", w, h, name.c_str(), e.width, e.height));
        e.mask_path = m.string();
      }
    }
    set.images.push_back(std::move(e));
    progress.update(set.images.size());
  }
  progress.finish();
  return set;
}

void check_out_outside_images(const std::string& images, const std::string& out) {
  const fs::path img = fs::weakly_canonical(fs::absolute(images));
  const fs::path rel = fs::weakly_canonical(fs::absolute(out)).lexically_relative(img);
  check_option(rel.empty() || *rel.begin() == "..", "--out",
               "'" + out + "' is the image folder '" + images + "' or inside it");
}

}  // namespace px::sfm
