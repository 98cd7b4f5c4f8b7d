// Checks of a volume file's header against the file itself, before ITK reads anything: what ITK
// would reject with an unreadable message, accept although lhvis cannot use it, or accept although
// the data are short (ITK's MetaImage and NIfTI readers read short data silently). No ITK here:
// the ITK adapter (itk_reader.cpp) calls these with what ITK's ImageIO made of the header.
#include "io/header_checks.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <type_traits>
#include <vector>

#include <fmt/format.h>

#include "core/error.hpp"
#include "io/compress.hpp"
#include "io/read_checks.hpp"

namespace lhvis::detail {
namespace fs = std::filesystem;
namespace {

std::string readHeaderText(const fs::path& p, std::size_t maxBytes = 1 << 16) {
  std::ifstream in(p, std::ios::binary);
  std::string s(maxBytes, '\0');
  in.read(s.data(), static_cast<std::streamsize>(maxBytes));
  s.resize(static_cast<std::size_t>(in.gcount()));
  return s;
}

std::string trim(std::string v) {
  v.erase(0, std::min(v.size(), v.find_first_not_of(" \t")));
  while (!v.empty() && (v.back() == '\r' || v.back() == ' ' || v.back() == '\t')) v.pop_back();
  return v;
}

// Value of "key: value" (NRRD) or "Key = value" (MetaImage) in a header, or empty. A NRRD header
// ends at a blank line, a MetaImage header after its ElementDataFile line; what follows is data.
std::string headerField(const std::string& header, const std::string& key, char sep) {
  std::istringstream in(header);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line == "\r") break;
    const auto pos = line.find(sep);
    if (pos == std::string::npos) continue;
    const std::string k = trim(line.substr(0, pos));
    if (k == key) {
      std::string v = line.substr(pos + 1);
      if (sep == ':' && !v.empty() && v[0] == '=') continue;  // key/value pair "k:=v"
      return trim(v);
    }
    if (sep == '=' && k == "ElementDataFile") break;
  }
  return {};
}

std::vector<std::string> words(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> w;
  for (std::string t; in >> t;) w.push_back(t);
  return w;
}

template <class T>
bool parseWhole(const std::string& s, T& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

uint64_t fileSizeOr0(const fs::path& p) {
  std::error_code ec;
  const auto s = fs::file_size(p, ec);
  return ec ? 0 : s;
}

// The uncompressed size (mod 2^32) that a gzip stream ending at the end of the file declares.
std::optional<uint32_t> gzipTrailerSize(const fs::path& p) {
  std::ifstream in(p, std::ios::binary | std::ios::ate);
  const auto size = static_cast<int64_t>(in.tellg());
  if (size < 18) return std::nullopt;
  unsigned char t[4];
  in.seekg(size - 4);
  in.read(reinterpret_cast<char*>(t), 4);
  return static_cast<uint32_t>(t[0] | (t[1] << 8) | (t[2] << 16) | (uint32_t(t[3]) << 24));
}

}  // namespace

std::string lowerExtension(const fs::path& p) {
  std::string name = p.filename().string();
  std::transform(name.begin(), name.end(), name.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (name.ends_with(".nii.gz")) return ".nii.gz";
  const auto dot = name.rfind('.');
  return dot == std::string::npos ? "" : name.substr(dot);
}

void checkNrrdHeader(const fs::path& path) {
  const std::string header = readHeaderText(path);
  const auto sizes = words(headerField(header, "sizes", ':'));
  std::string dimsList;
  bool sizesPositive = true;
  for (const auto& w : sizes) {
    int64_t n = 0;
    if (parseWhole(w, n) && n < 1) sizesPositive = false;
    dimsList += (dimsList.empty() ? "" : "x") + w;
  }
  if (!sizesPositive) throw InputError(path, fmt::format("dimensions {} must all be at least 1", dimsList));
  std::string spacings = headerField(header, "spacings", ':');
  for (const auto& w : words(spacings)) {
    // "nan" marks an axis without spacing (allowed); anything else must be a positive finite number.
    if (w == "nan" || w == "NaN" || w == "NAN") continue;
    double v = 0;
    if (!parseWhole(w, v) || !std::isfinite(v) || v <= 0)
      throw InputError(path, fmt::format("spacing {} must be positive", spacings));
  }
  std::string dataFile = headerField(header, "data file", ':');
  if (dataFile.empty()) dataFile = headerField(header, "datafile", ':');
  if (!dataFile.empty() && !dataFile.starts_with("LIST") && words(dataFile).size() == 1) {
    const fs::path data = path.parent_path() / dataFile;
    if (!fs::exists(data)) throw InputError(path, "its data file " + data.string() + " does not exist");
  }
}

namespace {

// Where a file's voxel payload lies, and how much there is of it.
struct Payload {
  fs::path file;           // the file that holds the data
  bool attached = true;    // file is the header file itself
  uint64_t offset = 0;     // where the data starts in it
  uint64_t available = 0;  // bytes from offset to the end of the file
  std::string where() const { return attached ? std::string("the file") : "its data file " + file.string(); }
};

Payload payloadAt(const fs::path& file, bool attached, uint64_t offset) {
  const uint64_t size = fileSizeOr0(file);
  return {file, attached, offset, size - std::min(size, offset)};
}

// Deflate output is at most about 1032 times its input; a claim beyond that needs no inflating.
constexpr uint64_t kMaxDeflateRatio = 1032;

// Throws unless the compressed stream at p inflates to at least claimed bytes (plus skip bytes of
// its own header, for NIfTI). zlibName is "gzip" or "zlib" for the message.
void checkCompressed(const fs::path& path, const Payload& p, uint64_t claimed, uint64_t skip, const std::string& claim,
                     const std::string& zlibName) {
  const uint64_t need = claimed + skip;
  const std::string data = p.attached ? "the " + zlibName + " data" : "the " + zlibName + " data in " + p.file.string();
  // A gzip trailer that declares the expected size settles it without inflating (a cut stream
  // ends in arbitrary bytes, which match only by a 1 in 2^32 chance); anything else is inflated.
  if (zlibName == "gzip") {
    if (auto isize = gzipTrailerSize(p.file); isize && *isize == static_cast<uint32_t>(need)) return;
  }
  if (static_cast<long double>(p.available) * kMaxDeflateRatio < static_cast<long double>(need))
    throw InputError(path, fmt::format("{}, but {} ({} bytes) cannot hold that much (deflate compresses at most {}:1)",
                                       claim, data, p.available, kMaxDeflateRatio));
  const InflateResult r = inflateFile(p.file, p.offset, need);
  if (r.end == InflateResult::End::Limit) return;
  const uint64_t got = r.bytes - std::min(r.bytes, skip);
  switch (r.end) {
    case InflateResult::End::Truncated:
      throw InputError(path, fmt::format("{}, but {} ends after {} bytes (truncated file)", claim, data, got));
    case InflateResult::End::Corrupt:
      throw InputError(path, fmt::format("{}, but {} is corrupt after {} bytes", claim, data, got));
    default:
      throw InputError(path, fmt::format("{}, but {} holds only {} bytes", claim, data, got));
  }
}

void checkUncompressed(const fs::path& path, const Payload& p, uint64_t claimed, const std::string& claim) {
  if (p.available < claimed)
    throw InputError(path, fmt::format("{}, but {} holds only {} bytes{}", claim, p.where(), p.available,
                                       p.attached ? " after the header" : ""));
}

// The data files of a header that spreads its voxels over several (NRRD "data file: LIST" or a
// printf pattern "name%03d.raw min max step"; MetaImage "ElementDataFile = LIST" or the same
// pattern): the names after the LIST line (to the end of the header text), or the pattern's
// expansion. Empty when the field names one file. Throws InputError for a pattern of absurd length.
std::vector<fs::path> listedDataFiles(const fs::path& path, const std::string& header, const std::string& key,
                                      const std::string& value) {
  std::vector<fs::path> files;
  const fs::path dir = path.parent_path();
  const auto w = words(value);
  if (w.empty()) return files;
  if (w[0] == "LIST") {
    const auto at = header.find(key);
    auto line = at == std::string::npos ? at : header.find('\n', at);
    while (line != std::string::npos && line + 1 < header.size()) {
      const auto next = header.find('\n', line + 1);
      const std::string name =
          trim(header.substr(line + 1, next == std::string::npos ? std::string::npos : next - line - 1));
      if (name.empty()) break;  // the NRRD header's blank line: the data follow
      for (const auto& n : words(name)) files.push_back(dir / n);
      line = next;
    }
    return files;
  }
  if (w.size() >= 4 && w[0].find('%') != std::string::npos) {
    // The pattern goes to snprintf: exactly one integer conversion (%d, %03d, %i, %u), nothing else.
    const std::string& pat = w[0];
    const auto pc = pat.find('%');
    auto conv = pc + 1;
    while (conv < pat.size() && std::isdigit(static_cast<unsigned char>(pat[conv]))) ++conv;
    if (conv >= pat.size() || std::string("diu").find(pat[conv]) == std::string::npos ||
        pat.find('%', conv) != std::string::npos)
      throw InputError(path, "data file pattern " + pat + " must hold exactly one integer conversion such as %03d");
    int64_t lo = 0, hi = 0, step = 0;
    if (!parseWhole(w[1], lo) || !parseWhole(w[2], hi) || !parseWhole(w[3], step) || step == 0) return files;
    const int64_t n = (hi - lo) / step + 1;
    if (n <= 0 || n > 100000) throw InputError(path, fmt::format("data file pattern {} names {} files", value, n));
    for (int64_t i = 0; i < n; ++i) {
      char name[4096];
      std::snprintf(name, sizeof name, w[0].c_str(), static_cast<int>(lo + i * step));
      files.push_back(dir / name);
    }
  }
  return files;
}

// Every listed data file must exist, and together they must be able to hold the claim: their
// bytes for raw data, at most deflate's ratio times their bytes for compressed data.
void checkListedDataFiles(const fs::path& path, const std::vector<fs::path>& files, bool compressed, uint64_t claimed,
                          const std::string& claim) {
  long double total = 0;
  for (const fs::path& f : files) {
    if (!fs::is_regular_file(f)) throw InputError(path, "its data file " + f.string() + " does not exist");
    total += static_cast<long double>(fileSizeOr0(f));
  }
  if (compressed ? total * kMaxDeflateRatio < static_cast<long double>(claimed)
                 : total < static_cast<long double>(claimed))
    throw InputError(path, fmt::format("{}, but its {} data files hold only {:.0f} bytes{}", claim, files.size(),
                                       static_cast<double>(total), compressed ? " of compressed data" : ""));
}

void checkNrrdPayload(const fs::path& path, uint64_t claimed, const std::string& claim) {
  const std::string header = readHeaderText(path);
  const std::string enc = headerField(header, "encoding", ':');
  // ITK 5.2's NrrdIO has no bzip2 (it says so only after allocating the claimed size).
  if (enc == "bzip2" || enc == "bz2")
    throw InputError(
        path, "bzip2-encoded NRRD is not supported (ITK's NRRD reader lacks bzip2); re-encode it as raw or gzip");
  std::string dataFile = headerField(header, "data file", ':');
  if (dataFile.empty()) dataFile = headerField(header, "datafile", ':');
  int64_t byteSkip = 0, lineSkip = 0;
  parseWhole(headerField(header, "byte skip", ':'), byteSkip);
  parseWhole(headerField(header, "line skip", ':'), lineSkip);
  if (byteSkip < 0 || lineSkip != 0) return;  // data at the end, or after lines: ITK checks those reads
  Payload p;
  if (!dataFile.empty()) {
    if (dataFile.starts_with("LIST") || words(dataFile).size() != 1) {  // several data files
      const auto files = listedDataFiles(path, header, "data file", dataFile);
      if (!files.empty()) checkListedDataFiles(path, files, enc != "raw", claimed, claim);
      return;
    }
    p = payloadAt(path.parent_path() / dataFile, false, static_cast<uint64_t>(byteSkip));
  } else {
    auto end = header.find("\n\n");
    auto endLength = 2;
    if (const auto crlf = header.find("\r\n\r\n"); crlf < end) end = crlf, endLength = 4;
    if (end == std::string::npos) return;  // a header longer than we look at: leave it to ITK
    p = payloadAt(path, true, end + static_cast<uint64_t>(endLength) + static_cast<uint64_t>(byteSkip));
  }
  if (enc == "raw") {
    checkUncompressed(path, p, claimed, claim);
  } else if (enc == "gzip" || enc == "gz") {
    // With a byte skip teem skips inside the stream; rather than guess, leave that rare case to
    // teem's own short-read error.
    if (byteSkip == 0) checkCompressed(path, p, claimed, 0, claim, "gzip");
  } else if (enc == "ascii" || enc == "text" || enc == "txt" || enc == "hex") {
    // Hex takes two characters per byte, text at least two per value (a digit and a separator),
    // so at least claimed / 2 characters for any voxel size: claimed / 4 leaves a margin.
    if (p.available < claimed / 4)
      throw InputError(path, fmt::format("{}, but {} holds only {} bytes of text", claim, p.where(), p.available));
  }
}

void checkMetaImagePayload(const fs::path& path, uint64_t claimed, const std::string& claim) {
  const std::string header = readHeaderText(path);
  const std::string compressed = headerField(header, "CompressedData", '=');
  const std::string dataFile = headerField(header, "ElementDataFile", '=');
  int64_t headerSize = 0, compressedSize = 0;
  parseWhole(headerField(header, "HeaderSize", '='), headerSize);
  const bool hasCompressedSize = parseWhole(headerField(header, "CompressedDataSize", '='), compressedSize);
  if (headerSize < 0) return;  // data at the end of the file
  Payload p;
  if (dataFile.empty() || dataFile == "LOCAL" || dataFile == "Local" || dataFile == "local") {
    // The data starts right after the ElementDataFile line (MetaImage requires it to be the last).
    const auto key = header.find("ElementDataFile");
    const auto eol = key == std::string::npos ? key : header.find('\n', key);
    if (eol == std::string::npos) return;
    p = payloadAt(path, true, eol + 1 + static_cast<uint64_t>(headerSize));
  } else {
    if (dataFile.starts_with("LIST") || dataFile.find('%') != std::string::npos || words(dataFile).size() != 1) {
      const auto files = listedDataFiles(path, header, "ElementDataFile", dataFile);
      const bool isCompressed = compressed == "True" || compressed == "true" || compressed == "1";
      if (!files.empty()) checkListedDataFiles(path, files, isCompressed, claimed, claim);
      return;
    }
    const fs::path data = path.parent_path() / dataFile;
    if (!fs::exists(data)) throw InputError(path, "its data file " + data.string() + " does not exist");
    p = payloadAt(data, false, static_cast<uint64_t>(headerSize));
  }
  if (compressed == "True" || compressed == "true" || compressed == "1") {
    if (hasCompressedSize && static_cast<uint64_t>(compressedSize) > p.available)
      throw InputError(path,
                       fmt::format("header says CompressedDataSize = {}, but {} holds only {} bytes{} (truncated file)",
                                   compressedSize, p.where(), p.available, p.attached ? " after the header" : ""));
    checkCompressed(path, p, claimed, 0, claim, "zlib");
  } else {
    checkUncompressed(path, p, claimed, claim);
  }
}

// What a NIfTI-1 or NIfTI-2 header (either byte order) says about the voxels on disk. ITK reports
// rescaled files (scl_slope != 1) as float32, so the payload's size must come from here instead.
struct NiftiLayout {
  uint64_t voxelOffset = 0;
  uint64_t dataBytes = 0;
  std::string claim;  // "header claims 4x3x2 uint8 = 24 bytes"
};

std::optional<NiftiLayout> niftiLayout(const unsigned char* h, std::size_t n) {
  if (n < 4) return std::nullopt;
  uint32_t size = 0;
  std::memcpy(&size, h, 4);
  const bool swap = size != 348 && size != 540;
  if (swap) size = __builtin_bswap32(size);
  auto read = [&](std::size_t at, auto& v) {
    std::memcpy(&v, h + at, sizeof(v));
    if (swap) {
      if constexpr (sizeof(v) == 2)
        v = static_cast<std::remove_reference_t<decltype(v)>>(__builtin_bswap16(static_cast<uint16_t>(v)));
      else if constexpr (sizeof(v) == 4)
        v = static_cast<std::remove_reference_t<decltype(v)>>(__builtin_bswap32(static_cast<uint32_t>(v)));
      else
        v = static_cast<std::remove_reference_t<decltype(v)>>(__builtin_bswap64(static_cast<uint64_t>(v)));
    }
  };
  int64_t dim[8] = {};
  int16_t datatype = 0, bitpix = 0;
  NiftiLayout l;
  if (size == 348 && n >= 112) {  // NIfTI-1: int16 dim[8] at 40, datatype 70, bitpix 72, float vox_offset 108
    for (int i = 0; i < 8; ++i) {
      int16_t d = 0;
      read(40 + 2 * static_cast<std::size_t>(i), d);
      dim[i] = d;
    }
    read(70, datatype);
    read(72, bitpix);
    uint32_t bits = 0;
    read(108, bits);
    float offset = 0;
    std::memcpy(&offset, &bits, 4);
    l.voxelOffset = std::isfinite(offset) && offset > 352 ? static_cast<uint64_t>(offset) : 352;
  } else if (size == 540 && n >= 176) {  // NIfTI-2: datatype 12, bitpix 14, int64 dim[8] at 16, vox_offset 168
    read(12, datatype);
    read(14, bitpix);
    for (int i = 0; i < 8; ++i) read(16 + 8 * static_cast<std::size_t>(i), dim[i]);
    int64_t offset = 0;
    read(168, offset);
    l.voxelOffset = static_cast<uint64_t>(std::max<int64_t>(offset, 544));
  } else {
    return std::nullopt;
  }
  if (dim[0] < 1 || dim[0] > 7 || bitpix <= 0 || bitpix % 8 != 0) return std::nullopt;
  long double count = 1;
  std::string dims;
  for (int64_t i = 1; i <= dim[0]; ++i) {
    if (dim[i] < 1) return std::nullopt;  // ITK's own checks report that
    count *= static_cast<long double>(dim[i]);
    dims += (dims.empty() ? "" : "x") + std::to_string(dim[i]);
  }
  const long double bytes = count * (bitpix / 8);
  if (bytes > 1e18L) return std::nullopt;  // beyond any memory: the memory check has refused it already
  l.dataBytes = static_cast<uint64_t>(bytes);
  std::string type;
  switch (datatype) {
    case 2:
      type = "uint8";
      break;
    case 4:
      type = "int16";
      break;
    case 8:
      type = "int32";
      break;
    case 16:
      type = "float32";
      break;
    case 64:
      type = "float64";
      break;
    case 256:
      type = "int8";
      break;
    case 512:
      type = "uint16";
      break;
    case 768:
      type = "uint32";
      break;
    case 1024:
      type = "int64";
      break;
    case 1280:
      type = "uint64";
      break;
    default:
      type = fmt::format("{}-bit", bitpix);
  }
  l.claim = fmt::format("header claims {} {} = {} bytes", dims, type, l.dataBytes);
  return l;
}

void checkNiftiPayload(const fs::path& path) {
  const std::string ext = lowerExtension(path);
  if (ext == ".nii.gz") {
    const InflateResult head = inflateFile(path, 0, 544, 544);
    const auto l = niftiLayout(head.head.data(), head.head.size());
    if (!l) return;
    checkCompressed(path, payloadAt(path, true, 0), l->dataBytes, l->voxelOffset, l->claim, "gzip");
  } else if (ext == ".nii") {
    const std::string head = readHeaderText(path, 544);
    const auto l = niftiLayout(reinterpret_cast<const unsigned char*>(head.data()), head.size());
    if (!l) return;
    checkUncompressed(path, payloadAt(path, true, l->voxelOffset), l->dataBytes, l->claim);
  }
  // .hdr/.img pairs: the memory check and ITK's own read check stand.
}

}  // namespace

void checkPayload(const fs::path& path, HeaderFormat format, const Dims& dims, std::string_view typeName,
                  uint64_t claimed) {
  const std::string claim = fmt::format("header claims {} {} = {} bytes", dimsText(dims), typeName, claimed);
  if (format == HeaderFormat::Nrrd)
    checkNrrdPayload(path, claimed, claim);
  else if (format == HeaderFormat::MetaImage)
    checkMetaImagePayload(path, claimed, claim);
  else if (format == HeaderFormat::Nifti)
    checkNiftiPayload(path);
}

std::optional<GzipPayload> nrrdGzipPayload(const fs::path& path) {
  const std::string header = readHeaderText(path);
  const std::string enc = headerField(header, "encoding", ':');
  if (enc != "gzip" && enc != "gz") return std::nullopt;
  std::string dataFile = headerField(header, "data file", ':');
  if (dataFile.empty()) dataFile = headerField(header, "datafile", ':');
  const std::string byteSkip = headerField(header, "byte skip", ':'), lineSkip = headerField(header, "line skip", ':');
  if ((!byteSkip.empty() && byteSkip != "0") || (!lineSkip.empty() && lineSkip != "0")) return std::nullopt;
  if (!dataFile.empty()) {
    if (dataFile.starts_with("LIST") || words(dataFile).size() != 1) return std::nullopt;
    return GzipPayload{path.parent_path() / dataFile, 0};
  }
  auto end = header.find("\n\n");
  std::size_t endLength = 2;
  if (const auto crlf = header.find("\r\n\r\n"); crlf < end) end = crlf, endLength = 4;
  if (end == std::string::npos) return std::nullopt;
  return GzipPayload{path, end + endLength};
}

}  // namespace lhvis::detail
