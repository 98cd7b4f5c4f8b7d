#pragma once
// The viewer's 3D frames on a thread of their own, so that the interface never waits for the CPU
// ray caster. The viewer submits what the frame should show (frame inputs from the session, the
// camera, the options at the view's full size) whenever any of it changes; the worker renders the
// newest request and drops older ones. Progressive refinement: a request first gets a frame at
// reduced resolution when a full one would take longer than the target (so that a camera drag
// keeps up), then the full frame when no newer request has come in by then (the camera rests).
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <optional>
#include <thread>

#include "core/parallel.hpp"
#include "session/frame_cache.hpp"

namespace lhvis::app {

struct RenderRequest {
  FrameInputs inputs;
  OrbitCamera camera;
  RenderOptions options;  // at the view's full size
  uint64_t generation = 0;  // increasing: the viewer's count of changes to what is shown
};

struct RenderedFrame {
  Image8 image;
  uint64_t generation = 0;
  bool full = false;       // at the requested size (else reduced)
  double seconds = 0;      // the render alone
  std::chrono::steady_clock::time_point finished;
  std::string error;       // a render that threw (bad options or function): what it said
};

// Another renderer of the frames than the CPU ray caster (the viewer's window plugs in the OpenGL
// one, src/render/gl, so that this layer stays GL-free): made on the worker thread by its factory,
// so that a GL context it creates is current there, and used for every frame after. render takes
// what FrameCache::render takes and may throw what it throws.
class FrameBackend {
 public:
  virtual ~FrameBackend() = default;
  virtual RenderResult render(const FrameInputs& inputs, const OrbitCamera& camera, const RenderOptions& options) = 0;
  virtual std::string description() const = 0;  // e.g. "GPU: NVIDIA H100 ..."
};
// Returns the backend, or null for the CPU; an exception says why there is none (the worker then
// renders on the CPU and says so in backendDescription).
using FrameBackendFactory = std::function<std::unique_ptr<FrameBackend>()>;

class RenderWorker {
 public:
  // targetSeconds: a reduced frame is drawn first when a full one is expected to take longer.
  // threads: the most threads a frame uses (0: all). backend: see FrameBackend (empty: the CPU).
  explicit RenderWorker(double targetSeconds = 0.03, int threads = 0, FrameBackendFactory backend = {});
  ~RenderWorker();
  RenderWorker(const RenderWorker&) = delete;
  RenderWorker& operator=(const RenderWorker&) = delete;

  void submit(RenderRequest request);
  // The newest finished frame since the last call, if any.
  std::optional<RenderedFrame> poll();
  // True while a request is waiting or being rendered (including its full-resolution pass).
  bool busy() const;
  // The time a full frame took per pixel, last measured (seconds), 0 before the first.
  double secondsPerPixel() const;
  // What renders the frames: "CPU", the backend's description, or "CPU (" + why the backend
  // could not be made + ")"; "" until the worker thread has started.
  std::string backendDescription() const;

 private:
  void run();
  RenderResult renderAt(const RenderRequest& r, double scale);

  const double target_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::optional<RenderRequest> pending_;
  std::optional<RenderedFrame> done_;
  bool working_ = false;
  bool fullPass_ = false;  // the frame being drawn is at full resolution
  CancelToken cancel_;  // set when a newer request comes in while one is drawn
  bool stop_ = false;
  double secondsPerPixel_ = 0;
  FrameCache cache_;  // worker thread only
  TaskArena arena_;   // the frames' parallel loops, apart from the frame loop's
  FrameBackendFactory backendFactory_;
  std::unique_ptr<FrameBackend> backend_;  // worker thread only (made and destroyed there)
  std::string backendDescription_;         // under mutex_
  std::thread thread_;
};

}  // namespace lhvis::app
