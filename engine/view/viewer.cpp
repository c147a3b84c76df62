#include "view/viewer.h"

#define GLFW_INCLUDE_VULKAN
#include <GLFW/glfw3.h>
#include <imgui.h>
#include <imgui_impl_glfw.h>
#include <imgui_impl_vulkan.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"
#include "io/image_io.h"
#include "view/camera_control.h"
#include "view/scene.h"

namespace px::view {

namespace {

using Clock = std::chrono::steady_clock;
using gpu::vk_struct;

void check_vk(VkResult r) {
  if (r != VK_SUCCESS) throw GpuError("imgui vulkan backend", r);
}

// Swapchain, its images' views and framebuffers, and the panel's render pass.
struct Swapchain {
  VkDevice dev = VK_NULL_HANDLE;
  VkSwapchainKHR sc = VK_NULL_HANDLE;
  VkFormat format = VK_FORMAT_UNDEFINED;
  VkExtent2D extent{};
  bool readable = false;  // TRANSFER_SRC usage: screenshots read the image back
  std::vector<VkImage> images;
  std::vector<VkImageView> views;
  std::vector<VkFramebuffer> fbs;
  void destroy_images() {
    for (auto f : fbs) vkDestroyFramebuffer(dev, f, nullptr);
    for (auto v : views) vkDestroyImageView(dev, v, nullptr);
    fbs.clear(), views.clear(), images.clear();
  }
};

struct Viewer {
  gpu::Context& ctx;
  const ViewerOptions& opt;
  GLFWwindow* win = nullptr;
  VkSurfaceKHR surface = VK_NULL_HANDLE;
  Swapchain sw;
  VkRenderPass pass = VK_NULL_HANDLE;
  VkDescriptorPool pool = VK_NULL_HANDLE;
  VkCommandBuffer cmd = VK_NULL_HANDLE;
  VkFence fence = VK_NULL_HANDLE;
  VkSemaphore acquired = VK_NULL_HANDLE, rendered = VK_NULL_HANDLE;
  bool imgui_glfw = false, imgui_vk = false;

  std::vector<Layer> layers;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  CameraControl control;
  std::optional<splat::Camera> exact;  // a dataset / --camera camera, until the user moves
  std::vector<std::pair<std::string, splat::Camera>> dataset_cams;
  std::vector<splat::Camera> path;  // recorded with K
  int cam_index = -1;
  FrameRenderer frame;
  FrameOptions fo;
  bool panel = true, want_screenshot = false;
  float moving_scale_ui = 0.5f;
  int shots = 0;
  Clock::time_point last_move = Clock::now() - std::chrono::seconds(10);
  double frame_ms = 0, fps = 0;
  bool last_was_reduced = false, need_render = true;
  std::string status;

  Viewer(gpu::Context& c, const ViewerOptions& o) : ctx(c), opt(o), frame(c) {}
  ~Viewer();
  void open_window(int w, int h);
  void create_swapchain();
  void init_imgui();
  void run();
  bool draw(bool screenshot_now);
  void build_panel();
  void snap(int i);
  void save_screenshot(const std::string& path, const gpu::Buffer& rb);
};

Viewer* from(GLFWwindow* w) { return static_cast<Viewer*>(glfwGetWindowUserPointer(w)); }

void on_mouse_button(GLFWwindow* w, int button, int action, int mods) {
  if (ImGui::GetCurrentContext() && ImGui::GetIO().WantCaptureMouse && action == GLFW_PRESS) return;
  Button b = button == GLFW_MOUSE_BUTTON_LEFT    ? Button::left
             : button == GLFW_MOUSE_BUTTON_RIGHT ? Button::right
                                                 : Button::middle;
  from(w)->control.button(b, action == GLFW_PRESS, mods & GLFW_MOD_SHIFT);
}

void on_cursor(GLFWwindow* w, double x, double y) {
  int fw, fh;
  glfwGetWindowSize(w, &fw, &fh);
  from(w)->control.cursor(x, y, fw);
}

void on_scroll(GLFWwindow* w, double, double dy) {
  if (ImGui::GetCurrentContext() && ImGui::GetIO().WantCaptureMouse) return;
  from(w)->control.scroll(dy);
}

void on_key(GLFWwindow* w, int key, int, int action, int mods) {
  if (ImGui::GetCurrentContext() && ImGui::GetIO().WantCaptureKeyboard) return;
  Viewer& v = *from(w);
  const bool down = action != GLFW_RELEASE;
  switch (key) {
    case GLFW_KEY_W:
      return v.control.key(Key::w, down);
    case GLFW_KEY_A:
      return v.control.key(Key::a, down);
    case GLFW_KEY_S:
      return v.control.key(Key::s, down);
    case GLFW_KEY_D:
      return v.control.key(Key::d, down);
    case GLFW_KEY_Q:
      return v.control.key(Key::q, down);
    case GLFW_KEY_E:
      return v.control.key(Key::e, down);
    case GLFW_KEY_LEFT_SHIFT:
      return v.control.key(Key::shift, down);
    default:
      break;
  }
  if (action != GLFW_PRESS) return;
  if (key == GLFW_KEY_ESCAPE) glfwSetWindowShouldClose(w, 1);
  else if (key == GLFW_KEY_F) v.control.mode = v.control.mode == Mode::fly ? Mode::orbit : Mode::fly;
  else if (key == GLFW_KEY_R) v.control.reset(), v.exact.reset();
  else if (key == GLFW_KEY_H) v.panel = !v.panel, v.need_render = true;
  else if (key == GLFW_KEY_N || key == GLFW_KEY_RIGHT) v.snap(v.cam_index + 1);
  else if (key == GLFW_KEY_P || key == GLFW_KEY_LEFT) v.snap(v.cam_index - 1);
  else if (key == GLFW_KEY_F12) v.want_screenshot = true;
  else if (key == GLFW_KEY_K) {
    int fw, fh;
    glfwGetFramebufferSize(w, &fw, &fh);
    v.path.push_back(v.exact ? scaled(*v.exact, fw, fh) : v.control.camera(fw, fh));
    write_camera_path(v.opt.save_path, v.path, v.origin);
    v.status = strf("camera path: %zu frames in %s", v.path.size(), v.opt.save_path.c_str());
    std::printf("%s\n", v.status.c_str());
  } else if (key == GLFW_KEY_C && !(mods & GLFW_MOD_CONTROL)) {
    int fw, fh;
    glfwGetFramebufferSize(w, &fw, &fh);
    splat::Camera cam = v.exact ? scaled(*v.exact, fw, fh) : v.control.camera(fw, fh);
    write_camera_json(v.opt.save_camera, cam, v.origin);
    v.status = "camera saved to " + v.opt.save_camera;
    std::printf("%s\n", v.status.c_str());
  }
}

void Viewer::snap(int i) {
  if (dataset_cams.empty()) return;
  const int n = int(dataset_cams.size());
  cam_index = ((i % n) + n) % n;
  control.set_camera(dataset_cams[size_t(cam_index)].second);
  control.take_changed();
  exact = dataset_cams[size_t(cam_index)].second;
  need_render = true;
}

void Viewer::open_window(int w, int h) {
  glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);
  win = glfwCreateWindow(w, h, "parallax view", nullptr, nullptr);
  if (!win) throw Error("view: cannot create a window (no display or no Vulkan window support)");
  glfwSetWindowUserPointer(win, this);
  // Ours first: ImGui's GLFW backend chains to them.
  glfwSetMouseButtonCallback(win, on_mouse_button);
  glfwSetCursorPosCallback(win, on_cursor);
  glfwSetScrollCallback(win, on_scroll);
  glfwSetKeyCallback(win, on_key);
  if (glfwCreateWindowSurface(ctx.instance(), win, nullptr, &surface) != VK_SUCCESS)
    throw Error("view: no surface support: cannot create a Vulkan surface for the window");
  VkBool32 ok = VK_FALSE;
  vkGetPhysicalDeviceSurfaceSupportKHR(ctx.physical(), ctx.queue_family(), surface, &ok);
  if (!ok)
    throw Error("view: no surface support: device '" + ctx.features().name +
                "' cannot present to this window");
}

void Viewer::create_swapchain() {
  VkDevice dev = ctx.device();
  sw.dev = dev;
  VkSurfaceCapabilitiesKHR caps;
  PX_VK(vkGetPhysicalDeviceSurfaceCapabilitiesKHR(ctx.physical(), surface, &caps));
  uint32_t n = 0;
  vkGetPhysicalDeviceSurfaceFormatsKHR(ctx.physical(), surface, &n, nullptr);
  std::vector<VkSurfaceFormatKHR> fmts(n);
  vkGetPhysicalDeviceSurfaceFormatsKHR(ctx.physical(), surface, &n, fmts.data());
  // UNORM: the frame's bytes are shown as they are (the PNGs of `splat render` hold the same values).
  VkSurfaceFormatKHR pick{VK_FORMAT_UNDEFINED, VK_COLOR_SPACE_SRGB_NONLINEAR_KHR};
  for (auto want : {VK_FORMAT_B8G8R8A8_UNORM, VK_FORMAT_R8G8B8A8_UNORM})
    for (auto& f : fmts)
      if (pick.format == VK_FORMAT_UNDEFINED && f.format == want) pick = f;
  if (pick.format == VK_FORMAT_UNDEFINED)
    throw Error("view: no surface support: the window offers no 8-bit RGBA/BGRA UNORM format");
  if (!(caps.supportedUsageFlags & VK_IMAGE_USAGE_TRANSFER_DST_BIT))
    throw Error("view: no surface support: swapchain images cannot be copied to");
  sw.readable = caps.supportedUsageFlags & VK_IMAGE_USAGE_TRANSFER_SRC_BIT;
  vkGetPhysicalDeviceSurfacePresentModesKHR(ctx.physical(), surface, &n, nullptr);
  std::vector<VkPresentModeKHR> modes(n);
  vkGetPhysicalDeviceSurfacePresentModesKHR(ctx.physical(), surface, &n, modes.data());
  // No frame-rate cap: immediate, else mailbox, else FIFO (always there).
  VkPresentModeKHR mode = VK_PRESENT_MODE_FIFO_KHR;
  for (auto want : {VK_PRESENT_MODE_MAILBOX_KHR, VK_PRESENT_MODE_IMMEDIATE_KHR})
    if (std::find(modes.begin(), modes.end(), want) != modes.end()) mode = want;
  int fw, fh;
  glfwGetFramebufferSize(win, &fw, &fh);
  VkExtent2D ext = caps.currentExtent;
  if (ext.width == 0xffffffffu) {
    ext.width = std::clamp(uint32_t(fw), caps.minImageExtent.width, caps.maxImageExtent.width);
    ext.height = std::clamp(uint32_t(fh), caps.minImageExtent.height, caps.maxImageExtent.height);
  }
  uint32_t count = std::max(caps.minImageCount + 1, 2u);
  if (caps.maxImageCount) count = std::min(count, caps.maxImageCount);
  auto ci = vk_struct<VkSwapchainCreateInfoKHR>(VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR);
  ci.surface = surface;
  ci.minImageCount = count;
  ci.imageFormat = pick.format;
  ci.imageColorSpace = pick.colorSpace;
  ci.imageExtent = ext;
  ci.imageArrayLayers = 1;
  ci.imageUsage = VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT |
                  (sw.readable ? VK_IMAGE_USAGE_TRANSFER_SRC_BIT : 0);
  ci.imageSharingMode = VK_SHARING_MODE_EXCLUSIVE;
  ci.preTransform = caps.currentTransform;
  ci.compositeAlpha =
      (caps.supportedCompositeAlpha & VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR)
          ? VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR
          : VkCompositeAlphaFlagBitsKHR(caps.supportedCompositeAlpha & -caps.supportedCompositeAlpha);
  ci.presentMode = mode;
  ci.clipped = VK_TRUE;
  ci.oldSwapchain = sw.sc;
  VkSwapchainKHR next;
  PX_VK(vkCreateSwapchainKHR(dev, &ci, nullptr, &next));
  sw.destroy_images();
  if (sw.sc) vkDestroySwapchainKHR(dev, sw.sc, nullptr);
  sw.sc = next;
  sw.extent = ext;
  if (pass && sw.format != pick.format) vkDestroyRenderPass(dev, pass, nullptr), pass = VK_NULL_HANDLE;
  sw.format = pick.format;
  fo.bgra = pick.format == VK_FORMAT_B8G8R8A8_UNORM;
  if (!pass) {
    // The frame is copied in first (transfer), then the panel is drawn over it.
    VkAttachmentDescription a{};
    a.format = sw.format;
    a.samples = VK_SAMPLE_COUNT_1_BIT;
    a.loadOp = VK_ATTACHMENT_LOAD_OP_LOAD;
    a.storeOp = VK_ATTACHMENT_STORE_OP_STORE;
    a.stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE;
    a.stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE;
    a.initialLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
    a.finalLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
    VkAttachmentReference ref{0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
    VkSubpassDescription sub{};
    sub.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
    sub.colorAttachmentCount = 1;
    sub.pColorAttachments = &ref;
    VkSubpassDependency dep{};
    dep.srcSubpass = VK_SUBPASS_EXTERNAL;
    dep.dstSubpass = 0;
    dep.srcStageMask = VK_PIPELINE_STAGE_TRANSFER_BIT;
    dep.dstStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT;
    dep.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
    dep.dstAccessMask = VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
    auto rp = vk_struct<VkRenderPassCreateInfo>(VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO);
    rp.attachmentCount = 1;
    rp.pAttachments = &a;
    rp.subpassCount = 1;
    rp.pSubpasses = &sub;
    rp.dependencyCount = 1;
    rp.pDependencies = &dep;
    PX_VK(vkCreateRenderPass(dev, &rp, nullptr, &pass));
  }
  vkGetSwapchainImagesKHR(dev, sw.sc, &n, nullptr);
  sw.images.resize(n);
  vkGetSwapchainImagesKHR(dev, sw.sc, &n, sw.images.data());
  for (VkImage im : sw.images) {
    auto vi = vk_struct<VkImageViewCreateInfo>(VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO);
    vi.image = im;
    vi.viewType = VK_IMAGE_VIEW_TYPE_2D;
    vi.format = sw.format;
    vi.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    VkImageView v;
    PX_VK(vkCreateImageView(dev, &vi, nullptr, &v));
    sw.views.push_back(v);
    auto fi = vk_struct<VkFramebufferCreateInfo>(VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO);
    fi.renderPass = pass;
    fi.attachmentCount = 1;
    fi.pAttachments = &v;
    fi.width = ext.width;
    fi.height = ext.height;
    fi.layers = 1;
    VkFramebuffer fb;
    PX_VK(vkCreateFramebuffer(dev, &fi, nullptr, &fb));
    sw.fbs.push_back(fb);
  }
  if (imgui_vk) ImGui_ImplVulkan_SetMinImageCount(count);
  need_render = true;
}

void Viewer::init_imgui() {
  VkDevice dev = ctx.device();
  VkDescriptorPoolSize ps{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 8};
  auto pi = vk_struct<VkDescriptorPoolCreateInfo>(VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO);
  pi.flags = VK_DESCRIPTOR_POOL_CREATE_FREE_DESCRIPTOR_SET_BIT;
  pi.maxSets = 8;
  pi.poolSizeCount = 1;
  pi.pPoolSizes = &ps;
  PX_VK(vkCreateDescriptorPool(dev, &pi, nullptr, &pool));
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini in the user's folder
  ImGui::StyleColorsDark();
  imgui_glfw = ImGui_ImplGlfw_InitForVulkan(win, true);
  ImGui_ImplVulkan_InitInfo ii{};
  ii.Instance = ctx.instance();
  ii.PhysicalDevice = ctx.physical();
  ii.Device = dev;
  ii.QueueFamily = ctx.queue_family();
  ii.Queue = ctx.queue();
  ii.PipelineCache = VK_NULL_HANDLE;
  ii.DescriptorPool = pool;
  ii.MinImageCount = 2;
  ii.ImageCount = uint32_t(sw.images.size());
  ii.MSAASamples = VK_SAMPLE_COUNT_1_BIT;
  ii.CheckVkResultFn = check_vk;
  imgui_vk = ImGui_ImplVulkan_Init(&ii, pass);
  // The font atlas, uploaded once.
  auto bi = vk_struct<VkCommandBufferBeginInfo>(VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO);
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  PX_VK(vkBeginCommandBuffer(cmd, &bi));
  ImGui_ImplVulkan_CreateFontsTexture(cmd);
  PX_VK(vkEndCommandBuffer(cmd));
  auto si = vk_struct<VkSubmitInfo>(VK_STRUCTURE_TYPE_SUBMIT_INFO);
  si.commandBufferCount = 1;
  si.pCommandBuffers = &cmd;
  PX_VK(vkQueueSubmit(ctx.queue(), 1, &si, fence));
  PX_VK(vkWaitForFences(dev, 1, &fence, VK_TRUE, UINT64_MAX));
  PX_VK(vkResetFences(dev, 1, &fence));
  ImGui_ImplVulkan_DestroyFontUploadObjects();
}

Viewer::~Viewer() {
  VkDevice dev = ctx.device();
  vkDeviceWaitIdle(dev);
  if (imgui_vk) ImGui_ImplVulkan_Shutdown();
  if (imgui_glfw) ImGui_ImplGlfw_Shutdown();
  if (ImGui::GetCurrentContext()) ImGui::DestroyContext();
  if (pool) vkDestroyDescriptorPool(dev, pool, nullptr);
  sw.destroy_images();
  if (sw.sc) vkDestroySwapchainKHR(dev, sw.sc, nullptr);
  if (pass) vkDestroyRenderPass(dev, pass, nullptr);
  if (fence) vkDestroyFence(dev, fence, nullptr);
  if (acquired) vkDestroySemaphore(dev, acquired, nullptr);
  if (rendered) vkDestroySemaphore(dev, rendered, nullptr);
  if (cmd) vkFreeCommandBuffers(dev, ctx.command_pool(), 1, &cmd);
  if (surface) vkDestroySurfaceKHR(ctx.instance(), surface, nullptr);
  if (win) glfwDestroyWindow(win);
  glfwTerminate();
}

void Viewer::build_panel() {
  ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(300, 0), ImGuiCond_FirstUseEver);
  ImGui::Begin("parallax view");
  ImGui::Text("%.1f fps  %.1f ms/frame%s", fps, frame_ms, last_was_reduced ? "  (moving: reduced)" : "");
  const FrameTimes& t = frame.times();
  ImGui::Text("GPU: splats/NeRF %.1f ms, points %.1f ms", t.splat_ms, t.points_ms);
  ImGui::Text("%zu splats, %zu points", frame.splats(), frame.points());
  ImGui::Separator();
  for (size_t i = 0; i < layers.size(); ++i) {
    Layer& L = layers[i];
    ImGui::PushID(int(i));
    if (ImGui::Checkbox(L.name.c_str(), &L.visible)) L.dirty = true, need_render = true;
    if (L.kind == Layer::Kind::points || L.kind == Layer::Kind::cameras) {
      int size = int(L.point_size);
      if (ImGui::SliderInt("point size", &size, 1, 8))
        L.point_size = uint32_t(size), L.dirty = need_render = true;
      int c = int(L.color_by);
      if (ImGui::Combo("colour", &c, "rgb\0height\0intensity\0normal\0white\0"))
        L.color_by = ColorBy(c), L.dirty = need_render = true;
    }
    ImGui::PopID();
  }
  ImGui::Separator();
  int sh = int(fo.sh_degree);
  if (ImGui::SliderInt("SH degree", &sh, 0, 3)) fo.sh_degree = uint32_t(sh), need_render = true;
  if (ImGui::ColorEdit3("background", fo.background.data())) need_render = true;
  int mode = fo.depth ? 1 : 0;
  if (ImGui::Combo("render", &mode, "colour\0depth\0")) {
    fo.depth = mode == 1, need_render = true;
    // Near and far: the scene's bounds seen from here.
    const Bounds b = scene_bounds(layers);
    const auto e = control.eye();
    const float d =
        std::sqrt((b.centre[0] - e[0]) * (b.centre[0] - e[0]) + (b.centre[1] - e[1]) * (b.centre[1] - e[1]) +
                  (b.centre[2] - e[2]) * (b.centre[2] - e[2]));
    fo.depth_near = std::max(0.f, d - b.radius), fo.depth_far = d + b.radius;
  }
  float fov = control.fov() * 180.f / 3.14159265f;
  if (ImGui::SliderFloat("fov", &fov, 10, 120)) control.set_fov(fov * 3.14159265f / 180.f), exact.reset();
  bool fly = control.mode == Mode::fly;
  if (ImGui::Checkbox("fly (F; WASD QE)", &fly)) control.mode = fly ? Mode::fly : Mode::orbit;
  ImGui::SliderFloat("moving scale", &moving_scale_ui, 0.1f, 1.f);
  if (ImGui::Button("reset (R)")) control.reset(), exact.reset();
  ImGui::SameLine();
  if (ImGui::Button("save camera (C)")) {
    int fw, fh;
    glfwGetFramebufferSize(win, &fw, &fh);
    write_camera_json(opt.save_camera, exact ? scaled(*exact, fw, fh) : control.camera(fw, fh), origin);
    status = "camera saved to " + opt.save_camera;
  }
  if (!dataset_cams.empty()) {
    ImGui::Text("camera %d / %zu: %s", cam_index + 1, dataset_cams.size(),
                cam_index >= 0 ? dataset_cams[size_t(cam_index)].first.c_str() : "-");
    if (ImGui::Button("< prev (P)")) snap(cam_index - 1);
    ImGui::SameLine();
    if (ImGui::Button("next (N) >")) snap(cam_index + 1);
  }
  const auto e = control.eye();
  ImGui::Text("eye %.3f %.3f %.3f", e[0] + origin[0], e[1] + origin[1], e[2] + origin[2]);
  if (!status.empty()) ImGui::TextUnformatted(status.c_str());
  ImGui::End();
}

void Viewer::save_screenshot(const std::string& path, const gpu::Buffer& rb) {
  const uint32_t W = sw.extent.width, H = sw.extent.height;
  std::vector<uint32_t> px = rb.download<uint32_t>(uint64_t(W) * H);
  ImageU8 im(int(W), int(H), 3);
  const bool bgra = sw.format == VK_FORMAT_B8G8R8A8_UNORM;
  for (size_t i = 0; i < px.size(); ++i) {
    uint8_t b0 = px[i] & 255, b1 = (px[i] >> 8) & 255, b2 = (px[i] >> 16) & 255;
    im.data()[i * 3] = bgra ? b2 : b0, im.data()[i * 3 + 1] = b1, im.data()[i * 3 + 2] = bgra ? b0 : b2;
  }
  io::write_png(path, im);
  status = "screenshot saved to " + path;
}

// One frame: render the scene if the camera or a setting changed (reduced
// while moving, full once it stops), copy it into the next swapchain image,
// draw the panel over it, present. With screenshot_now, the image is also read
// back and saved. False when the swapchain had to be recreated first.
bool Viewer::draw(bool screenshot_now) {
  VkDevice dev = ctx.device();
  int fw, fh;
  glfwGetFramebufferSize(win, &fw, &fh);
  if (fw <= 0 || fh <= 0) return false;  // minimised
  if (uint32_t(fw) != sw.extent.width || uint32_t(fh) != sw.extent.height) {
    vkDeviceWaitIdle(dev);
    create_swapchain();
  }
  const uint32_t W = sw.extent.width, H = sw.extent.height;
  const auto now = Clock::now();
  if (control.take_changed()) exact.reset(), last_move = now, need_render = true;
  const bool moving = !screenshot_now && now - last_move < std::chrono::milliseconds(300);
  if (last_was_reduced && !moving) need_render = true;  // refine once it stops
  if (frame.width() != W || frame.height() != H) need_render = true;
  if (need_render) {
    const auto t0 = Clock::now();
    const float s = moving ? std::clamp(moving_scale_ui, 0.05f, 1.f) : 1.f;
    const int rw = std::max(1, int(std::lround(W * s))), rh = std::max(1, int(std::lround(H * s)));
    splat::Camera cam = exact ? scaled(*exact, rw, rh) : control.camera(rw, rh);
    frame.sync(layers, fo);
    frame.render(cam, fo, W, H);
    frame_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    fps = 1000.0 / std::max(frame_ms, 1e-3);
    last_was_reduced = s < 1.f;
    need_render = false;
  }
  ImGui_ImplVulkan_NewFrame();
  ImGui_ImplGlfw_NewFrame();
  ImGui::NewFrame();
  if (panel) build_panel();
  ImGui::Render();

  uint32_t idx = 0;
  VkResult r = vkAcquireNextImageKHR(dev, sw.sc, UINT64_MAX, acquired, VK_NULL_HANDLE, &idx);
  if (r == VK_ERROR_OUT_OF_DATE_KHR) {
    vkDeviceWaitIdle(dev);
    create_swapchain();
    return false;
  }
  if (r != VK_SUCCESS && r != VK_SUBOPTIMAL_KHR) PX_VK(r);
  gpu::Buffer readback;
  const bool shoot = screenshot_now && sw.readable;
  if (shoot) readback = gpu::Buffer(ctx, uint64_t(W) * H * 4, gpu::Memory::readback);

  PX_VK(vkResetCommandBuffer(cmd, 0));
  auto bi = vk_struct<VkCommandBufferBeginInfo>(VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO);
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  PX_VK(vkBeginCommandBuffer(cmd, &bi));
  // The frame was written by compute in an earlier submit: make it visible to the copy.
  auto mb = vk_struct<VkMemoryBarrier>(VK_STRUCTURE_TYPE_MEMORY_BARRIER);
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
  auto ib = vk_struct<VkImageMemoryBarrier>(VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER);
  ib.srcAccessMask = 0;
  ib.dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
  ib.oldLayout = VK_IMAGE_LAYOUT_UNDEFINED;
  ib.newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
  ib.srcQueueFamilyIndex = ib.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
  ib.image = sw.images[idx];
  ib.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
  vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 1, &mb, 0, nullptr, 1, &ib);
  VkBufferImageCopy region{};
  region.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
  region.imageExtent = {W, H, 1};
  vkCmdCopyBufferToImage(cmd, frame.output().handle(), sw.images[idx], VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                         1, &region);
  auto rp = vk_struct<VkRenderPassBeginInfo>(VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO);
  rp.renderPass = pass;
  rp.framebuffer = sw.fbs[idx];
  rp.renderArea.extent = sw.extent;
  vkCmdBeginRenderPass(cmd, &rp, VK_SUBPASS_CONTENTS_INLINE);
  ImGui_ImplVulkan_RenderDrawData(ImGui::GetDrawData(), cmd);
  vkCmdEndRenderPass(cmd);
  if (shoot) {
    ib.srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
    ib.dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
    ib.oldLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
    ib.newLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
                         0, 0, nullptr, 0, nullptr, 1, &ib);
    vkCmdCopyImageToBuffer(cmd, sw.images[idx], VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, readback.handle(), 1,
                           &region);
    ib.srcAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
    ib.dstAccessMask = 0;
    ib.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL;
    ib.newLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
    auto hb = vk_struct<VkMemoryBarrier>(VK_STRUCTURE_TYPE_MEMORY_BARRIER);
    hb.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
    hb.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT,
                         VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT | VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &hb, 0,
                         nullptr, 1, &ib);
  }
  PX_VK(vkEndCommandBuffer(cmd));
  const VkPipelineStageFlags wait_stage = VK_PIPELINE_STAGE_TRANSFER_BIT;
  auto si = vk_struct<VkSubmitInfo>(VK_STRUCTURE_TYPE_SUBMIT_INFO);
  si.waitSemaphoreCount = 1;
  si.pWaitSemaphores = &acquired;
  si.pWaitDstStageMask = &wait_stage;
  si.commandBufferCount = 1;
  si.pCommandBuffers = &cmd;
  si.signalSemaphoreCount = 1;
  si.pSignalSemaphores = &rendered;
  PX_VK(vkQueueSubmit(ctx.queue(), 1, &si, fence));
  auto pi = vk_struct<VkPresentInfoKHR>(VK_STRUCTURE_TYPE_PRESENT_INFO_KHR);
  pi.waitSemaphoreCount = 1;
  pi.pWaitSemaphores = &rendered;
  pi.swapchainCount = 1;
  pi.pSwapchains = &sw.sc;
  pi.pImageIndices = &idx;
  VkResult pr = vkQueuePresentKHR(ctx.queue(), &pi);
  PX_VK(vkWaitForFences(dev, 1, &fence, VK_TRUE, UINT64_MAX));
  PX_VK(vkResetFences(dev, 1, &fence));
  if (screenshot_now) {
    if (shoot)
      save_screenshot(opt.screenshot.empty() ? strf("parallax-view-%d.png", ++shots) : opt.screenshot,
                      readback);
    else {
      // The window's images cannot be read: the frame without the panel.
      log::warn("view: swapchain images are not readable; the screenshot leaves out the panel");
      io::write_png(opt.screenshot.empty() ? strf("parallax-view-%d.png", ++shots) : opt.screenshot,
                    frame.download_rgb(fo.bgra));
    }
  }
  if (pr == VK_ERROR_OUT_OF_DATE_KHR || pr == VK_SUBOPTIMAL_KHR) {
    vkDeviceWaitIdle(dev);
    create_swapchain();
  } else if (pr != VK_SUCCESS) {
    PX_VK(pr);
  }
  return true;
}

void Viewer::run() {
  int frames = 0;
  auto prev = Clock::now();
  const bool one_shot = !opt.screenshot.empty();
  while (!glfwWindowShouldClose(win)) {
    const bool busy = need_render || last_was_reduced || control.mode == Mode::fly || want_screenshot;
    // Idle: sleep until an event (the frame is already on screen).
    if (busy || one_shot || opt.max_frames > 0) glfwPollEvents();
    else glfwWaitEventsTimeout(0.1);
    const auto now = Clock::now();
    control.update(std::chrono::duration<double>(now - prev).count());
    prev = now;
    // ImGui hides a window in the frame that first measures it: shoot from the third.
    const bool shot = (one_shot && (!panel || frames >= 2)) || want_screenshot;
    if (!draw(shot)) continue;
    if (shot && !one_shot) std::printf("%s\n", status.c_str());
    want_screenshot = false;
    ++frames;
    if ((one_shot && shot) || (opt.max_frames > 0 && frames >= opt.max_frames)) break;
  }
}

// Loads the layers (before any window: an unreadable file fails without a
// display), opens the window on the default context and sets the home view.
// `live`: a splat layer the caller fills (LiveView), first in the list.
std::unique_ptr<Viewer> start(const ViewerOptions& o, bool live) {
  if (o.paths.empty() && !live) throw Error("view: nothing to show (give one or more files or folders)");
  if (o.width < 0 || o.height < 0 || o.width > 16384 || o.height > 16384)
    throw Error("invalid option --width/--height: must be in [1, 16384]");
  if (!(o.moving_scale > 0 && o.moving_scale <= 1))
    throw Error("invalid option --moving-scale: must be in (0, 1]");
  if (o.up != "y" && o.up != "z") throw Error("invalid option --up: must be y or z");
  std::vector<Layer> layers;
  if (live) {
    layers.emplace_back();
    layers[0].kind = Layer::Kind::splats;
    layers[0].name = "training";
  }
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  bool origin_set = live;  // a trained model is in its data's frame: no recentring
  for (const auto& p : o.paths) layers.push_back(load_layer(p, origin, origin_set));
  std::optional<splat::Camera> cam0;
  if (!o.camera.empty()) cam0 = read_camera_json(o.camera, origin, o.width, o.height);
  const int W = o.width > 0 ? o.width : cam0 ? cam0->width : 1280;
  const int H = o.height > 0 ? o.height : cam0 ? cam0->height : 720;

  glfwSetErrorCallback([](int, const char* what) { log::debug("glfw: %s", what); });
  if (!glfwInit()) throw Error("view: no display: cannot open a window (is $DISPLAY set? try xvfb-run)");
  struct Terminate {
    bool armed = true;
    ~Terminate() {
      if (armed) glfwTerminate();
    }
  } terminate;
  if (!glfwVulkanSupported())
    throw Error("view: no surface support: the Vulkan loader has no window-system surface");
  uint32_t n = 0;
  const char** names = glfwGetRequiredInstanceExtensions(&n);
  if (!names) throw Error("view: no surface support: no Vulkan surface extensions for this window system");
  gpu::set_presentation_extensions(std::vector<std::string>(names, names + n));
  gpu::Context& ctx = gpu::default_context();
  if (!ctx.swapchain())
    throw Error("view: no surface support: device '" + ctx.features().name +
                "' has no VK_KHR_swapchain with a graphics + compute queue");

  auto vp = std::make_unique<Viewer>(ctx, o);
  terminate.armed = false;  // the viewer's destructor terminates GLFW from here on
  Viewer& v = *vp;
  v.layers = std::move(layers);
  v.origin = origin;
  v.panel = o.panel;
  v.moving_scale_ui = o.moving_scale;
  v.fo.background = o.background;
  v.fo.up = o.up == "z" ? std::array<float, 3>{0, 0, 1} : std::array<float, 3>{0, 1, 0};
  v.control.set_up(v.fo.up);
  v.control.set_fov(o.fov * 3.14159265f / 180.f);
  for (const auto& L : v.layers)
    for (size_t i = 0; i < L.cameras.size(); ++i) v.dataset_cams.push_back({L.camera_names[i], L.cameras[i]});
  // Home: the scene's robust bounds seen from 30 degrees above the horizon.
  const Bounds b = scene_bounds(v.layers);
  // Far enough that the radius fits the narrower of the two fields of view.
  const float half = std::atan(std::tan(0.5f * v.control.fov()) * std::min(1.f, float(H) / float(W)));
  const float d = 1.3f * b.radius / std::sin(half);
  const std::array<float, 3>& up = v.fo.up;
  std::array<float, 3> side = up[2] ? std::array<float, 3>{0, -1, 0} : std::array<float, 3>{0, 0, 1};
  std::array<float, 3> eye;
  for (int k = 0; k < 3; ++k) eye[k] = b.centre[k] + d * (0.866f * side[k] + 0.5f * up[k]);
  v.control.look_at(eye, b.centre);
  v.control.take_changed();  // the first frame is not a move
  v.control.fly_speed = b.radius;
  if (cam0) {
    v.control.set_camera(*cam0);
    v.control.take_changed();
    v.exact = cam0;
  }

  v.open_window(W, H);
  auto ci = vk_struct<VkCommandBufferAllocateInfo>(VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO);
  ci.commandPool = ctx.command_pool();
  ci.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ci.commandBufferCount = 1;
  PX_VK(vkAllocateCommandBuffers(ctx.device(), &ci, &v.cmd));
  auto fi = vk_struct<VkFenceCreateInfo>(VK_STRUCTURE_TYPE_FENCE_CREATE_INFO);
  PX_VK(vkCreateFence(ctx.device(), &fi, nullptr, &v.fence));
  auto sci = vk_struct<VkSemaphoreCreateInfo>(VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO);
  PX_VK(vkCreateSemaphore(ctx.device(), &sci, nullptr, &v.acquired));
  PX_VK(vkCreateSemaphore(ctx.device(), &sci, nullptr, &v.rendered));
  v.create_swapchain();
  v.init_imgui();
  return vp;
}

}  // namespace

void run_viewer(const ViewerOptions& o) { start(o, false)->run(); }

LiveView::LiveView(const ViewerOptions& o) : opt_(o) {
  opt_.screenshot.clear();
  viewer_ = start(opt_, true).release();
}

LiveView::~LiveView() { delete static_cast<Viewer*>(viewer_); }

bool LiveView::open() const { return viewer_ != nullptr; }

void LiveView::update(const splat::Model* m, const std::string& status) {
  auto* v = static_cast<Viewer*>(viewer_);
  if (!v) return;
  if (m) {
    // The model's centre is unknown until the first model: frame it then.
    const bool first = v->layers[0].model.size() == 0;
    v->layers[0].model = *m;
    v->layers[0].dirty = true;
    v->need_render = true;
    ++updates_;
    if (first && !v->exact) {
      const Bounds b = scene_bounds(v->layers);
      const auto f = v->control.forward();
      const float d = 1.3f * b.radius / std::sin(0.5f * v->control.fov());
      std::array<float, 3> eye;
      for (int k = 0; k < 3; ++k) eye[k] = b.centre[k] - f[k] * d;
      v->control.look_at(eye, b.centre);
      v->control.take_changed();
    }
  }
  v->status = status;
  glfwPollEvents();
  v->control.update(0);
  v->draw(false);
  if (glfwWindowShouldClose(v->win)) {
    // Closing the window does not stop the caller (training goes on).
    delete v;
    viewer_ = nullptr;
  }
}

}  // namespace px::view
