#include "app/render_worker.hpp"

#include <algorithm>
#include <cmath>
#include <exception>

#include "core/error.hpp"

namespace lhvis::app {

RenderWorker::RenderWorker(double targetSeconds, int threads, FrameBackendFactory backend)
    : target_(targetSeconds), arena_(threads), backendFactory_(std::move(backend)), thread_([this] { run(); }) {}

RenderWorker::~RenderWorker() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

void RenderWorker::submit(RenderRequest request) {
  {
    std::lock_guard lock(mutex_);
    pending_ = std::move(request);
    // A full-resolution frame being drawn is out of date: it stops at its next tile. A reduced
    // one always finishes, so that a drag that issues a request every frame still shows frames.
    if (working_ && fullPass_) cancel_.cancel();
  }
  wake_.notify_all();
}

std::optional<RenderedFrame> RenderWorker::poll() {
  std::lock_guard lock(mutex_);
  std::optional<RenderedFrame> r = std::move(done_);
  done_.reset();
  return r;
}

bool RenderWorker::busy() const {
  std::lock_guard lock(mutex_);
  return working_ || pending_.has_value();
}

std::string RenderWorker::backendDescription() const {
  std::lock_guard lock(mutex_);
  return backendDescription_;
}

double RenderWorker::secondsPerPixel() const {
  std::lock_guard lock(mutex_);
  return secondsPerPixel_;
}

RenderResult RenderWorker::renderAt(const RenderRequest& r, double scale) {
  RenderOptions o = r.options;
  o.width = std::max(1, static_cast<int>(std::lround(o.width * scale)));
  o.height = std::max(1, static_cast<int>(std::lround(o.height * scale)));
  RenderResult result;
  arena_.execute([&] { result = backend_ ? backend_->render(r.inputs, r.camera, o) : cache_.render(r.inputs, r.camera, o); });
  return result;
}

void RenderWorker::run() {
  std::string description = "CPU";
  if (backendFactory_) {
    try {
      backend_ = backendFactory_();
      if (backend_) description = backend_->description();
    } catch (const std::exception& e) {
      description = std::string("CPU (") + e.what() + ")";
    }
  }
  {
    std::lock_guard lock(mutex_);
    backendDescription_ = description;
  }
  struct DropBackend {  // on this thread, where its context is current
    std::unique_ptr<FrameBackend>& b;
    ~DropBackend() { b.reset(); }
  } dropBackend{backend_};
  for (;;) {
    RenderRequest request;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || pending_.has_value(); });
      if (stop_) return;
      request = std::move(*pending_);
      pending_.reset();
      working_ = true;
      cancel_.cancelled.store(false);
    }
    request.options.cancel = &cancel_;
    auto publish = [&](RenderedFrame f) {
      std::lock_guard lock(mutex_);
      done_ = std::move(f);
    };
    auto newer = [&] {
      std::lock_guard lock(mutex_);
      return pending_.has_value() || stop_;
    };
    try {
      const double pixels = double(request.options.width) * request.options.height;
      double perPixel;
      {
        std::lock_guard lock(mutex_);
        perPixel = secondsPerPixel_;
      }
      // A reduced frame first when the full one would miss the target: the area scales the time.
      const double expected = perPixel * pixels;
      if (expected > target_) {
        const double scale = std::clamp(std::sqrt(target_ / expected), 0.2, 0.9);
        const auto t0 = std::chrono::steady_clock::now();
        RenderResult r = renderAt(request, scale);
        const auto t1 = std::chrono::steady_clock::now();
        publish({std::move(r.image), request.generation, false, std::chrono::duration<double>(t1 - t0).count(), t1, {}});
      }
      if (!newer()) {
        {
          // Cancellable once its cost is known (the first frame measures it and always finishes).
          std::lock_guard lock(mutex_);
          fullPass_ = perPixel > 0;
        }
        const auto t0 = std::chrono::steady_clock::now();
        RenderResult r = renderAt(request, 1.0);
        const auto t1 = std::chrono::steady_clock::now();
        const double seconds = std::chrono::duration<double>(t1 - t0).count();
        {
          std::lock_guard lock(mutex_);
          secondsPerPixel_ = seconds / pixels;
        }
        publish({std::move(r.image), request.generation, true, seconds, t1, {}});
      }
    } catch (const CancelledError&) {
      // A newer request replaced it; that one is drawn next.
    } catch (const std::exception& e) {
      RenderedFrame f;
      f.generation = request.generation;
      f.full = true;
      f.error = e.what();
      f.finished = std::chrono::steady_clock::now();
      publish(std::move(f));
    }
    std::lock_guard lock(mutex_);
    working_ = false;
    fullPass_ = false;
  }
}

}  // namespace lhvis::app
