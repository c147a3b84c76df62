#include "calib/calib_io.h"

#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"

namespace px::calib {
namespace {

using json = nlohmann::json;

constexpr const char* kFormat = "parallax-calibration";

template <class M>
json mat(const M& m) {
  json a = json::array();
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) a.push_back(m(r, c));
  return a;
}

json camera_json(const Camera& c, double rms, const std::vector<double>& view_rms) {
  json d = json::array();
  const int n = c.d.rational() ? 8 : 5;
  for (int i = 0; i < n; ++i) d.push_back(c.d.c[i]);
  json j = {{"width", c.width}, {"height", c.height}, {"K", mat(c.k.K())}, {"dist", d}};
  if (rms >= 0) j["rms"] = rms;
  if (!view_rms.empty()) j["view_rms"] = view_rms;
  return j;
}

json record_json(const CalibRecord& r) {
  if (r.cols == 0) return json::object();  // a converted file: no board was seen
  return {{"board", {{"cols", r.cols}, {"rows", r.rows}, {"square", r.square}}},
          {"views", r.views},
          {"rejected", r.rejected}};
}

void write_json(const std::string& path, const json& j) {
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp);
    f << j.dump(2) << "\n";
    close_checked(f, path);
  });
}

// Field access with errors naming the file and the dotted field path.
struct Reader {
  std::string path;
  const json& get(const json& o, const std::string& key, const std::string& where) const {
    if (!o.is_object() || !o.contains(key)) fail(path, where + key + ": missing");
    return o.at(key);
  }
  std::vector<double> numbers(const json& o, const std::string& key, const std::string& where,
                              size_t n) const {
    const json& a = get(o, key, where);
    if (!a.is_array() || a.size() != n) fail(path, where + key + strf(": expected %zu numbers", n));
    std::vector<double> v;
    for (const auto& x : a) {
      if (!x.is_number()) fail(path, where + key + ": expected numbers");
      v.push_back(x.get<double>());
      if (!std::isfinite(v.back())) fail(path, where + key + ": not finite");
    }
    return v;
  }
  int integer(const json& o, const std::string& key, const std::string& where) const {
    const json& x = get(o, key, where);
    if (!x.is_number_integer() || x.get<long long>() <= 0 || x.get<long long>() > 1 << 20)
      fail(path, where + key + ": expected a positive integer");
    return x.get<int>();
  }
  template <int R, int C>
  Eigen::Matrix<double, R, C> matrix(const json& o, const std::string& key, const std::string& where) const {
    const auto v = numbers(o, key, where, R * C);
    Eigen::Matrix<double, R, C> m;
    for (int r = 0; r < R; ++r)
      for (int c = 0; c < C; ++c) m(r, c) = v[r * C + c];
    return m;
  }
  Camera camera(const json& o, const std::string& where) const {
    Camera c;
    c.width = integer(o, "width", where);
    c.height = integer(o, "height", where);
    const Mat3 K = matrix<3, 3>(o, "K", where);
    if (K(0, 0) <= 0 || K(1, 1) <= 0) fail(path, where + "K: focal lengths must be positive");
    c.k = geometry::Intrinsics::from_K(K);
    const json& d = get(o, "dist", where);
    if (!d.is_array() || !(d.size() == 4 || d.size() == 5 || d.size() == 8))
      fail(path, where + "dist: expected 4, 5 or 8 numbers (k1 k2 p1 p2 [k3 [k4 k5 k6]])");
    const auto v = numbers(o, "dist", where, d.size());
    for (size_t i = 0; i < v.size(); ++i) c.d.c[i] = v[i];
    return c;
  }
  Roi roi(const json& o, const std::string& key, const std::string& where) const {
    const auto v = numbers(o, key, where, 4);
    return {int(v[0]), int(v[1]), int(v[2]), int(v[3])};
  }
};

json parse(const std::string& path) {
  json j;
  try {
    j = json::parse(read_text(path));
  } catch (const json::parse_error& e) {
    fail(path, strf("not valid JSON (%s)", e.what()));
  }
  if (!j.is_object() || j.value("format", "") != kFormat)
    fail(path, std::string("format: expected \"") + kFormat + "\"");
  return j;
}

}  // namespace

void write_mono_calib(const std::string& path, const MonoCalibration& c, const CalibRecord& rec) {
  json j = {{"format", kFormat}, {"version", 1}};
  j["camera"] = camera_json(c.camera, c.rms, c.view_rms);
  j.update(record_json(rec));
  write_json(path, j);
}

void write_stereo_calib(const std::string& path, const StereoCalibration& c, const Rectification& r,
                        const CalibRecord& rec) {
  json j = {{"format", kFormat}, {"version", 1}};
  j["left"] = camera_json(c.left, -1, c.view_rms_left);
  j["right"] = camera_json(c.right, -1, c.view_rms_right);
  j["stereo"] = {{"R", mat(c.R)}, {"T", mat(c.T)}, {"E", mat(c.E)},
                 {"F", mat(c.F)}, {"rms", c.rms},  {"view_rms", c.view_rms}};
  j["rectification"] = {{"width", r.width},
                        {"height", r.height},
                        {"R1", mat(r.R1)},
                        {"R2", mat(r.R2)},
                        {"P1", mat(r.P1)},
                        {"P2", mat(r.P2)},
                        {"Q", mat(r.Q)},
                        {"roi1", {r.roi1.x, r.roi1.y, r.roi1.width, r.roi1.height}},
                        {"roi2", {r.roi2.x, r.roi2.y, r.roi2.width, r.roi2.height}},
                        {"vertical", r.vertical}};
  j.update(record_json(rec));
  write_json(path, j);
}

Camera load_camera(const std::string& path) {
  const json j = parse(path);
  Reader rd{path};
  if (j.contains("camera")) return rd.camera(j["camera"], "camera.");
  if (j.contains("left")) return rd.camera(j["left"], "left.");
  fail(path, "camera: missing (neither \"camera\" nor \"left\")");
}

StereoCalib load_stereo_calib(const std::string& path) {
  const json j = parse(path);
  Reader rd{path};
  StereoCalib s;
  s.left = rd.camera(rd.get(j, "left", ""), "left.");
  s.right = rd.camera(rd.get(j, "right", ""), "right.");
  if (s.left.width != s.right.width || s.left.height != s.right.height)
    fail(path, "right.width/height: differ from the left camera's");
  const json& st = rd.get(j, "stereo", "");
  s.R = rd.matrix<3, 3>(st, "R", "stereo.");
  if ((s.R * s.R.transpose() - Mat3::Identity()).norm() > 1e-6 || s.R.determinant() < 0)
    fail(path, "stereo.R: not a rotation matrix");
  s.T = rd.matrix<3, 1>(st, "T", "stereo.");
  if (s.T.norm() == 0) fail(path, "stereo.T: zero baseline");
  Mat3 Tx;
  Tx << 0, -s.T.z(), s.T.y(), s.T.z(), 0, -s.T.x(), -s.T.y(), s.T.x(), 0;
  s.E = st.contains("E") ? rd.matrix<3, 3>(st, "E", "stereo.") : Mat3(Tx * s.R);
  s.F = st.contains("F") ? rd.matrix<3, 3>(st, "F", "stereo.")
                         : Mat3(s.right.k.K().inverse().transpose() * s.E * s.left.k.K().inverse());
  s.rms = st.value("rms", 0.0);
  if (j.contains("rectification")) {
    const json& r = j["rectification"];
    const std::string w = "rectification.";
    s.rect.width = rd.integer(r, "width", w);
    s.rect.height = rd.integer(r, "height", w);
    s.rect.R1 = rd.matrix<3, 3>(r, "R1", w);
    s.rect.R2 = rd.matrix<3, 3>(r, "R2", w);
    s.rect.P1 = rd.matrix<3, 4>(r, "P1", w);
    s.rect.P2 = rd.matrix<3, 4>(r, "P2", w);
    s.rect.Q = rd.matrix<4, 4>(r, "Q", w);
    s.rect.roi1 = rd.roi(r, "roi1", w);
    s.rect.roi2 = rd.roi(r, "roi2", w);
    s.rect.vertical = r.value("vertical", false);
  } else {
    s.rect = stereo_rectify(s.left, s.right, s.R, s.T);
  }
  return s;
}

namespace {

template <class M>
void yaml_matrix(std::ostream& o, const char* name, const M& m) {
  o << name << ": !!opencv-matrix\n   rows: " << m.rows() << "\n   cols: " << m.cols()
    << "\n   dt: d\n   data: [ ";
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) o << (r || c ? ", " : "") << strf("%.17g", m(r, c));
  o << " ]\n";
}

Eigen::Matrix<double, 1, Eigen::Dynamic> dist_row(const Camera& c) {
  const int n = c.d.rational() ? 8 : 5;
  Eigen::Matrix<double, 1, Eigen::Dynamic> d(1, n);
  for (int i = 0; i < n; ++i) d[i] = c.d.c[i];
  return d;
}

void write_yaml(const std::string& path, const std::string& text) {
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp);
    f << text;
    close_checked(f, path);
  });
}

// Top-level "name: value" scalars and "name: !!opencv-matrix" blocks.
struct Yaml {
  std::string path;
  std::map<std::string, std::string> scalars;
  std::map<std::string, std::pair<Eigen::MatrixXd, bool>> mats;

  explicit Yaml(const std::string& p) : path(p) {
    std::istringstream in(read_text(p));
    std::string line, cur;
    std::map<std::string, std::string> fields;
    std::string data;
    bool in_data = false, tagged = false;
    auto flush = [&] {
      if (cur.empty()) return;
      // An untagged map (ROS camera_info's `camera_matrix:` with rows/cols/data) is a matrix only
      // when it has data; any other nested map is skipped.
      if (!tagged && !fields.count("rows") && data.empty()) {
        cur.clear(), fields.clear();
        return;
      }
      int rows = 0, cols = 0;
      try {
        rows = std::stoi(fields.at("rows")), cols = std::stoi(fields.at("cols"));
      } catch (const std::exception&) {
        fail(path, cur + ": rows/cols missing");
      }
      if (rows <= 0 || cols <= 0 || rows > 64 || cols > 64) fail(path, cur + ": bad rows/cols");
      std::vector<double> v;
      std::string tok;
      std::istringstream ds(data);
      while (std::getline(ds, tok, ',')) {
        const size_t a = tok.find_first_not_of(" \t\n[]"), b = tok.find_last_not_of(" \t\n[]");
        if (a == std::string::npos) continue;
        try {
          v.push_back(std::stod(tok.substr(a, b - a + 1)));
        } catch (const std::exception&) {
          fail(path, cur + ": data: not a number");
        }
      }
      if (int(v.size()) != rows * cols) fail(path, cur + strf(": data: expected %d numbers", rows * cols));
      Eigen::MatrixXd m(rows, cols);
      for (int r = 0; r < rows; ++r)
        for (int c = 0; c < cols; ++c) m(r, c) = v[r * cols + c];
      mats[cur] = {m, true};
      cur.clear(), fields.clear(), data.clear();
      in_data = false;
    };
    // cv::FileStorage starts with %YAML:1.0; ROS camera_info files have no header.
    while (std::getline(in, line)) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (line.empty() || line == "---" || line[0] == '#' || line.rfind("%YAML", 0) == 0) continue;
      if (in_data) {
        data += line;
        if (line.find(']') != std::string::npos) flush();
        continue;
      }
      const size_t colon = line.find(':');
      if (colon == std::string::npos) fail(path, "unexpected line: " + line);
      std::string key = line.substr(0, colon), val = line.substr(colon + 1);
      val.erase(0, val.find_first_not_of(' '));
      if (line[0] != ' ') {
        flush();
        tagged = val.rfind("!!opencv-matrix", 0) == 0;
        if (tagged || val.empty()) cur = key;
        else scalars[key] = val;
        continue;
      }
      if (cur.empty()) fail(path, "unexpected indented line: " + line);
      key.erase(0, key.find_first_not_of(' '));
      if (key == "data") {
        data = val;
        in_data = val.find(']') == std::string::npos;
        if (!in_data) flush();
      } else {
        fields[key] = val;
      }
    }
    if (in_data) fail(path, cur + ": data: no closing ] (truncated?)");
    flush();
  }
  const Eigen::MatrixXd& mat(const std::string& name, int rows, int cols) const {
    auto it = mats.find(name);
    if (it == mats.end()) fail(path, name + ": missing");
    if (it->second.first.rows() != rows || it->second.first.cols() != cols)
      fail(path, name + strf(": expected %dx%d", rows, cols));
    return it->second.first;
  }
  bool has(const std::string& name) const { return mats.count(name) > 0; }
  // The first of the names the file has (OpenCV's samples and ROS spell the same matrix differently).
  std::string first_of(std::initializer_list<const char*> names) const {
    std::string all;
    for (const char* n : names) {
      if (has(n)) return n;
      all += std::string(all.empty() ? "" : " / ") + n;
    }
    fail(path, all + ": missing");
  }
  int integer(const std::string& name) const {
    auto it = scalars.find(name);
    if (it == scalars.end()) fail(path, name + ": missing");
    int v = 0;
    try {
      v = std::stoi(it->second);
    } catch (const std::exception&) {
      fail(path, name + ": not an integer");
    }
    if (v <= 0) fail(path, name + ": must be positive");
    return v;
  }
  Camera camera(const std::string& K, const std::string& D, int w, int h) const {
    Camera c;
    c.width = w, c.height = h;
    const Mat3 k = mat(K, 3, 3);
    if (k(0, 0) <= 0 || k(1, 1) <= 0) fail(path, K + ": focal lengths must be positive");
    c.k = geometry::Intrinsics::from_K(k);
    auto it = mats.find(D);
    if (it == mats.end()) fail(path, D + ": missing");
    const Eigen::MatrixXd& d = it->second.first;
    const long n = d.size();
    if (!(n == 4 || n == 5 || n == 8)) fail(path, D + ": expected 4, 5 or 8 coefficients");
    for (long i = 0; i < n; ++i) c.d.c[i] = d.data()[i];
    return c;
  }
};

}  // namespace

void write_opencv_yaml(const std::string& path, const StereoCalib& c) {
  std::ostringstream o;
  o << "%YAML:1.0\n---\nimage_width: " << c.left.width << "\nimage_height: " << c.left.height << "\n";
  yaml_matrix(o, "K1", c.left.k.K());
  yaml_matrix(o, "D1", dist_row(c.left));
  yaml_matrix(o, "K2", c.right.k.K());
  yaml_matrix(o, "D2", dist_row(c.right));
  yaml_matrix(o, "R", c.R);
  yaml_matrix(o, "T", c.T);
  yaml_matrix(o, "E", c.E);
  yaml_matrix(o, "F", c.F);
  yaml_matrix(o, "R1", c.rect.R1);
  yaml_matrix(o, "R2", c.rect.R2);
  yaml_matrix(o, "P1", c.rect.P1);
  yaml_matrix(o, "P2", c.rect.P2);
  yaml_matrix(o, "Q", c.rect.Q);
  write_yaml(path, o.str());
}

void write_opencv_yaml(const std::string& path, const Camera& c) {
  std::ostringstream o;
  o << "%YAML:1.0\n---\nimage_width: " << c.width << "\nimage_height: " << c.height << "\n";
  yaml_matrix(o, "K", c.k.K());
  yaml_matrix(o, "D", dist_row(c));
  write_yaml(path, o.str());
}

StereoCalib read_opencv_yaml_stereo(const std::string& path) {
  const Yaml y(path);
  const int w = y.integer("image_width"), h = y.integer("image_height");
  StereoCalib s;
  // Ours and cv::stereoCalibrate's sample (M1 D1 M2 D2), or OpenCV's parameter names.
  s.left = y.camera(y.first_of({"K1", "M1", "cameraMatrix1"}), y.first_of({"D1", "distCoeffs1"}), w, h);
  s.right = y.camera(y.first_of({"K2", "M2", "cameraMatrix2"}), y.first_of({"D2", "distCoeffs2"}), w, h);
  s.R = y.mat("R", 3, 3);
  if ((s.R * s.R.transpose() - Mat3::Identity()).norm() > 1e-6 || s.R.determinant() < 0)
    fail(path, "R: not a rotation matrix");
  s.T = y.has("T") && y.mats.at("T").first.rows() == 1 ? Vec3(y.mat("T", 1, 3).transpose())
                                                       : Vec3(y.mat("T", 3, 1));
  Mat3 Tx;
  Tx << 0, -s.T.z(), s.T.y(), s.T.z(), 0, -s.T.x(), -s.T.y(), s.T.x(), 0;
  s.E = y.has("E") ? Mat3(y.mat("E", 3, 3)) : Mat3(Tx * s.R);
  s.F = y.has("F") ? Mat3(y.mat("F", 3, 3))
                   : Mat3(s.right.k.K().inverse().transpose() * s.E * s.left.k.K().inverse());
  if (y.has("R1") && y.has("P1")) {
    s.rect = stereo_rectify(s.left, s.right, s.R, s.T);  // ROIs, then the file's matrices
    s.rect.R1 = y.mat("R1", 3, 3), s.rect.R2 = y.mat("R2", 3, 3);
    s.rect.P1 = y.mat("P1", 3, 4), s.rect.P2 = y.mat("P2", 3, 4);
    if (y.has("Q")) s.rect.Q = y.mat("Q", 4, 4);
  } else {
    s.rect = stereo_rectify(s.left, s.right, s.R, s.T);
  }
  return s;
}

Camera read_opencv_yaml_camera(const std::string& path) {
  const Yaml y(path);
  // Ours, OpenCV's calibration sample and ROS camera_info (camera_matrix, distortion_coefficients),
  // cv::calibrateCamera's parameter names, or a stereo file's left camera.
  const std::string K = y.first_of({"K", "camera_matrix", "cameraMatrix", "K1", "M1"});
  const std::string D = K == "K1" || K == "M1"
                            ? y.first_of({"D1"})
                            : y.first_of({"D", "distortion_coefficients", "distCoeffs", "D1"});
  return y.camera(K, D, y.integer("image_width"), y.integer("image_height"));
}

void write_stereo_calib(const std::string& path, const StereoCalib& c) {
  StereoCalibration s;
  s.left = c.left, s.right = c.right, s.R = c.R, s.T = c.T, s.E = c.E, s.F = c.F, s.rms = c.rms;
  write_stereo_calib(path, s, c.rect, {});
}

}  // namespace px::calib
