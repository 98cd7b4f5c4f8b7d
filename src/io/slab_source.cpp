// Slab reading: raw payloads by pread at their offset, deflate streams inflated sequentially with
// ISA-L, in-memory volumes by copy. Where the payload lies and what the header claims come from
// the readers' own code (itk_reader.cpp's probeVolume, header_checks.cpp's payloadLocation), so a
// slab source sees the same volume readVolume does.
#include "io/slab_source.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <vector>

#include <fcntl.h>
#include <isa-l/igzip_lib.h>
#include <unistd.h>

#include "core/error.hpp"
#include "core/interrupt.hpp"
#include "io/compress.hpp"
#include "io/header_checks.hpp"
#include "io/itk_reader.hpp"
#include "io/read_checks.hpp"

namespace lhvis {
namespace fs = std::filesystem;
namespace {

// Work between cancellation checks.
constexpr std::size_t kChunkBytes = std::size_t{16} << 20;

void checkCancel(const TaskContext& ctx) {
  if ((ctx.cancel && ctx.cancel->isCancelled()) || processInterrupted()) throw CancelledError();
}

void checkRange(const Geometry& g, int64_t z0, int64_t z1) {
  if (z0 < 0 || z1 < z0 || z1 > g.dims.z)
    throw std::out_of_range(fmt::format("slab [{}, {}) outside the volume's {} slices", z0, z1, g.dims.z));
}

// What a reader of file says about it when it is not the header the user named.
std::string where(const fs::path& header, const fs::path& file) {
  return header == file ? std::string("the file") : "its data file " + file.string();
}

// What every streamed slab gets after its bytes are in: native byte order, finite floats.
void finishSlab(const fs::path& header, const Geometry& g, VoxelType type, ByteOrder order, int64_t z0, int64_t z1,
                void* out) {
  const int64_t count = g.dims.x * g.dims.y * (z1 - z0);
  if (order == ByteOrder::Big) detail::swapBytes(out, count, voxelSize(type));
  if (type == VoxelType::Float32)
    detail::checkFinite(header, static_cast<const float*>(out), count, g.dims, z0 * g.dims.x * g.dims.y);
}

class FileHandle {
 public:
  FileHandle(const fs::path& header, const fs::path& file) {
    fd_ = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw InputError(header, fmt::format("cannot open {}: {}", where(header, file), std::strerror(errno)));
  }
  ~FileHandle() { ::close(fd_); }
  FileHandle(const FileHandle&) = delete;
  FileHandle& operator=(const FileHandle&) = delete;
  // Reads up to n bytes at offset; returns how many there were (fewer only at the end of the file).
  std::size_t readAt(uint64_t offset, void* out, std::size_t n, const fs::path& header, const fs::path& file) const {
    std::size_t got = 0;
    while (got < n) {
      const ssize_t r = ::pread(fd_, static_cast<char*>(out) + got, n - got, static_cast<off_t>(offset + got));
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) throw InputError(header, fmt::format("cannot read {}: {}", where(header, file), std::strerror(errno)));
      if (r == 0) break;
      got += static_cast<std::size_t>(r);
    }
    return got;
  }

 private:
  int fd_ = -1;
};

class VolumeSlabSource final : public SlabSource {
 public:
  explicit VolumeSlabSource(std::shared_ptr<const Volume> v) : v_(std::move(v)) {}
  const Geometry& geometry() const override { return v_->geometry(); }
  VoxelType type() const override { return v_->type(); }
  void read(int64_t z0, int64_t z1, void* out, const TaskContext& ctx) override {
    checkRange(v_->geometry(), z0, z1);
    checkCancel(ctx);
    std::memcpy(out, v_->bytes() + static_cast<std::size_t>(z0) * sliceBytes(),
                static_cast<std::size_t>(z1 - z0) * sliceBytes());
  }
  std::string describe() const override { return "in memory"; }

 private:
  std::shared_ptr<const Volume> v_;
};

// A DICOM series: slices by their files (readDicomSeries' reads, file by file), in any order.
class DicomSlabSource final : public SlabSource {
 public:
  explicit DicomSlabSource(detail::DicomSeriesLayout layout) : L_(std::move(layout)) {}
  const Geometry& geometry() const override { return L_.geometry; }
  VoxelType type() const override { return L_.type; }
  void read(int64_t z0, int64_t z1, void* out, const TaskContext& ctx) override {
    checkRange(L_.geometry, z0, z1);
    checkCancel(ctx);
    if (z1 > z0) detail::readDicomSlices(L_, z0, z1, out, ctx);
  }
  std::string describe() const override { return fmt::format("DICOM series of {} files, read file by file", L_.files.size()); }

 private:
  detail::DicomSeriesLayout L_;
};

// A raw payload: slabs by pread, in any order at the same cost.
class RawSlabSource final : public SlabSource {
 public:
  RawSlabSource(fs::path header, fs::path file, uint64_t offset, const Geometry& g, VoxelType type, ByteOrder order)
      : header_(std::move(header)),
        file_(std::move(file)),
        handle_(header_, file_),
        offset_(offset),
        g_(g),
        type_(type),
        order_(order) {}
  const Geometry& geometry() const override { return g_; }
  VoxelType type() const override { return type_; }
  void read(int64_t z0, int64_t z1, void* out, const TaskContext& ctx) override {
    checkRange(g_, z0, z1);
    const std::size_t n = static_cast<std::size_t>(z1 - z0) * sliceBytes();
    const uint64_t start = offset_ + static_cast<uint64_t>(z0) * sliceBytes();
    for (std::size_t done = 0; done < n;) {
      checkCancel(ctx);
      const std::size_t want = std::min(kChunkBytes, n - done);
      const std::size_t got = handle_.readAt(start + done, static_cast<char*>(out) + done, want, header_, file_);
      if (got < want)
        throw InputError(header_, fmt::format("{} ends {} bytes into the payload, which needs {} (truncated file?)",
                                              where(header_, file_), start + done + got - offset_,
                                              static_cast<uint64_t>(g_.dims.count()) * voxelSize(type_)));
      done += got;
    }
    finishSlab(header_, g_, type_, order_, z0, z1, out);
  }
  std::string describe() const override {
    return fmt::format("raw payload at offset {} of {}", offset_, file_.filename().string());
  }

 private:
  fs::path header_, file_;
  FileHandle handle_;
  uint64_t offset_;
  Geometry g_;
  VoxelType type_;
  ByteOrder order_;
};

// A gzip or zlib payload, inflated sequentially with ISA-L (about three times zlib's speed), the
// wrapper's checksum checked at the stream's end; the stream's position stays between calls (a
// slab before it restarts from the payload's start). Concatenated gzip members count as one
// stream, as readVolume's inflaters count them.
class InflateSlabSource final : public SlabSource {
 public:
  InflateSlabSource(fs::path header, const detail::PayloadLocation& loc, const Geometry& g, VoxelType type,
                    ByteOrder order)
      : header_(std::move(header)),
        loc_(loc),
        handle_(header_, loc.file),
        g_(g),
        type_(type),
        order_(order),
        gzip_(loc.encoding == detail::PayloadLocation::Encoding::Gzip),
        in_(detail::kInflateChunkBytes),
        st_(std::make_unique<inflate_state>()) {
    restart();
  }

  const Geometry& geometry() const override { return g_; }
  VoxelType type() const override { return type_; }
  void read(int64_t z0, int64_t z1, void* out, const TaskContext& ctx) override {
    checkRange(g_, z0, z1);
    const uint64_t start = static_cast<uint64_t>(z0) * sliceBytes();
    if (start < produced_) restart();
    if (start > produced_) {
      std::vector<unsigned char> scratch(std::min<uint64_t>(kChunkBytes, start - produced_));
      while (produced_ < start) {
        checkCancel(ctx);
        inflateInto(scratch.data(), std::min<uint64_t>(scratch.size(), start - produced_));
      }
    }
    const std::size_t n = static_cast<std::size_t>(z1 - z0) * sliceBytes();
    for (std::size_t done = 0; done < n;) {
      checkCancel(ctx);
      const std::size_t step = std::min(kChunkBytes, n - done);
      inflateInto(static_cast<unsigned char*>(out) + done, step);
      done += step;
    }
    if (produced_ == payloadBytes()) checkStreamEnd();
    finishSlab(header_, g_, type_, order_, z0, z1, out);
  }
  std::string describe() const override {
    return fmt::format("{} stream at offset {} of {}", gzip_ ? "gzip" : "zlib", loc_.offset,
                       loc_.file.filename().string());
  }

 private:
  void resetMember() {
    isal_inflate_reset(st_.get());
    st_->crc_flag = gzip_ ? ISAL_GZIP : ISAL_ZLIB;
  }
  void restart() {
    isal_inflate_init(st_.get());
    st_->crc_flag = gzip_ ? ISAL_GZIP : ISAL_ZLIB;
    st_->next_in = nullptr;
    st_->avail_in = 0;
    inPos_ = loc_.offset;
    inLeft_ = loc_.compressedBytes.value_or(UINT64_MAX);
    produced_ = 0;
    memberEnded_ = false;
  }
  // Returns false when no compressed input is left.
  bool refill() {
    if (st_->avail_in > 0) return true;
    if (inLeft_ == 0) return false;
    const std::size_t want = static_cast<std::size_t>(std::min<uint64_t>(in_.size(), inLeft_));
    const std::size_t got = handle_.readAt(inPos_, in_.data(), want, header_, loc_.file);
    inPos_ += got;
    inLeft_ -= got;
    if (got < want) inLeft_ = 0;
    st_->next_in = in_.data();
    st_->avail_in = static_cast<uint32_t>(got);
    return got > 0;
  }
  std::string data() const {
    const std::string name = gzip_ ? "gzip" : "zlib";
    return loc_.file == header_ ? "the " + name + " data" : "the " + name + " data in " + loc_.file.string();
  }
  // One isal_inflate call. Returns false when it made no progress for want of input (the stream
  // is cut short); throws InputError when the data are corrupt (at bytes of the payload).
  bool step(uint64_t at) {
    const bool more = refill();
    const uint32_t before = st_->avail_out;
    const int rc = isal_inflate(st_.get());
    if (rc < 0)
      throw InputError(header_, fmt::format("{} are corrupt after {} bytes{}", data(), at,
                                            rc == ISAL_INCORRECT_CHECKSUM ? " (checksum mismatch)" : ""));
    if (st_->block_state == ISAL_BLOCK_FINISH) memberEnded_ = true;
    return more || memberEnded_ || st_->avail_out != before;
  }
  // Another gzip member may follow an ended one; returns false when none does.
  bool nextMember() {
    if (!refill() || st_->avail_in < 2 || st_->next_in[0] != 0x1f || st_->next_in[1] != 0x8b) return false;
    uint8_t* nextIn = st_->next_in;
    const uint32_t availIn = st_->avail_in;
    uint8_t* nextOut = st_->next_out;
    const uint32_t availOut = st_->avail_out;
    resetMember();
    st_->next_in = nextIn;
    st_->avail_in = availIn;
    st_->next_out = nextOut;
    st_->avail_out = availOut;
    memberEnded_ = false;
    return true;
  }
  // Inflates the payload's next n bytes (n < 4 GiB) into out.
  void inflateInto(unsigned char* out, std::size_t n) {
    st_->next_out = out;
    st_->avail_out = static_cast<uint32_t>(n);
    while (st_->avail_out > 0) {
      const uint64_t at = produced_ + (n - st_->avail_out);
      if (memberEnded_ && !nextMember())
        throw InputError(header_,
                         fmt::format("{} hold only {} bytes of the {} the header claims", data(), at, payloadBytes()));
      if (!step(at))
        throw InputError(header_,
                         fmt::format("{} end after {} bytes of {} (truncated file)", data(), at, payloadBytes()));
    }
    produced_ += n;
  }
  uint64_t payloadBytes() const { return static_cast<uint64_t>(g_.dims.count()) * voxelSize(type_); }
  // With the payload's last byte out, the stream's end is checked (its checksum, and for gzip its
  // size): what slabs before it gave is only verified there. Data after the payload are ignored,
  // as the readers ignore them.
  void checkStreamEnd() {
    unsigned char spill[64];
    st_->next_out = spill;
    st_->avail_out = sizeof spill;
    while (!memberEnded_ && st_->avail_out == sizeof spill)
      if (!step(produced_))
        throw InputError(header_, fmt::format("{} end before the stream's end (truncated file)", data()));
  }

  fs::path header_;
  detail::PayloadLocation loc_;
  FileHandle handle_;
  Geometry g_;
  VoxelType type_;
  ByteOrder order_;
  bool gzip_;
  std::vector<unsigned char> in_;
  std::unique_ptr<inflate_state> st_;
  uint64_t inPos_ = 0, inLeft_ = 0, produced_ = 0;
  bool memberEnded_ = false;
};

}  // namespace

std::unique_ptr<SlabSource> volumeSlabSource(std::shared_ptr<const Volume> v) {
  if (!v) throw std::invalid_argument("volumeSlabSource: no volume");
  return std::make_unique<VolumeSlabSource>(std::move(v));
}

std::unique_ptr<SlabSource> openSlabSource(const fs::path& path, const ReadOptions& options, std::string* whyNot,
                                           ReadReport* report) {
  ReadReport local;
  ReadReport& r = report ? *report : local;
  auto refuse = [&](std::string why) -> std::unique_ptr<SlabSource> {
    if (whyNot) *whyNot = std::move(why);
    return nullptr;
  };
  switch (detail::checkReadInput(path, options)) {
    case detail::InputKind::Raw: {
      r.format = "raw";
      const RawSpec& spec = *options.raw;
      const Vec3d spacing = options.spacing.value_or(Vec3d{1, 1, 1});
      detail::checkRawFile(path, spec, spacing, false);
      Geometry g;
      g.dims = spec.dims;
      g.spacing = spacing;
      return std::make_unique<RawSlabSource>(path, path, spec.headerBytes, g, spec.type, spec.order);
    }
    case detail::InputKind::DicomFolder:
      r.format = "DICOM series";
      return std::make_unique<DicomSlabSource>(detail::openDicomSeries(path, options.dicomSeries));
    case detail::InputKind::File:
      break;
  }
  detail::VolumeProbe probe = detail::probeVolume(path, r);
  if (!probe.payload) return refuse(probe.whyNot);
  if (probe.payload->encoding == detail::PayloadLocation::Encoding::Raw)
    return std::make_unique<RawSlabSource>(path, probe.payload->file, probe.payload->offset, probe.geometry, probe.type,
                                           probe.byteOrder);
  return std::make_unique<InflateSlabSource>(path, *probe.payload, probe.geometry, probe.type, probe.byteOrder);
}

}  // namespace lhvis
