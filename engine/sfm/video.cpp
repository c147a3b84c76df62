#include "sfm/video.h"

#include <cmath>
#include <filesystem>
#include <memory>

#include "core/error.h"
#include "core/image.h"
#include "core/log.h"
#include "core/progress.h"
#include "io/image_io.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libswscale/swscale.h>
}

namespace fs = std::filesystem;

namespace px::sfm {

namespace {

struct FormatClose {
  void operator()(AVFormatContext* f) const { avformat_close_input(&f); }
};
struct CodecFree {
  void operator()(AVCodecContext* c) const { avcodec_free_context(&c); }
};
struct FrameFree {
  void operator()(AVFrame* f) const { av_frame_free(&f); }
};
struct PacketFree {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};
struct SwsFree {
  void operator()(SwsContext* s) const { sws_freeContext(s); }
};

std::string av_error(int rc) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(rc, buf, sizeof buf);
  return buf;
}

// Timestamp tolerance: container time bases round frame times by up to a tick.
constexpr double kTolerance = 1e-3;

}  // namespace

void VideoOptions::check() const {
  check_option(std::isfinite(fps) && fps >= 0 && fps <= 1000, "--fps", "must be 0 (every frame) to 1000");
  check_option(ext == "jpg" || ext == "png", "--frame-format", "must be jpg or png");
  check_option(jpg_quality >= 1 && jpg_quality <= 100, "--jpg-quality", "must be 1..100");
  check_option(max_frames >= 0, "--max-frames", "must be >= 0");
}

std::vector<std::string> extract_frames(const std::string& video, const std::string& out_dir,
                                        const VideoOptions& opt) {
  opt.check();
  if (!fs::is_regular_file(video)) fail(video, "no such video file");
  av_log_set_level(AV_LOG_QUIET);  // errors are reported here, naming the file

  AVFormatContext* raw = nullptr;
  if (int rc = avformat_open_input(&raw, video.c_str(), nullptr, nullptr); rc < 0)
    fail(video, "cannot open video: " + av_error(rc));
  std::unique_ptr<AVFormatContext, FormatClose> fmt(raw);
  if (int rc = avformat_find_stream_info(fmt.get(), nullptr); rc < 0)
    fail(video, "cannot read stream info: " + av_error(rc));
  const AVCodec* codec = nullptr;
  int si = av_find_best_stream(fmt.get(), AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
  if (si < 0) fail(video, "no decodable video stream: " + av_error(si));
  AVStream* st = fmt->streams[si];
  std::unique_ptr<AVCodecContext, CodecFree> dec(avcodec_alloc_context3(codec));
  if (!dec) throw std::bad_alloc();
  if (int rc = avcodec_parameters_to_context(dec.get(), st->codecpar); rc < 0)
    fail(video, "codec parameters: " + av_error(rc));
  if (int rc = avcodec_open2(dec.get(), codec, nullptr); rc < 0)
    fail(video, std::string("cannot open the ") + codec->name + " decoder: " + av_error(rc));

  const double tb = av_q2d(st->time_base);
  const int64_t start = st->start_time != AV_NOPTS_VALUE ? st->start_time : 0;
  const AVRational rate = av_guess_frame_rate(fmt.get(), st, nullptr);
  const double frame_s = rate.num > 0 ? av_q2d(av_inv_q(rate)) : 0;
  double duration = st->duration != AV_NOPTS_VALUE    ? st->duration * tb
                    : fmt->duration != AV_NOPTS_VALUE ? fmt->duration / double(AV_TIME_BASE)
                                                      : 0;
  // For the progress bar only: targets k / fps below the duration, or the frame count.
  uint64_t expected = opt.fps > 0         ? uint64_t(std::max(1.0, std::ceil(duration * opt.fps - 1e-9)))
                      : st->nb_frames > 0 ? uint64_t(st->nb_frames)
                                          : uint64_t(duration / std::max(frame_s, 1e-3));
  if (opt.max_frames) expected = std::min<uint64_t>(expected, uint64_t(opt.max_frames));

  fs::create_directories(out_dir);
  std::unique_ptr<AVPacket, PacketFree> pkt(av_packet_alloc());
  std::unique_ptr<AVFrame, FrameFree> frame(av_frame_alloc());
  std::unique_ptr<SwsContext, SwsFree> sws;
  if (!pkt || !frame) throw std::bad_alloc();
  std::vector<std::string> out;
  Progress progress("frames", expected, "frame");
  int64_t decoded = 0, next = 0;  // frames decoded; index of the next target time next / fps
  bool full = false;

  // Takes every frame the decoder has ready (until max_frames).
  auto drain = [&]() {
    while (!full) {
      int rc = avcodec_receive_frame(dec.get(), frame.get());
      if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return;
      if (rc < 0)
        fail(video, strf("frame %lld: cannot decode: %s", (long long)decoded, av_error(rc).c_str()));
      int64_t ts = frame->best_effort_timestamp;
      double t = ts != AV_NOPTS_VALUE ? (ts - start) * tb : decoded * frame_s;
      ++decoded;
      bool keep = opt.fps <= 0 || t + kTolerance >= next / opt.fps;
      if (keep && opt.fps > 0) next = int64_t(std::floor((t + kTolerance) * opt.fps)) + 1;
      if (keep) {
        const int w = frame->width, h = frame->height;
        sws.reset(sws_getCachedContext(sws.release(), w, h, AVPixelFormat(frame->format), w, h,
                                       AV_PIX_FMT_RGB24, SWS_BICUBIC | SWS_ACCURATE_RND, nullptr, nullptr,
                                       nullptr));
        if (!sws)
          fail(video,
               strf("frame %lld: cannot convert pixel format %d to RGB", (long long)decoded, frame->format));
        ImageU8 im(w, h, 3);
        uint8_t* dst[1] = {im.data()};
        int stride[1] = {int(im.stride())};
        sws_scale(sws.get(), frame->data, frame->linesize, 0, h, dst, stride);
        std::string path =
            (fs::path(out_dir) / strf("frame_%06zu.%s", out.size() + 1, opt.ext.c_str())).string();
        opt.ext == "png" ? io::write_png(path, im) : io::write_jpg(path, im, opt.jpg_quality);
        out.push_back(path);
        progress.update(out.size());
        full = opt.max_frames > 0 && int(out.size()) >= opt.max_frames;
      }
      av_frame_unref(frame.get());
    }
  };

  for (int64_t packets = 0; !full; ++packets) {
    int rc = av_read_frame(fmt.get(), pkt.get());
    if (rc == AVERROR_EOF) break;
    if (rc < 0) fail(video, "cannot read: " + av_error(rc));
    if (pkt->stream_index == si) {
      rc = avcodec_send_packet(dec.get(), pkt.get());
      if (rc == AVERROR(EAGAIN)) {  // the decoder is full: take its frames, then it takes the packet
        drain();
        rc = avcodec_send_packet(dec.get(), pkt.get());
      }
      if (rc < 0)
        fail(video, strf("packet %lld: cannot decode: %s", (long long)packets, av_error(rc).c_str()));
      drain();
    }
    av_packet_unref(pkt.get());
  }
  if (!full) {
    avcodec_send_packet(dec.get(), nullptr);  // flush the frames the decoder holds back
    drain();
  }
  if (out.empty()) fail(video, "no video frames decoded");
  progress.finish();
  return out;
}

}  // namespace px::sfm
