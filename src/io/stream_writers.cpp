// NRRD payloads written in pieces (writeNrrd's header and compressor, fed slab by slab) and
// phantoms written slab by slab.
#include "io/stream_writers.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <utility>
#include <vector>

#include <unistd.h>

#include "core/error.hpp"
#include "io/atomic_file.hpp"
#include "io/compress.hpp"
#include "io/header_checks.hpp"

namespace lhvis {
namespace fs = std::filesystem;

struct StreamedNrrdWriter::State {
  fs::path path;
  NrrdEncoding encoding;
  std::optional<AtomicFile> file;
  uint64_t headerBytes = 0, payloadBytes = 0;
  enum class Mode { None, Append, WriteAt } mode = Mode::None;
  uint64_t appended = 0;
  std::unique_ptr<detail::DeflateStream> deflate;
  std::mutex mutex;                                   // guards ranges and mode for writeAt
  std::vector<std::pair<uint64_t, uint64_t>> ranges;  // written by writeAt: [begin, end)
  bool committed = false;

  // writeAt's and markWrittenElsewhere's checks; switches to writeAt mode.
  void beginWriteAt(const char* what, uint64_t offset, uint64_t bytes);
  void requireOpen(const char* what) const {
    if (committed) throw std::logic_error(std::string("StreamedNrrdWriter::") + what + " after commit");
  }
};

StreamedNrrdWriter::StreamedNrrdWriter(fs::path path, const NrrdArray& description, NrrdEncoding encoding)
    : s_(std::make_unique<State>()) {
  s_->path = std::move(path);
  s_->encoding = encoding;
  uint64_t count = 1;
  for (const auto& ax : description.axes) count *= static_cast<uint64_t>(ax.size);
  s_->payloadBytes = count * voxelSize(description.type);
  const std::string header = nrrdHeaderText(description, encoding);
  s_->headerBytes = header.size();
  s_->file.emplace(s_->path);
  s_->file->write(header);
  // writeAt's pwrite goes around the stdio buffer: the header must be in the file first.
  if (std::fflush(s_->file->file()) != 0)
    throw InputError(s_->path, std::string("write failed: ") + std::strerror(errno));
  if (encoding == NrrdEncoding::Gzip) {
    AtomicFile* f = &*s_->file;
    s_->deflate = std::make_unique<detail::DeflateStream>(
        detail::ZFormat::Gzip, 1, detail::nrrdGzipStrategy(description.type == VoxelType::Float32),
        [f](const void* p, std::size_t n) { f->write(p, n); });
  }
}

StreamedNrrdWriter::~StreamedNrrdWriter() = default;  // an uncommitted AtomicFile removes its temporary

uint64_t StreamedNrrdWriter::payloadBytes() const { return s_->payloadBytes; }
uint64_t StreamedNrrdWriter::headerBytes() const { return s_->headerBytes; }
const fs::path& StreamedNrrdWriter::temporaryPath() const { return s_->file->temporary(); }

void StreamedNrrdWriter::append(const void* data, std::size_t bytes) {
  s_->requireOpen("append");
  if (s_->mode == State::Mode::WriteAt) throw std::logic_error("StreamedNrrdWriter::append after writeAt");
  s_->mode = State::Mode::Append;
  if (bytes > s_->payloadBytes - s_->appended)
    throw std::logic_error(fmt::format("StreamedNrrdWriter::append: {} bytes after {} exceed the payload's {}", bytes,
                                       s_->appended, s_->payloadBytes));
  if (s_->deflate)
    s_->deflate->feed(data, bytes);
  else
    s_->file->write(data, bytes);
  s_->appended += bytes;
}

void StreamedNrrdWriter::State::beginWriteAt(const char* what, uint64_t offset, uint64_t bytes) {
  if (encoding != NrrdEncoding::Raw)
    throw std::logic_error(fmt::format("StreamedNrrdWriter::{} needs raw encoding", what));
  if (offset > payloadBytes || bytes > payloadBytes - offset)
    throw std::logic_error(fmt::format("StreamedNrrdWriter::{}: [{}, +{}) outside the payload's {} bytes", what, offset,
                                       bytes, payloadBytes));
  std::lock_guard lock(mutex);
  requireOpen(what);
  if (mode == Mode::Append) throw std::logic_error(fmt::format("StreamedNrrdWriter::{} after append", what));
  mode = Mode::WriteAt;
}

void StreamedNrrdWriter::markWrittenElsewhere(uint64_t payloadOffset, uint64_t bytes) {
  s_->beginWriteAt("markWrittenElsewhere", payloadOffset, bytes);
  std::lock_guard lock(s_->mutex);
  s_->ranges.emplace_back(payloadOffset, payloadOffset + bytes);
}

void StreamedNrrdWriter::writeAt(uint64_t payloadOffset, const void* data, std::size_t bytes) {
  s_->beginWriteAt("writeAt", payloadOffset, bytes);
  const int fd = ::fileno(s_->file->file());
  const auto* p = static_cast<const char*>(data);
  for (std::size_t done = 0; done < bytes;) {
    const ssize_t w = ::pwrite(fd, p + done, bytes - done, static_cast<off_t>(s_->headerBytes + payloadOffset + done));
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) throw InputError(s_->path, std::string("write failed: ") + std::strerror(errno));
    done += static_cast<std::size_t>(w);
  }
  std::lock_guard lock(s_->mutex);
  s_->ranges.emplace_back(payloadOffset, payloadOffset + bytes);
}

void StreamedNrrdWriter::commit() { commit(nullptr); }

void StreamedNrrdWriter::commit(const NrrdArray* header) {
  s_->requireOpen("commit");
  std::string text;
  if (header) {
    uint64_t count = 1;
    for (const auto& ax : header->axes) count *= static_cast<uint64_t>(ax.size);
    if (count * voxelSize(header->type) != s_->payloadBytes)
      throw std::logic_error("StreamedNrrdWriter::commit: the new header describes another payload size");
    if (s_->mode == State::Mode::WriteAt) throw std::logic_error("StreamedNrrdWriter::commit: a new header needs append mode");
    text = nrrdHeaderText(*header, s_->encoding);
  }
  if (s_->mode == State::Mode::WriteAt) {
    std::lock_guard lock(s_->mutex);
    std::sort(s_->ranges.begin(), s_->ranges.end());
    uint64_t covered = 0;
    for (const auto& [b, e] : s_->ranges) {
      if (b > covered) break;
      covered = std::max(covered, e);
    }
    if (covered < s_->payloadBytes)
      throw std::logic_error(fmt::format("StreamedNrrdWriter::commit: payload bytes from {} of {} were not written",
                                         covered, s_->payloadBytes));
  } else if (s_->appended != s_->payloadBytes) {
    throw std::logic_error(fmt::format("StreamedNrrdWriter::commit: {} of the payload's {} bytes were appended",
                                       s_->appended, s_->payloadBytes));
  }
  if (s_->deflate) s_->deflate->finish();
  if (header) {
    // The payload as written, behind the new header, in a new temporary file.
    if (std::fflush(s_->file->file()) != 0)
      throw InputError(s_->path, std::string("write failed: ") + std::strerror(errno));
    std::FILE* in = std::fopen(s_->file->temporary().c_str(), "rb");
    if (!in || std::fseek(in, static_cast<long>(s_->headerBytes), SEEK_SET) != 0) {
      if (in) std::fclose(in);
      throw InputError(s_->path, std::string("cannot read the payload back: ") + std::strerror(errno));
    }
    AtomicFile out(s_->path);
    out.write(text);
    std::vector<char> buffer(std::size_t{4} << 20);
    for (std::size_t n; (n = std::fread(buffer.data(), 1, buffer.size(), in)) > 0;) out.write(buffer.data(), n);
    const bool failed = std::ferror(in) != 0;
    std::fclose(in);
    if (failed) throw InputError(s_->path, "cannot read the payload back");
    out.commit();
    s_->file.reset();  // removes the first temporary
    s_->committed = true;
    return;
  }
  s_->file->commit();
  s_->committed = true;
}

void writePhantomStreamed(const PhantomOptions& o, const fs::path& nhdr, const TaskContext& ctx) {
  if (detail::lowerExtension(nhdr) != ".nhdr")
    throw InputError(nhdr, "a detached-header NRRD ends in .nhdr (its voxels go to the .raw next to it)");
  fs::path raw = nhdr;
  raw.replace_extension(".raw");
  makePhantomSlices(o, 0, 0, nullptr);  // validates o before any file is opened
  Geometry g;
  g.dims = o.dims;
  g.spacing = o.spacing;
  std::string header = nrrdHeaderText(nrrdArrayOf(g, o.type, nullptr), NrrdEncoding::Raw);
  // A detached header needs no blank line at its end; the data file goes in its place.
  if (header.ends_with("\n\n")) header.pop_back();
  header += "data file: " + raw.filename().string() + "\n";

  const std::size_t sliceBytes = static_cast<std::size_t>(g.dims.x * g.dims.y) * voxelSize(o.type);
  constexpr std::size_t kSlabBytes = std::size_t{256} << 20;
  const int64_t slabSlices = std::clamp<int64_t>(static_cast<int64_t>(kSlabBytes / sliceBytes), 1, g.dims.z);
  std::vector<unsigned char> slab(static_cast<std::size_t>(slabSlices) * sliceBytes);
  ProgressStage stage(ctx, "phantom", static_cast<uint64_t>(g.dims.z));
  AtomicFile data(raw);
  for (int64_t z0 = 0; z0 < g.dims.z; z0 += slabSlices) {
    const int64_t z1 = std::min(g.dims.z, z0 + slabSlices);
    stage.checkCancel();
    makePhantomSlices(o, z0, z1, slab.data());
    data.write(slab.data(), static_cast<std::size_t>(z1 - z0) * sliceBytes);
    stage.advance(static_cast<uint64_t>(z1 - z0));
  }
  AtomicFile head(nhdr);
  head.write(header);
  data.commit();
  head.commit();
  stage.finish();
}

}  // namespace lhvis
