#pragma once
// The interactive viewer: a GLFW window with a Vulkan swapchain on the
// engine's own device (gpu::default_context(), asked for presentation
// first), the scene's frame renderer copying into the swapchain image and an
// ImGui panel drawn over it. Built only with libglfw3-dev and libimgui-dev.
#include <array>
#include <string>
#include <vector>

#include "splat/model.h"

namespace px::view {

struct ViewerOptions {
  std::vector<std::string> paths;
  std::string camera;                          // --camera: a transforms.json; its first frame
  std::string screenshot;                      // --screenshot: draw one frame, save it (PNG), exit
  std::string save_camera = "camera.json";     // where C writes the current camera
  std::string save_path = "camera_path.json";  // where K appends the current camera to the path
  int width = 0, height = 0;                   // 0: the camera's size, else 1280 x 720
  bool panel = true;
  float moving_scale = 0.5f;  // render resolution factor while the camera moves
  float fov = 50;             // degrees, horizontal (without --camera)
  std::string up = "z";
  std::array<float, 3> background = {0, 0, 0};
  int max_frames = 0;  // > 0: close after this many frames (tests)
};

// Opens the window and runs until it is closed; px::Error (exit 2) for an
// unreadable file, no display, or no surface support.
void run_viewer(const ViewerOptions& o);

// The viewer on a model that changes (live training): opens the window
// (before anything else creates the GPU context: it asks for presentation),
// with the live splats as the first layer and o.paths (the training data's
// cameras, say) after it. Each update() replaces the model (when given),
// shows the status line and draws one frame on the caller's thread; the
// caller's GPU work never sees the viewer's buffers. Once the user closes
// the window, update() does nothing and open() is false.
class LiveView {
 public:
  explicit LiveView(const ViewerOptions& o);
  ~LiveView();
  LiveView(const LiveView&) = delete;
  LiveView& operator=(const LiveView&) = delete;
  bool open() const;
  void update(const splat::Model* m, const std::string& status);
  int updates() const { return updates_; }

 private:
  ViewerOptions opt_;
  void* viewer_ = nullptr;  // the window (viewer.cpp)
  int updates_ = 0;
};

}  // namespace px::view
