#include "io/video.h"

#include <unistd.h>

#include <filesystem>

#include "core/error.h"
#include "core/log.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

namespace px::io {

struct VideoWriter::Impl {
  std::string path, tmp;
  int fps = 30, crf = 18, w = 0, h = 0, n = 0;
  AVFormatContext* fmt = nullptr;
  AVCodecContext* ctx = nullptr;
  AVStream* st = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* pkt = nullptr;
  SwsContext* sws = nullptr;
  bool done = false;

  [[noreturn]] void fail_av(const char* what, int rc) const {
    char msg[AV_ERROR_MAX_STRING_SIZE] = {};
    av_strerror(rc, msg, sizeof msg);
    fail(path, strf("%s: %s", what, msg));
  }
  void open(int width, int height) {
    w = width + (width & 1), h = height + (height & 1);
    tmp = path + ".tmp-" + std::to_string(getpid());
    if (int rc = avformat_alloc_output_context2(&fmt, nullptr, "mp4", tmp.c_str()); rc < 0 || !fmt)
      fail_av("mp4 muxer", rc);
    const AVCodec* codec = avcodec_find_encoder(AV_CODEC_ID_H264);
    if (!codec) fail(path, "no H.264 encoder in this libavcodec");
    st = avformat_new_stream(fmt, nullptr);
    ctx = avcodec_alloc_context3(codec);
    if (!st || !ctx) fail(path, "out of memory");
    ctx->width = w, ctx->height = h;
    ctx->time_base = {1, fps};
    ctx->framerate = {fps, 1};
    ctx->pix_fmt = AV_PIX_FMT_YUV420P;
    ctx->gop_size = 2 * fps;
    if (fmt->oformat->flags & AVFMT_GLOBALHEADER) ctx->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    av_opt_set(ctx->priv_data, "crf", std::to_string(crf).c_str(), 0);
    av_opt_set(ctx->priv_data, "preset", "medium", 0);
    if (int rc = avcodec_open2(ctx, codec, nullptr); rc < 0) fail_av("H.264 encoder", rc);
    if (int rc = avcodec_parameters_from_context(st->codecpar, ctx); rc < 0) fail_av("stream parameters", rc);
    st->time_base = ctx->time_base;
    if (int rc = avio_open(&fmt->pb, tmp.c_str(), AVIO_FLAG_WRITE); rc < 0)
      fail_av("cannot open for writing", rc);
    if (int rc = avformat_write_header(fmt, nullptr); rc < 0) fail_av("mp4 header", rc);
    frame = av_frame_alloc();
    pkt = av_packet_alloc();
    if (!frame || !pkt) fail(path, "out of memory");
    frame->format = AV_PIX_FMT_YUV420P, frame->width = w, frame->height = h;
    if (int rc = av_frame_get_buffer(frame, 0); rc < 0) fail_av("frame buffer", rc);
    sws = sws_getContext(w, h, AV_PIX_FMT_RGB24, w, h, AV_PIX_FMT_YUV420P, SWS_BICUBIC, nullptr, nullptr,
                         nullptr);
    if (!sws) fail(path, "no RGB to YUV converter");
  }
  void drain(AVFrame* f) {
    if (int rc = avcodec_send_frame(ctx, f); rc < 0) fail_av("encoding", rc);
    for (;;) {
      int rc = avcodec_receive_packet(ctx, pkt);
      if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return;
      if (rc < 0) fail_av("encoding", rc);
      // One frame long: without a duration the muxer's edit list ends at the last frame's start, cutting it.
      if (pkt->duration <= 0) pkt->duration = 1;
      av_packet_rescale_ts(pkt, ctx->time_base, st->time_base);
      pkt->stream_index = st->index;
      if (int wr = av_interleaved_write_frame(fmt, pkt); wr < 0) fail_av("write failed", wr);
    }
  }
  void close_all() {
    sws_freeContext(sws), sws = nullptr;
    av_packet_free(&pkt);
    av_frame_free(&frame);
    avcodec_free_context(&ctx);
    if (fmt) {
      if (fmt->pb) avio_closep(&fmt->pb);
      avformat_free_context(fmt), fmt = nullptr;
    }
  }
};

VideoWriter::VideoWriter(const std::string& path, int fps, int crf) : impl_(std::make_unique<Impl>()) {
  if (fps < 1 || fps > 1000) fail(path, strf("fps: %d is not 1-1000", fps));
  impl_->path = path, impl_->fps = fps, impl_->crf = crf;
  av_log_set_level(AV_LOG_ERROR);
}

VideoWriter::~VideoWriter() {
  impl_->close_all();
  if (!impl_->done && !impl_->tmp.empty()) {
    std::error_code ec;
    std::filesystem::remove(impl_->tmp, ec);
  }
}

int VideoWriter::frames() const { return impl_->n; }

void VideoWriter::add(const ImageU8& im) {
  Impl& v = *impl_;
  if (v.done) fail(v.path, "frames added after finish()");
  if (im.channels() < 1 || im.channels() > 4) fail(v.path, strf("frame: %d channels", im.channels()));
  if (!v.fmt) {
    try {
      v.open(im.width(), im.height());
    } catch (...) {
      v.close_all();
      std::error_code ec;
      std::filesystem::remove(v.tmp, ec);
      v.tmp.clear();
      throw;
    }
  }
  if (im.width() + (im.width() & 1) != v.w || im.height() + (im.height() & 1) != v.h)
    fail(v.path, strf("frame %d: %dx%d differs from the first frame's size", v.n, im.width(), im.height()));
  std::vector<uint8_t> rgb(size_t(v.w) * v.h * 3);
  for (int y = 0; y < v.h; ++y)
    for (int x = 0; x < v.w; ++x) {
      const int sx = std::min(x, im.width() - 1), sy = std::min(y, im.height() - 1), c = im.channels();
      for (int k = 0; k < 3; ++k) rgb[(size_t(y) * v.w + x) * 3 + k] = im.at(sx, sy, c >= 3 ? k : 0);
    }
  if (int rc = av_frame_make_writable(v.frame); rc < 0) v.fail_av("frame buffer", rc);
  const uint8_t* src[1] = {rgb.data()};
  const int stride[1] = {3 * v.w};
  sws_scale(v.sws, src, stride, 0, v.h, v.frame->data, v.frame->linesize);
  v.frame->pts = v.n++;
  v.drain(v.frame);
}

void VideoWriter::finish() {
  Impl& v = *impl_;
  if (v.done) return;
  if (!v.fmt) fail(v.path, "no frames");
  v.drain(nullptr);
  if (int rc = av_write_trailer(v.fmt); rc < 0) v.fail_av("mp4 trailer", rc);
  // The last buffered bytes reach the disk here: a full disk shows up now, before the rename.
  if (int rc = avio_closep(&v.fmt->pb); rc < 0) v.fail_av("mp4 close", rc);
  v.close_all();
  std::error_code ec;
  std::filesystem::rename(v.tmp, v.path, ec);
  if (ec) fail(v.path, "cannot rename into place: " + ec.message());
  v.done = true;
}

}  // namespace px::io
