#include "io/volume_io.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>

#include <sys/resource.h>
#include <unistd.h>

#include <fmt/format.h>

#include "core/parallel.hpp"
#include "io/compress.hpp"
#include "io/header_checks.hpp"
#include "io/itk_reader.hpp"
#include "io/read_checks.hpp"

namespace lhvis {
namespace fs = std::filesystem;

uint64_t maxVolumeBytes() {
  if (const char* env = std::getenv("LHVIS_MAX_VOLUME_BYTES")) {
    uint64_t v = 0;
    const auto* end = env + std::strlen(env);
    if (std::from_chars(env, end, v).ec == std::errc() && v > 0) return v;
  }
  // Half the machine's memory (the volume and what is derived from it must fit beside each
  // other), and no more than the process may map (ulimit -v).
  uint64_t limit = uint64_t{4} << 30;
  const long pages = ::sysconf(_SC_PHYS_PAGES), pageSize = ::sysconf(_SC_PAGESIZE);
  if (pages > 0 && pageSize > 0) limit = static_cast<uint64_t>(pages) * static_cast<uint64_t>(pageSize) / 2;
  struct rlimit as {};
  if (::getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY) limit = std::min<uint64_t>(limit, as.rlim_cur);
  return limit;
}

namespace {

std::vector<std::string_view> split(std::string_view s, char sep) {
  std::vector<std::string_view> parts;
  std::size_t start = 0;
  while (true) {
    const std::size_t p = s.find(sep, start);
    parts.push_back(s.substr(start, p == std::string_view::npos ? std::string_view::npos : p - start));
    if (p == std::string_view::npos) break;
    start = p + 1;
  }
  return parts;
}

template <class T>
bool parseNumber(std::string_view s, T& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

Volume readRaw(const fs::path& path, const RawSpec& spec, const Vec3d& spacing) {
  detail::checkRawFile(path, spec, spacing, true);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, std::string("cannot open: ") + std::strerror(errno));
  Geometry g;
  g.dims = spec.dims;
  g.spacing = spacing;
  Volume v(g, spec.type);
  in.seekg(static_cast<std::streamoff>(spec.headerBytes));
  in.read(reinterpret_cast<char*>(v.mutableBytes()), static_cast<std::streamsize>(v.byteSize()));
  if (static_cast<std::size_t>(in.gcount()) != v.byteSize())
    throw InputError(path, "read failed (file changed while reading?)");
  if (spec.order == ByteOrder::Big) {
    detail::swapBytes(v.mutableBytes(), v.voxelCount(), voxelSize(spec.type));
  }
  detail::checkFinite(path, v);
  return v;
}

}  // namespace

namespace detail {

void checkRawFile(const fs::path& path, const RawSpec& spec, const Vec3d& spacing, bool boundByMemory) {
  detail::checkDims(path, spec.dims, spec.type, boundByMemory);
  detail::checkSpacing(path, spacing);
  std::error_code ec;
  const uint64_t fileSize = fs::file_size(path, ec);
  if (ec) throw InputError(path, "cannot read: " + ec.message());
  const uint64_t payload = static_cast<uint64_t>(spec.dims.count()) * voxelSize(spec.type);
  // A skip near 2^64 would wrap the sum around; no file is that large anyway.
  const uint64_t need = spec.headerBytes > fileSize ? std::numeric_limits<uint64_t>::max() : payload + spec.headerBytes;
  if (fileSize != need) {
    throw InputError(path, fmt::format("{} bytes, but {} {}{} needs {}", fileSize, detail::dimsText(spec.dims),
                                       toString(spec.type),
                                       spec.headerBytes ? fmt::format(" after a {}-byte header", spec.headerBytes) : "",
                                       spec.headerBytes > std::numeric_limits<uint64_t>::max() - payload
                                           ? fmt::format("{} + {}", payload, spec.headerBytes)
                                           : fmt::format("{}", payload + spec.headerBytes)));
  }
}

InputKind checkReadInput(const fs::path& path, const ReadOptions& options) {
  std::error_code ec;
  const auto status = fs::status(path, ec);
  if (ec || !fs::exists(status)) throw InputError(path, "no such file or folder");
  if (options.raw) {
    if (fs::is_directory(status)) throw InputError(path, "is a folder, but --raw needs a file");
    requireRegularFile(path, path);
    return InputKind::Raw;
  }
  if (options.spacing) throw InputError("--spacing", "only applies to headerless raw files (--raw)");
  if (fs::is_directory(status)) return InputKind::DicomFolder;
  requireRegularFile(path, path);
  if (::access(path.c_str(), R_OK) != 0) throw InputError(path, std::string("cannot read: ") + std::strerror(errno));
  return InputKind::File;
}

void swapBytes(void* data, int64_t count, std::size_t voxelBytes) {
  if (voxelBytes == 2) {
    auto* p = static_cast<uint16_t*>(data);
    parallelFor(0, count, 1 << 20, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) p[i] = __builtin_bswap16(p[i]);
    });
  } else if (voxelBytes == 4) {
    auto* p = static_cast<uint32_t*>(data);
    parallelFor(0, count, 1 << 20, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) p[i] = __builtin_bswap32(p[i]);
    });
  }
}

}  // namespace detail

RawSpec parseRawSpec(std::string_view text) {
  const std::string subject = "--raw " + std::string(text);
  const auto parts = split(text, ':');
  if (parts.size() < 2 || parts.size() > 4)
    throw InputError(subject, "expected DIMS:TYPE[:little|big][:skip=BYTES], e.g. 256x256x113:uint16:big");
  RawSpec spec;
  const auto d = split(parts[0], 'x');
  int64_t dims[3] = {0, 0, 0};
  if (d.size() != 3 || !parseNumber(d[0], dims[0]) || !parseNumber(d[1], dims[1]) || !parseNumber(d[2], dims[2]))
    throw InputError(subject, "dimensions must be XxYxZ with whole numbers, e.g. 256x256x113");
  spec.dims = {dims[0], dims[1], dims[2]};
  const auto t = parseVoxelType(parts[1]);
  if (!t)
    throw InputError(subject, fmt::format("unsupported voxel type '{}' (supported: uint8 int8 uint16 int16 uint32 int32 float32)",
                                          parts[1]));
  spec.type = *t;
  for (std::size_t i = 2; i < parts.size(); ++i) {
    const auto p = parts[i];
    if (p == "little" || p == "le") spec.order = ByteOrder::Little;
    else if (p == "big" || p == "be") spec.order = ByteOrder::Big;
    else if (p.starts_with("skip=") && parseNumber(p.substr(5), spec.headerBytes)) {
    } else if (parseNumber(p, spec.headerBytes)) {
    } else
      throw InputError(subject, fmt::format("'{}' is neither a byte order (little, big) nor skip=BYTES", p));
  }
  return spec;
}

Volume readVolume(const fs::path& path, const ReadOptions& options, ReadReport* report, const TaskContext& ctx) {
  ReadReport local;
  ReadReport& r = report ? *report : local;
  switch (detail::checkReadInput(path, options)) {
    case detail::InputKind::Raw:
      r.format = "raw";
      return readRaw(path, *options.raw, options.spacing.value_or(Vec3d{1, 1, 1}));
    case detail::InputKind::DicomFolder:
      r.format = "DICOM series";
      return detail::readDicomSeries(path, options.dicomSeries, ctx);
    case detail::InputKind::File:
      break;
  }
  return detail::readWithItk(path, r, ctx);
}

std::optional<std::vector<uint32_t>> readHistogramCounts(const fs::path& path, int side) {
  std::ifstream in(path, std::ios::binary);
  if (!in || side < 1) return std::nullopt;
  std::string line;
  std::map<std::string, std::string> field;
  uint64_t offset = 0;
  if (!std::getline(in, line) || !line.starts_with("NRRD")) return std::nullopt;
  offset += line.size() + 1;
  while (std::getline(in, line) && !line.empty() && offset < (1u << 16)) {
    offset += line.size() + 1;
    if (line[0] == '#') continue;
    const auto colon = line.find(": ");
    if (colon != std::string::npos) field[line.substr(0, colon)] = line.substr(colon + 2);
  }
  if (!in) return std::nullopt;
  offset += 1;
  const std::string sizes = fmt::format("{} {}", side, side);
  if (field["type"] != "uint32" || field["dimension"] != "2" || field["sizes"] != sizes ||
      (field.count("endian") && field["endian"] != "little"))
    return std::nullopt;
  std::vector<uint32_t> counts(static_cast<std::size_t>(side) * static_cast<std::size_t>(side));
  const std::size_t bytes = counts.size() * sizeof(uint32_t);
  if (field["encoding"] == "gzip") {
    if (!detail::inflateGzipInto(path, offset, counts.data(), bytes)) return std::nullopt;
  } else if (field["encoding"] == "raw") {
    in.seekg(static_cast<std::streamoff>(offset));
    if (!in.read(reinterpret_cast<char*>(counts.data()), static_cast<std::streamsize>(bytes))) return std::nullopt;
  } else {
    return std::nullopt;
  }
  return counts;
}

VectorVolume readVectorVolume(const fs::path& path, int components) {
  return detail::readVectorWithItk(path, components);
}

}  // namespace lhvis
