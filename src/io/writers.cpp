// NRRD and MetaImage writers. Hand-written (a few header lines each) so that lhvis controls the
// fields Slicer and ITK need (axis mins/maxs, kinds, segment metadata); read back through ITK in the
// tests.
#include "io/writers.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "io/atomic_file.hpp"
#include "io/compress.hpp"

namespace lhvis {
namespace fs = std::filesystem;
namespace {

std::string num(double v) { return fmt::format("{:.17g}", v); }
std::string vec(const Vec3d& v) { return fmt::format("({},{},{})", num(v.x), num(v.y), num(v.z)); }

std::string nrrdTypeName(VoxelType t) {
  switch (t) {
    case VoxelType::UInt8: return "uint8";
    case VoxelType::Int8: return "int8";
    case VoxelType::UInt16: return "uint16";
    case VoxelType::Int16: return "int16";
    case VoxelType::UInt32: return "uint32";
    case VoxelType::Int32: return "int32";
    case VoxelType::Float32: return "float";
  }
  return "uint8";
}

std::string metaTypeName(VoxelType t) {
  switch (t) {
    case VoxelType::UInt8: return "MET_UCHAR";
    case VoxelType::Int8: return "MET_CHAR";
    case VoxelType::UInt16: return "MET_USHORT";
    case VoxelType::Int16: return "MET_SHORT";
    case VoxelType::UInt32: return "MET_UINT";
    case VoxelType::Int32: return "MET_INT";
    case VoxelType::Float32: return "MET_FLOAT";
  }
  return "MET_UCHAR";
}

std::string lowerExt(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

}  // namespace

NrrdArray nrrdArrayOf(const Geometry& g, VoxelType type, const void* data) {
  NrrdArray a;
  a.type = type;
  a.data = data;
  for (int i = 0; i < 3; ++i) {
    NrrdAxis ax;
    ax.size = g.dims[i];
    ax.kind = "domain";
    ax.spaceDirection = g.direction.column(i) * g.spacing[i];
    a.axes.push_back(ax);
  }
  a.spaceOrigin = g.origin;
  return a;
}

NrrdArray nrrdArrayOf(const Volume& v) { return nrrdArrayOf(v.geometry(), v.type(), v.bytes()); }

std::string_view toString(NrrdEncoding e) { return e == NrrdEncoding::Raw ? "raw" : "gzip"; }

std::optional<NrrdEncoding> parseNrrdEncoding(std::string_view s) {
  if (s == "raw") return NrrdEncoding::Raw;
  if (s == "gzip") return NrrdEncoding::Gzip;
  return std::nullopt;
}

namespace {

detail::StridedBytes payloadOf(const NrrdArray& a) {
  std::size_t count = 1;
  for (const auto& ax : a.axes) count *= static_cast<std::size_t>(ax.size);
  const std::size_t element = voxelSize(a.type);
  return {static_cast<const unsigned char*>(a.data), element, a.stride ? a.stride : element, count};
}

}  // namespace

uint64_t nrrdWriteSteps(const NrrdArray& a) { return detail::payloadBlocks(payloadOf(a).bytes()); }

void writeNrrd(const fs::path& path, const NrrdArray& a, bool gzip) {
  writeNrrd(path, a, NrrdWriteOptions{gzip ? NrrdEncoding::Gzip : NrrdEncoding::Raw, nullptr});
}

std::string nrrdHeaderText(const NrrdArray& a, NrrdEncoding encoding) {
  const bool gzip = encoding == NrrdEncoding::Gzip;
  const bool hasSpace =
      std::any_of(a.axes.begin(), a.axes.end(), [](const NrrdAxis& x) { return x.spaceDirection.has_value(); });
  const bool hasMinMax = std::any_of(a.axes.begin(), a.axes.end(), [](const NrrdAxis& x) { return x.min.has_value(); });
  const bool hasCentering = std::any_of(a.axes.begin(), a.axes.end(), [](const NrrdAxis& x) { return !x.centering.empty(); });
  const bool hasLabels = std::any_of(a.axes.begin(), a.axes.end(), [](const NrrdAxis& x) { return !x.label.empty(); });

  std::string h = "NRRD0004\n# written by lhvis\n";
  if (!a.content.empty()) h += "content: " + a.content + "\n";
  h += "type: " + nrrdTypeName(a.type) + "\n";
  h += fmt::format("dimension: {}\n", a.axes.size());
  if (hasSpace) h += "space: left-posterior-superior\n";
  h += "sizes:";
  for (const auto& ax : a.axes) h += fmt::format(" {}", ax.size);
  h += "\n";
  if (hasSpace) {
    h += "space directions:";
    for (const auto& ax : a.axes) h += fmt::format(" {}", (ax.spaceDirection ? vec(*ax.spaceDirection) : std::string("none")));
    h += "\n";
  }
  h += "kinds:";
  for (const auto& ax : a.axes) h += fmt::format(" {}", ax.kind);
  h += "\n";
  if (hasCentering) {
    h += "centers:";
    for (const auto& ax : a.axes) h += fmt::format(" {}", (ax.centering.empty() ? std::string("???") : ax.centering));
    h += "\n";
  }
  if (hasMinMax && !hasSpace) {
    // ITK takes an axis' spacing only from "spacings" (it uses axis mins for the origin alone), so a
    // histogram written with mins/maxs only would read back with spacing 1. NRRD allows both when
    // they agree: the bin width, over size cells (cell centering, teem's default) or size-1 nodes.
    h += "spacings:";
    for (const auto& ax : a.axes) {
      const int64_t steps = ax.centering == "node" ? ax.size - 1 : ax.size;
      h += " " + (ax.min && ax.max && steps > 0 ? num((*ax.max - *ax.min) / static_cast<double>(steps)) : std::string("nan"));
    }
    h += "\n";
  }
  if (hasMinMax) {
    h += "axis mins:";
    for (const auto& ax : a.axes) h += fmt::format(" {}", (ax.min ? num(*ax.min) : std::string("nan")));
    h += "\naxis maxs:";
    for (const auto& ax : a.axes) h += fmt::format(" {}", (ax.max ? num(*ax.max) : std::string("nan")));
    h += "\n";
  }
  if (hasLabels) {
    h += "labels:";
    for (const auto& ax : a.axes) h += " \"" + ax.label + "\"";
    h += "\n";
  }
  if (voxelSize(a.type) > 1) h += "endian: little\n";
  h += std::string("encoding: ") + (gzip ? "gzip" : "raw") + "\n";
  if (hasSpace && a.spaceOrigin) h += "space origin: " + vec(*a.spaceOrigin) + "\n";
  for (const auto& [k, val] : a.keyValues) h += k + ":=" + val + "\n";
  h += "\n";
  return h;
}

void writeNrrd(const fs::path& path, const NrrdArray& a, const NrrdWriteOptions& options) {
  const detail::StridedBytes payload = payloadOf(a);
  const bool gzip = options.encoding == NrrdEncoding::Gzip;
  const std::string h = nrrdHeaderText(a, options.encoding);
  AtomicFile f(path);
  f.write(h);
  const detail::ByteSink sink = [&f](const void* p, std::size_t n) { f.write(p, n); };
  const detail::BlocksDone done = [&options](uint64_t blocks) {
    if (options.progress) options.progress->advance(blocks);
  };
  if (gzip) {
    detail::writeDeflated(payload, detail::ZFormat::Gzip, 1, detail::nrrdGzipStrategy(a.type == VoxelType::Float32),
                          sink, done);
  } else {
    detail::writeStored(payload, sink, done);
  }
  f.commit();
}

void writeMetaImage(const fs::path& path, const Volume& v, bool compress) {
  const std::string ext = lowerExt(path);
  if (ext != ".mha" && ext != ".mhd") throw InputError(path, "MetaImage files end in .mha or .mhd");
  const Geometry& g = v.geometry();
  std::vector<unsigned char> z;
  if (compress) z = detail::deflateBuffer(v.bytes(), v.byteSize(), detail::ZFormat::Zlib);
  const bool attached = ext == ".mha";
  fs::path dataPath = path;
  dataPath.replace_extension(compress ? ".zraw" : ".raw");

  std::string h = "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n";
  h += std::string("CompressedData = ") + (compress ? "True" : "False") + "\n";
  if (compress) h += fmt::format("CompressedDataSize = {}\n", z.size());
  // MetaImage's TransformMatrix lists the direction matrix column by column (ITK writes it so).
  h += "TransformMatrix =";
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) h += fmt::format(" {}", num(g.direction.m[r][c]));
  h += "\nOffset = " + num(g.origin.x) + " " + num(g.origin.y) + " " + num(g.origin.z) + "\n";
  h += "CenterOfRotation = 0 0 0\n";
  h += "ElementSpacing = " + num(g.spacing.x) + " " + num(g.spacing.y) + " " + num(g.spacing.z) + "\n";
  h += fmt::format("DimSize = {} {} {}\n", g.dims.x, g.dims.y, g.dims.z);
  h += "ElementType = " + metaTypeName(v.type()) + "\n";
  h += fmt::format("ElementDataFile = {}\n", attached ? std::string("LOCAL") : dataPath.filename().string());

  const void* payload = compress ? static_cast<const void*>(z.data()) : static_cast<const void*>(v.bytes());
  const std::size_t payloadBytes = compress ? z.size() : v.byteSize();
  if (attached) {
    AtomicFile f(path);
    f.write(h);
    f.write(payload, payloadBytes);
    f.commit();
  } else {
    AtomicFile d(dataPath);
    d.write(payload, payloadBytes);
    AtomicFile f(path);
    f.write(h);
    d.commit();
    f.commit();
  }
}

void writeVolume(const fs::path& path, const Volume& v) {
  const std::string ext = lowerExt(path);
  if (ext == ".nrrd") return writeNrrd(path, nrrdArrayOf(v), true);
  if (ext == ".mha" || ext == ".mhd") return writeMetaImage(path, v, true);
  throw InputError(path, "cannot write this format: use .nrrd, .mha or .mhd");
}

}  // namespace lhvis
