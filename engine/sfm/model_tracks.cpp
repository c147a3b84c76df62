#include "sfm/model_tracks.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "sfm/bundle.h"
#include "sfm/solvers.h"

namespace px::sfm {

TrackedModel::TrackedModel(Reconstruction& r, double min_tri_angle_deg)
    : rec(r), min_angle_(min_tri_angle_deg * M_PI / 180) {
  for (auto& [id, im] : rec.images) im.point3D_ids.assign(im.points2D.size(), kNoPoint);
}

void TrackedModel::set_tracks(Tracks t) {
  tracks = std::move(t);
  point_of.assign(tracks.tracks.size(), kNoPoint);
}

int TrackedModel::registered() const {
  int n = 0;
  for (auto& [id, im] : rec.images) n += im.registered;
  return n;
}

bool TrackedModel::triangulate(const std::vector<const Image*>& ims, const std::vector<uint32_t>& kps,
                               Vec3& X) const {
  std::vector<Mat34> P;
  std::vector<Vec2> x;
  for (size_t i = 0; i < ims.size(); ++i) {
    P.push_back(pose_matrix(ims[i]->pose));
    x.push_back(camera(*ims[i]).unproject(ims[i]->points2D[kps[i]]));
  }
  std::optional<Vec3> r = sfm::triangulate(P, x);
  if (!r) return false;
  X = *r;
  for (const Image* im : ims)
    if (im->pose.apply(X).z() <= 0) return false;
  return true;
}

double TrackedModel::max_angle(const std::vector<const Image*>& ims, const Vec3& X) {
  double best = 0;
  for (size_t i = 0; i < ims.size(); ++i)
    for (size_t j = i + 1; j < ims.size(); ++j)
      best = std::max(best, triangulation_angle(ims[i]->pose.center(), ims[j]->pose.center(), X));
  return best;
}

bool TrackedModel::triangulate_track(uint32_t t, double max_error) {
  std::vector<const Image*> ims;
  std::vector<uint32_t> kps;
  for (const TrackElement& e : tracks.tracks[t]) {
    const Image& im = rec.images.at(e.image_id);
    if (im.registered && im.point3D_ids[e.point2D_idx] == kNoPoint) {
      ims.push_back(&im);
      kps.push_back(e.point2D_idx);
    }
  }
  if (point_of[t] != kNoPoint) {  // continue the track into newly registered images
    const int64_t pid = point_of[t];
    for (size_t i = 0; i < ims.size(); ++i)
      if (reprojection_error(rec, *ims[i], rec.points.at(pid).xyz, kps[i]) <= max_error)
        add_observation(pid, ims[i]->id, kps[i]);
    return true;
  }
  if (ims.size() < 2) return false;
  Vec3 X;
  if (!triangulate(ims, kps, X)) return false;
  std::vector<const Image*> keep;
  std::vector<uint32_t> keep_kp;
  for (size_t i = 0; i < ims.size(); ++i)
    if (reprojection_error(rec, *ims[i], X, kps[i]) <= max_error) {
      keep.push_back(ims[i]);
      keep_kp.push_back(kps[i]);
    }
  if (keep.size() < 2 || max_angle(keep, X) < min_angle_) return false;
  const int64_t pid = rec.next_point_id++;
  rec.points[pid].xyz = X;
  point_of[t] = pid;
  for (size_t i = 0; i < keep.size(); ++i) add_observation(pid, keep[i]->id, keep_kp[i]);
  return true;
}

void TrackedModel::add_observation(int64_t pid, uint32_t image, uint32_t kp) {
  Image& im = rec.images.at(image);
  if (im.point3D_ids[kp] != kNoPoint) return;
  im.point3D_ids[kp] = pid;
  rec.points.at(pid).track.push_back({image, kp});
}

void TrackedModel::delete_point(int64_t pid) {
  Point3D& p = rec.points.at(pid);
  for (const TrackElement& e : p.track) rec.images.at(e.image_id).point3D_ids[e.point2D_idx] = kNoPoint;
  const int64_t t = tracks.track_of(p.track.front().image_id, p.track.front().point2D_idx);
  if (t >= 0) point_of[size_t(t)] = kNoPoint;
  rec.points.erase(pid);
}

std::vector<int64_t> TrackedModel::point_ids() const {
  std::vector<int64_t> ids;
  for (auto& [pid, p] : rec.points) ids.push_back(pid);
  return ids;
}

void summarize(const Reconstruction& rec, MapperReport& rep) {
  rep.registered = 0;
  for (auto& [id, im] : rec.images) rep.registered += im.registered;
  rep.points = int(rec.points.size());
  double err = 0, len = 0;
  for (auto& [id, p] : rec.points) {
    err += p.error;
    len += double(p.track.size());
  }
  if (rep.points) rep.mean_reproj_error = err / rep.points, rep.mean_track_length = len / rep.points;
}

void TrackedModel::summarize(MapperReport& rep) const { sfm::summarize(rec, rep); }

}  // namespace px::sfm
