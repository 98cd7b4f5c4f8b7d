// Checks of a volume file's header against the file itself, before ITK reads anything: what ITK
// would reject with an unreadable message, accept although lhvis cannot use it, or accept although
// the data are short (ITK's MetaImage and NIfTI readers read short data silently). No ITK here:
// the ITK adapter (itk_reader.cpp) calls these with what ITK's ImageIO made of the header.
#include "io/header_checks.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <tuple>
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

namespace {
std::vector<fs::path> listedDataFiles(const fs::path& path, const std::string& header, const std::string& key,
                                      const std::string& value);
}  // namespace

void requireRegularFile(const fs::path& subject, const fs::path& file) {
  std::error_code ec;
  const auto st = fs::status(file, ec);
  const std::string what = subject == file ? std::string() : "its data file " + file.string() + " ";
  if (ec || !fs::exists(st)) {
    if (subject == file) throw InputError(subject, "no such file");
    throw InputError(subject, what + "does not exist");
  }
  if (fs::is_regular_file(st)) return;
  const char* kind = fs::is_directory(st)   ? "a folder"
                     : fs::is_fifo(st)      ? "a named pipe (FIFO)"
                     : fs::is_character_file(st) || fs::is_block_file(st) ? "a device"
                     : fs::is_socket(st)    ? "a socket"
                                            : "not a regular file";
  throw InputError(subject, fmt::format("{}is {}; lhvis reads regular files only", what, kind));
}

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
  const std::string sizesText = headerField(header, "sizes", ':');
  const auto sizes = words(sizesText);
  std::string dimsList;
  bool sizesPositive = true, sizesWhole = true;
  for (const auto& w : sizes) {
    int64_t n = 0;
    if (!parseWhole(w, n)) sizesWhole = false;
    else if (n < 1) sizesPositive = false;
    dimsList += (dimsList.empty() ? "" : "x") + w;
  }
  // teem reads "10.5" as 10 and "2x" as 2: a size must be a whole number as written.
  if (!sizesWhole) throw InputError(path, fmt::format("sizes {} must be whole numbers", sizesText));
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
  if (dataFile.empty()) return;
  if (dataFile.starts_with("LIST") || words(dataFile).size() != 1) {
    // A pattern goes to teem's sprintf while it parses the header: checked (and every file it or a
    // list names) before teem sees it.
    const std::string key = headerField(header, "data file", ':').empty() ? "datafile" : "data file";
    for (const fs::path& f : listedDataFiles(path, header, key, dataFile)) requireRegularFile(path, f);
    return;
  }
  const fs::path data = fs::path(dataFile).is_absolute() ? fs::path(dataFile) : path.parent_path() / dataFile;
  requireRegularFile(path, data);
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
                     const std::string& zlibName, bool trustTrailer = true,
                     std::optional<uint64_t> compressedBytes = std::nullopt) {
  const uint64_t need = claimed + skip;
  const std::string data = p.attached ? "the " + zlibName + " data" : "the " + zlibName + " data in " + p.file.string();
  const uint64_t input = compressedBytes ? std::min(*compressedBytes, p.available) : p.available;
  // Whatever a trailer says, deflate cannot expand input bytes beyond its ratio.
  if (static_cast<long double>(input) * kMaxDeflateRatio < static_cast<long double>(need))
    throw InputError(path, fmt::format("{}, but {} ({} bytes) cannot hold that much (deflate compresses at most {}:1)",
                                       claim, data, input, kMaxDeflateRatio));
  // A gzip trailer that declares the expected size settles it without inflating (a cut stream
  // ends in arbitrary bytes, which match only by a 1 in 2^32 chance) where the reader itself
  // refuses a short stream (NRRD); anything else is inflated.
  if (zlibName == "gzip" && trustTrailer) {
    if (auto isize = gzipTrailerSize(p.file); isize && *isize == static_cast<uint32_t>(need)) return;
  }
  const InflateResult r = inflateFile(p.file, p.offset, need, 0, input);
  if (r.end == InflateResult::End::Limit) return;
  const uint64_t got = r.bytes - std::min(r.bytes, skip);
  switch (r.end) {
    case InflateResult::End::Truncated:
      throw InputError(path, fmt::format("{}, but {} ends after {} bytes{}", claim, data, got,
                                         compressedBytes ? fmt::format(" (of CompressedDataSize = {})", *compressedBytes)
                                                         : " (truncated file)"));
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
  if (w[0].find('%') != std::string::npos) {
    // The pattern goes to teem's and MetaIO's sprintf: exactly one integer conversion (%d, %03d,
    // %i, %u), nothing else. teem's name buffer leaves 10 characters beyond the pattern for the
    // number: a field width of at most 10 and numbers within +-999999999 always fit, and its
    // int loop (ii += step) cannot overflow. At most kMaxDataFiles files.
    constexpr int64_t kMaxDataFiles = 100000;
    constexpr int kMaxWidth = 10;
    constexpr int64_t kMaxNumber = 999999999;
    const std::string& pat = w[0];
    const auto pc = pat.find('%');
    auto conv = pc + 1;
    while (conv < pat.size() && std::isdigit(static_cast<unsigned char>(pat[conv]))) ++conv;
    if (conv >= pat.size() || std::string("diu").find(pat[conv]) == std::string::npos ||
        pat.find('%', conv) != std::string::npos)
      throw InputError(path, "data file pattern " + pat + " must hold exactly one integer conversion such as %03d");
    int width = 0;
    if (conv - pc - 1 > 2 || (conv > pc + 1 && (width = std::stoi(pat.substr(pc + 1, conv - pc - 1))) > kMaxWidth))
      throw InputError(path, fmt::format("data file pattern {} has a field width above {}", pat, kMaxWidth));
    if (pat.size() + static_cast<std::size_t>(kMaxWidth) > 1024)
      throw InputError(path, fmt::format("data file pattern {} is longer than 1000 characters", pat.substr(0, 40)));
    if (w.size() < 4) throw InputError(path, "data file pattern " + value + " needs a min, max and step after it");
    int64_t lo = 0, hi = 0, step = 0;
    auto inInt = [&](int64_t v) { return v >= -kMaxNumber && v <= kMaxNumber; };
    if (!parseWhole(w[1], lo) || !parseWhole(w[2], hi) || !parseWhole(w[3], step) || !inInt(lo) || !inInt(hi) ||
        !inInt(step))
      throw InputError(path, fmt::format("data file pattern {}: min, max and step must be whole numbers within "
                                         "+-999999999",
                                         value));
    if (step == 0) throw InputError(path, fmt::format("data file pattern {}: step must not be 0", value));
    const int64_t n = (hi - lo) / step + 1;  // no overflow: all three are within int
    if (n <= 0 || n > kMaxDataFiles)
      throw InputError(path, fmt::format("data file pattern {} names {} files (at most {})", value, n, kMaxDataFiles));
    for (int64_t i = 0; i < n; ++i) {
      char name[1100];
      std::snprintf(name, sizeof name, pat.c_str(), static_cast<int>(lo + i * step));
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
    requireRegularFile(path, f);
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
  // exact: the data start at p.offset. Otherwise (data at the end, after skipped lines, after a
  // header longer than we read) p.available is still an upper bound of what the data can hold.
  bool exact = byteSkip >= 0 && lineSkip == 0;
  const uint64_t skip = byteSkip > 0 ? static_cast<uint64_t>(byteSkip) : 0;
  Payload p;
  if (!dataFile.empty()) {
    if (dataFile.starts_with("LIST") || words(dataFile).size() != 1) {  // several data files
      const auto files = listedDataFiles(path, header, "data file", dataFile);
      if (!files.empty()) checkListedDataFiles(path, files, enc != "raw", claimed, claim);
      return;
    }
    p = payloadAt(path.parent_path() / dataFile, false, enc == "raw" ? skip : 0);
  } else {
    auto end = header.find("\n\n");
    auto endLength = 2;
    if (const auto crlf = header.find("\r\n\r\n"); crlf < end) end = crlf, endLength = 4;
    if (end == std::string::npos) {  // a header longer than we read: the data lie after it
      p = payloadAt(path, true, header.size());
      exact = false;
    } else {
      p = payloadAt(path, true, end + static_cast<uint64_t>(endLength) + (enc == "raw" ? skip : 0));
    }
  }
  if (enc == "raw") {
    checkUncompressed(path, p, claimed, claim);
  } else if (enc == "gzip" || enc == "gz") {
    // With a byte skip teem skips inside the stream: the claim plus the skip must come out of it.
    if (exact && byteSkip == 0) {
      checkCompressed(path, p, claimed, 0, claim, "gzip");
    } else if (static_cast<long double>(p.available) * kMaxDeflateRatio < static_cast<long double>(claimed + skip)) {
      throw InputError(path, fmt::format("{}, but the gzip data in {} ({} bytes) cannot hold that much (deflate "
                                         "compresses at most {}:1)",
                                         claim, p.file.string(), p.available, kMaxDeflateRatio));
    }
  } else if (enc == "ascii" || enc == "text" || enc == "txt" || enc == "hex") {
    // Hex takes two characters per byte, text at least two per value (a digit and a separator),
    // so at least claimed / 2 characters for any voxel size: claimed / 4 leaves a margin.
    if (p.available < claimed / 4)
      throw InputError(path, fmt::format("{}, but {} holds only {} bytes of text", claim, p.where(), p.available));
  }
}

bool isTrue(const std::string& v) { return v == "True" || v == "true" || v == "TRUE" || v == "1"; }

void checkMetaImagePayload(const fs::path& path, uint64_t claimed, const std::string& claim) {
  const std::string header = readHeaderText(path);
  const std::string compressed = headerField(header, "CompressedData", '=');
  const std::string dataFile = headerField(header, "ElementDataFile", '=');
  int64_t headerSize = 0, compressedSize = 0;
  parseWhole(headerField(header, "HeaderSize", '='), headerSize);
  const bool hasCompressedSize = parseWhole(headerField(header, "CompressedDataSize", '='), compressedSize);
  const bool isCompressed = isTrue(compressed);
  // HeaderSize = -1: the data are the file's last bytes; what follows the header (or the whole
  // data file) is still an upper bound.
  const bool atEnd = headerSize < 0;
  const uint64_t skip = atEnd ? 0 : static_cast<uint64_t>(headerSize);
  Payload p;
  if (dataFile.empty() || dataFile == "LOCAL" || dataFile == "Local" || dataFile == "local") {
    // The data starts right after the ElementDataFile line (MetaImage requires it to be the last).
    const auto key = header.find("ElementDataFile");
    const auto eol = key == std::string::npos ? key : header.find('\n', key);
    // A header longer than we read: its data lie after what we read.
    // MetaIO seeks to a positive HeaderSize from the start of the file, LOCAL data included.
    p = payloadAt(path, true, skip > 0 ? skip : eol == std::string::npos ? header.size() : eol + 1);
  } else {
    if (dataFile.starts_with("LIST") || dataFile.find('%') != std::string::npos || words(dataFile).size() != 1) {
      const auto files = listedDataFiles(path, header, "ElementDataFile", dataFile);
      if (!files.empty()) checkListedDataFiles(path, files, isCompressed, claimed, claim);
      return;
    }
    const fs::path data = path.parent_path() / dataFile;
    requireRegularFile(path, data);
    p = payloadAt(data, false, skip);
  }
  if (isCompressed) {
    if (hasCompressedSize && static_cast<uint64_t>(compressedSize) > p.available)
      throw InputError(path,
                       fmt::format("header says CompressedDataSize = {}, but {} holds only {} bytes{} (truncated file)",
                                   compressedSize, p.where(), p.available, p.attached ? " after the header" : ""));
    if (atEnd && hasCompressedSize) p = payloadAt(p.file, p.attached, p.offset + p.available - static_cast<uint64_t>(compressedSize));
    // MetaIO inflates CompressedDataSize bytes (the rest of the file without it).
    checkCompressed(path, p, claimed, 0, claim, "zlib", false,
                    hasCompressedSize ? std::optional<uint64_t>(static_cast<uint64_t>(compressedSize)) : std::nullopt);
  } else {
    checkUncompressed(path, p, claimed, claim);
  }
}

// The MetaImage header fields MetaIO misreads or loops on: no key twice, NDims a whole number from
// 1 to 10, DimSize NDims whole numbers of at least 1, HeaderSize at least -1, CompressedData
// True or False (and CompressedDataSize only with True), a whole CompressedDataSize.
void checkMetaImageHeader(const fs::path& path) {
  const std::string header = readHeaderText(path);
  std::istringstream in(header);
  std::vector<std::string> keys;
  for (std::string line; std::getline(in, line);) {
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string k = trim(line.substr(0, eq));
    if (std::find(keys.begin(), keys.end(), k) != keys.end())
      throw InputError(path, fmt::format("header key {} appears twice", k));
    keys.push_back(k);
    if (k == "ElementDataFile") break;
  }
  const std::string ndText = headerField(header, "NDims", '=');
  int64_t nd = 0;
  if (!ndText.empty() && (!parseWhole(ndText, nd) || nd < 1 || nd > 10))
    throw InputError(path, fmt::format("NDims = {} must be a whole number from 1 to 10", ndText));
  const std::string dimText = headerField(header, "DimSize", '=');
  if (!dimText.empty()) {
    const auto dims = words(dimText);
    std::string joined;
    bool positive = true;
    for (const auto& w : dims) {
      int64_t n = 0;
      if (!parseWhole(w, n)) throw InputError(path, fmt::format("DimSize = {} must be whole numbers", dimText));
      positive &= n >= 1;
      joined += (joined.empty() ? "" : "x") + w;
    }
    if (!positive) throw InputError(path, fmt::format("dimensions {} must all be at least 1", joined));
    if (nd > 0 && static_cast<int64_t>(dims.size()) != nd)
      throw InputError(path, fmt::format("DimSize = {} has {} sizes, but NDims = {}", dimText, dims.size(), nd));
  }
  const std::string hsText = headerField(header, "HeaderSize", '=');
  int64_t hs = 0;
  if (!hsText.empty() && (!parseWhole(hsText, hs) || hs < -1))
    throw InputError(path, fmt::format("HeaderSize = {} must be a whole number of at least -1", hsText));
  const std::string comp = headerField(header, "CompressedData", '=');
  if (!comp.empty() && !isTrue(comp) && comp != "False" && comp != "false" && comp != "FALSE" && comp != "0")
    throw InputError(path, fmt::format("CompressedData = {} must be True or False", comp));
  const std::string csText = headerField(header, "CompressedDataSize", '=');
  int64_t cs = 0;
  if (!csText.empty()) {
    if (!parseWhole(csText, cs) || cs < 1)
      throw InputError(path, fmt::format("CompressedDataSize = {} must be a whole number of at least 1", csText));
    if (!isTrue(comp))
      throw InputError(path, fmt::format("CompressedDataSize = {} is given, but not CompressedData = True", csText));
  }
  const std::string dataFile = headerField(header, "ElementDataFile", '=');
  if (dataFile.empty() || dataFile == "LOCAL" || dataFile == "Local" || dataFile == "local") return;
  if (dataFile.starts_with("LIST") || dataFile.find('%') != std::string::npos || words(dataFile).size() != 1) {
    for (const fs::path& f : listedDataFiles(path, header, "ElementDataFile", dataFile)) requireRegularFile(path, f);
    return;
  }
  requireRegularFile(path, path.parent_path() / dataFile);
}

// What a NIfTI-1 or NIfTI-2 header (either byte order) says about the voxels on disk. ITK reports
// rescaled files (scl_slope != 1) as float32, so the payload's size must come from here instead.
struct NiftiLayout {
  uint64_t voxelOffset = 0;     // where the voxels start in a .nii (at least the header's end)
  uint64_t pairOffset = 0;      // vox_offset as written, where they start in a pair's .img
  uint64_t dataBytes = 0;
  std::string claim;  // "header claims 4x3x2 uint8 = 24 bytes"
};

// The header's fields checked as niftilib would not: sizeof_hdr 348 (NIfTI-1, Analyze) or 540
// (NIfTI-2), dim[0] 1 to 7 and dim[1..dim[0]] at least 1, a datatype niftilib knows with the
// bitpix it implies, pixdim[1..3] of the image's axes finite and positive. Throws InputError
// naming the field as written.
// The orientation fields of both NIfTI headers, in their order in the file.
constexpr const char* kNiftiOrientationFields[] = {
    "quatern_b", "quatern_c", "quatern_d", "qoffset_x", "qoffset_y", "qoffset_z", "srow_x[0]", "srow_x[1]", "srow_x[2]",
    "srow_x[3]", "srow_y[0]", "srow_y[1]", "srow_y[2]", "srow_y[3]", "srow_z[0]", "srow_z[1]", "srow_z[2]", "srow_z[3]"};

NiftiLayout niftiLayout(const fs::path& path, const unsigned char* h, std::size_t n) {
  if (n < 348) throw InputError(path, fmt::format("is {} bytes, shorter than a NIfTI header (348)", n));
  const bool v2 = n >= 8 && (std::memcmp(h + 4, "n+2\0", 4) == 0 || std::memcmp(h + 4, "ni2\0", 4) == 0);
  if (v2 && n < 544) throw InputError(path, fmt::format("is {} bytes, shorter than a NIfTI-2 header (540)", n));
  bool swap = false;
  // A field as stored, its bytes reversed when the header is the other byte order (the bytes, not
  // the value: a float's bits go through an unsigned integer of its size unchanged).
  auto read = [&](std::size_t at, auto& v) {
    using T = std::remove_reference_t<decltype(v)>;
    using Bits = std::conditional_t<sizeof(T) == 2, uint16_t, std::conditional_t<sizeof(T) == 4, uint32_t, uint64_t>>;
    static_assert(sizeof(T) == sizeof(Bits));
    Bits b = 0;
    std::memcpy(&b, h + at, sizeof(b));
    if (swap) {
      if constexpr (sizeof(b) == 2)
        b = __builtin_bswap16(b);
      else if constexpr (sizeof(b) == 4)
        b = __builtin_bswap32(b);
      else
        b = __builtin_bswap64(b);
    }
    v = std::bit_cast<T>(b);
  };
  // ITK turns the orientation into a matrix and aborts (vnl) on a value that is not a number:
  // the 18 fields from quatern_b to srow_z[3], sizeof(T) bytes apart from `first`, then qfac.
  auto checkOrientation = [&](auto zero, std::size_t first, std::size_t qfacAt) {
    using T = decltype(zero);
    for (std::size_t i = 0; i <= std::size(kNiftiOrientationFields); ++i) {
      const bool qfac = i == std::size(kNiftiOrientationFields);
      T f = 0;
      read(qfac ? qfacAt : first + sizeof(T) * i, f);
      if (!std::isfinite(f))
        throw InputError(path, fmt::format("NIfTI header field {} = {} (orientation) must be a number",
                                           qfac ? "pixdim[0] (qfac)" : kNiftiOrientationFields[i], f));
    }
  };
  int64_t dim[8] = {};
  double pixdim[8] = {};
  int16_t datatype = 0, bitpix = 0;
  int32_t sizeofHdr = 0;
  NiftiLayout l;
  if (!v2) {  // NIfTI-1: int16 dim[8] at 40, datatype 70, bitpix 72, float pixdim[8] at 76, vox_offset 108
    int16_t d0 = 0;
    read(40, d0);
    swap = d0 < 1 || d0 > 7;  // niftilib's test of the byte order
    read(40, d0);
    if (d0 < 1 || d0 > 7) {
      swap = false;
      read(40, d0);
      throw InputError(path, fmt::format("NIfTI header field dim[0] = {} must be 1 to 7", d0));
    }
    read(0, sizeofHdr);
    if (sizeofHdr != 348)
      throw InputError(path, fmt::format("NIfTI header field sizeof_hdr = {}; a NIfTI-1 header has 348", sizeofHdr));
    for (int i = 0; i < 8; ++i) {
      int16_t d = 0;
      float f = 0;
      read(40 + 2 * static_cast<std::size_t>(i), d);
      read(76 + 4 * static_cast<std::size_t>(i), f);
      dim[i] = d, pixdim[i] = f;
    }
    read(70, datatype);
    read(72, bitpix);
    float offset = 0;
    read(108, offset);
    if (!(offset < 4.0e18f))  // beyond any file (and beyond uint64_t); NaN too
      throw InputError(path, fmt::format("NIfTI header field vox_offset = {} is beyond any file", offset));
    checkOrientation(float{}, 256, 76);
    l.voxelOffset = std::isfinite(offset) && offset > 352 ? static_cast<uint64_t>(offset) : 352;
    l.pairOffset = std::isfinite(offset) && offset > 0 ? static_cast<uint64_t>(offset) : 0;
  } else {  // NIfTI-2: datatype 12, bitpix 14, int64 dim[8] at 16, double pixdim[8] at 104, vox_offset 168
    int64_t d0 = 0;
    read(16, d0);
    swap = d0 < 1 || d0 > 7;
    read(16, d0);
    if (d0 < 1 || d0 > 7) {
      swap = false;
      read(16, d0);
      throw InputError(path, fmt::format("NIfTI header field dim[0] = {} must be 1 to 7", d0));
    }
    read(0, sizeofHdr);
    if (sizeofHdr != 540)
      throw InputError(path, fmt::format("NIfTI header field sizeof_hdr = {}; a NIfTI-2 header has 540", sizeofHdr));
    read(12, datatype);
    read(14, bitpix);
    for (int i = 0; i < 8; ++i) {
      read(16 + 8 * static_cast<std::size_t>(i), dim[i]);
      read(104 + 8 * static_cast<std::size_t>(i), pixdim[i]);
    }
    int64_t offset = 0;
    read(168, offset);
    checkOrientation(double{}, 352, 104);
    l.voxelOffset = static_cast<uint64_t>(std::max<int64_t>(offset, 544));
    l.pairOffset = static_cast<uint64_t>(std::max<int64_t>(offset, 0));
  }
  long double count = 1;
  std::string dims;
  for (int64_t i = 1; i <= dim[0]; ++i) dims += (dims.empty() ? "" : "x") + std::to_string(dim[i]);
  for (int64_t i = 1; i <= dim[0]; ++i) {
    if (dim[i] < 1)
      throw InputError(path, fmt::format("NIfTI header field dim[{}] = {} must be at least 1 (dimensions {})", i, dim[i],
                                         dims));
    count *= static_cast<long double>(dim[i]);
  }
  for (int64_t i = 1; i <= std::min<int64_t>(dim[0], 3); ++i)
    if (!std::isfinite(pixdim[i]) || pixdim[i] == 0)
      throw InputError(path, fmt::format("NIfTI header field pixdim[{}] = {} (voxel spacing) must be a nonzero number",
                                         i, pixdim[i]));
  struct Known {
    int16_t code;
    int bytes;
    const char* name;
  };
  static constexpr Known kTypes[] = {{2, 1, "uint8"},     {4, 2, "int16"},    {8, 4, "int32"},      {16, 4, "float32"},
                                     {32, 8, "complex64"}, {64, 8, "float64"}, {128, 3, "rgb24"},    {256, 1, "int8"},
                                     {512, 2, "uint16"},   {768, 4, "uint32"}, {1024, 8, "int64"},   {1280, 8, "uint64"},
                                     {1536, 16, "float128"}, {1792, 16, "complex128"}, {2048, 32, "complex256"},
                                     {2304, 4, "rgba32"}};
  const Known* type = nullptr;
  for (const auto& k : kTypes)
    if (k.code == datatype) type = &k;
  if (!type) throw InputError(path, fmt::format("NIfTI header field datatype = {} is not a NIfTI voxel type", datatype));
  if (bitpix != 8 * type->bytes)
    throw InputError(path, fmt::format("NIfTI header field bitpix = {} does not match datatype {} ({}, {} bits)", bitpix,
                                       datatype, type->name, 8 * type->bytes));
  const long double bytes = count * type->bytes;
  if (bytes > 1e18L) throw InputError(path, fmt::format("dimensions {} are absurd", dims));
  l.dataBytes = static_cast<uint64_t>(bytes);
  l.claim = fmt::format("header claims {} {} = {} bytes", dims, type->name, l.dataBytes);
  return l;
}

// The header's first bytes (inflated for .nii.gz).
std::string niftiHead(const fs::path& path) {
  if (lowerExtension(path) == ".nii.gz") {
    const InflateResult head = inflateFile(path, 0, 544, 544);
    return {head.head.begin(), head.head.end()};
  }
  return readHeaderText(path, 544);
}

// A .hdr's image file: .img beside it, else .img.gz.
fs::path niftiImageFile(const fs::path& hdr) {
  fs::path img = hdr;
  img.replace_extension(hdr.extension() == ".HDR" ? ".IMG" : ".img");
  if (!fs::exists(img) && fs::exists(img.string() + ".gz")) return img.string() + ".gz";
  return img;
}

void checkNiftiPayload(const fs::path& path) {
  const std::string ext = lowerExtension(path);
  const std::string head = niftiHead(path);
  const NiftiLayout l = niftiLayout(path, reinterpret_cast<const unsigned char*>(head.data()), head.size());
  if (ext == ".nii.gz") {
    // niftilib reads a short stream without an error: inflate it (never trust the trailer).
    checkCompressed(path, payloadAt(path, true, 0), l.dataBytes, l.voxelOffset, l.claim, "gzip", false);
  } else if (ext == ".nii") {
    checkUncompressed(path, payloadAt(path, true, l.voxelOffset), l.dataBytes, l.claim);
  } else if (ext == ".hdr") {
    const fs::path img = niftiImageFile(path);
    requireRegularFile(path, img);
    if (lowerExtension(img) == ".gz")
      checkCompressed(path, payloadAt(img, false, 0), l.dataBytes, l.pairOffset, l.claim, "gzip", false);
    else
      checkUncompressed(path, payloadAt(img, false, l.pairOffset), l.dataBytes, l.claim);
  }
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

void checkHeaderBeforeItk(const fs::path& path, HeaderFormat format) {
  if (format == HeaderFormat::Nrrd) {
    checkNrrdHeader(path);
  } else if (format == HeaderFormat::MetaImage) {
    checkMetaImageHeader(path);
  } else if (format == HeaderFormat::Nifti) {
    const std::string head = niftiHead(path);
    (void)niftiLayout(path, reinterpret_cast<const unsigned char*>(head.data()), head.size());
    if (lowerExtension(path) == ".hdr") requireRegularFile(path, niftiImageFile(path));
  }
}

namespace {

std::optional<PayloadLocation> nrrdPayloadLocation(const fs::path& path, std::string& why) {
  const std::string header = readHeaderText(path);
  const std::string enc = headerField(header, "encoding", ':');
  PayloadLocation loc;
  if (enc == "raw") {
    loc.encoding = PayloadLocation::Encoding::Raw;
  } else if (enc == "gzip" || enc == "gz") {
    loc.encoding = PayloadLocation::Encoding::Gzip;
  } else {
    why = "NRRD encoding " + enc + " (only raw and gzip are read in slabs)";
    return std::nullopt;
  }
  std::string dataFile = headerField(header, "data file", ':');
  if (dataFile.empty()) dataFile = headerField(header, "datafile", ':');
  const std::string byteSkip = headerField(header, "byte skip", ':'), lineSkip = headerField(header, "line skip", ':');
  if ((!byteSkip.empty() && byteSkip != "0") || (!lineSkip.empty() && lineSkip != "0")) {
    why = "the NRRD header skips bytes or lines before the data";
    return std::nullopt;
  }
  if (!dataFile.empty()) {
    if (dataFile.starts_with("LIST") || words(dataFile).size() != 1) {
      why = "the NRRD data are spread over several files";
      return std::nullopt;
    }
    loc.file = path.parent_path() / dataFile;
    return loc;
  }
  auto end = header.find("\n\n");
  std::size_t endLength = 2;
  if (const auto crlf = header.find("\r\n\r\n"); crlf < end) end = crlf, endLength = 4;
  if (end == std::string::npos) {
    why = "the NRRD header is longer than 64 KiB";
    return std::nullopt;
  }
  loc.file = path;
  loc.offset = end + endLength;
  return loc;
}

std::optional<PayloadLocation> metaImagePayloadLocation(const fs::path& path, std::string& why) {
  const std::string header = readHeaderText(path);
  if (!isTrue(headerField(header, "BinaryData", '='))) {
    why = "the MetaImage data are not marked BinaryData = True";
    return std::nullopt;
  }
  const std::string dataFile = headerField(header, "ElementDataFile", '=');
  int64_t headerSize = 0, compressedSize = 0;
  parseWhole(headerField(header, "HeaderSize", '='), headerSize);
  PayloadLocation loc;
  if (isTrue(headerField(header, "CompressedData", '='))) {
    loc.encoding = PayloadLocation::Encoding::Zlib;
    if (parseWhole(headerField(header, "CompressedDataSize", '='), compressedSize))
      loc.compressedBytes = static_cast<uint64_t>(compressedSize);
  }
  if (headerSize < 0) {
    why = "the MetaImage data lie at the end of the file (HeaderSize = -1)";
    return std::nullopt;
  }
  const auto skip = static_cast<uint64_t>(headerSize);
  if (dataFile.empty() || dataFile == "LOCAL" || dataFile == "Local" || dataFile == "local") {
    const auto key = header.find("ElementDataFile");
    const auto eol = key == std::string::npos ? key : header.find('\n', key);
    if (skip == 0 && eol == std::string::npos) {
      why = "the MetaImage header is longer than 64 KiB";
      return std::nullopt;
    }
    loc.file = path;
    loc.offset = skip > 0 ? skip : eol + 1;  // MetaIO seeks to a positive HeaderSize from the file's start
    return loc;
  }
  if (dataFile.starts_with("LIST") || dataFile.find('%') != std::string::npos || words(dataFile).size() != 1) {
    why = "the MetaImage data are spread over several files";
    return std::nullopt;
  }
  loc.file = path.parent_path() / dataFile;
  loc.offset = skip;
  return loc;
}

}  // namespace

std::optional<PayloadLocation> payloadLocation(const fs::path& path, HeaderFormat format, std::string* why) {
  std::string reason;
  std::optional<PayloadLocation> loc;
  if (format == HeaderFormat::Nrrd)
    loc = nrrdPayloadLocation(path, reason);
  else if (format == HeaderFormat::MetaImage)
    loc = metaImagePayloadLocation(path, reason);
  else
    reason = "only NRRD and MetaImage files are read in slabs";
  if (!loc && why) *why = reason;
  return loc;
}

std::optional<GzipPayload> nrrdGzipPayload(const fs::path& path) {
  std::string why;
  const auto loc = nrrdPayloadLocation(path, why);
  if (!loc || loc->encoding != PayloadLocation::Encoding::Gzip) return std::nullopt;
  return GzipPayload{loc->file, loc->offset};
}

}  // namespace lhvis::detail
