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
NiftiLayout niftiLayout(const fs::path& path, const unsigned char* h, std::size_t n) {
  if (n < 348) throw InputError(path, fmt::format("is {} bytes, shorter than a NIfTI header (348)", n));
  const bool v2 = n >= 8 && (std::memcmp(h + 4, "n+2\0", 4) == 0 || std::memcmp(h + 4, "ni2\0", 4) == 0);
  if (v2 && n < 544) throw InputError(path, fmt::format("is {} bytes, shorter than a NIfTI-2 header (540)", n));
  bool swap = false;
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
    // ITK turns the orientation into a matrix and aborts (vnl) on a value that is not a number.
    static constexpr std::pair<std::size_t, const char*> kOrientation1[] = {
        {256, "quatern_b"}, {260, "quatern_c"}, {264, "quatern_d"}, {268, "qoffset_x"}, {272, "qoffset_y"},
        {276, "qoffset_z"}, {280, "srow_x[0]"}, {284, "srow_x[1]"}, {288, "srow_x[2]"}, {292, "srow_x[3]"},
        {296, "srow_y[0]"}, {300, "srow_y[1]"}, {304, "srow_y[2]"}, {308, "srow_y[3]"}, {312, "srow_z[0]"},
        {316, "srow_z[1]"}, {320, "srow_z[2]"}, {324, "srow_z[3]"}, {76, "pixdim[0] (qfac)"}};
    for (const auto& [at, name] : kOrientation1) {
      float f = 0;
      read(at, f);
      if (!std::isfinite(f))
        throw InputError(path, fmt::format("NIfTI header field {} = {} (orientation) must be a number", name, f));
    }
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
    static constexpr std::pair<std::size_t, const char*> kOrientation2[] = {
        {352, "quatern_b"}, {360, "quatern_c"}, {368, "quatern_d"}, {376, "qoffset_x"}, {384, "qoffset_y"},
        {392, "qoffset_z"}, {400, "srow_x[0]"}, {408, "srow_x[1]"}, {416, "srow_x[2]"}, {424, "srow_x[3]"},
        {432, "srow_y[0]"}, {440, "srow_y[1]"}, {448, "srow_y[2]"}, {456, "srow_y[3]"}, {464, "srow_z[0]"},
        {472, "srow_z[1]"}, {480, "srow_z[2]"}, {488, "srow_z[3]"}, {104, "pixdim[0] (qfac)"}};
    for (const auto& [at, name] : kOrientation2) {
      double f = 0;
      read(at, f);
      if (!std::isfinite(f))
        throw InputError(path, fmt::format("NIfTI header field {} = {} (orientation) must be a number", name, f));
    }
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

namespace lhvis::detail {

bool hasDicomPreamble(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  char b[132] = {};
  in.read(b, 132);
  return in.gcount() == 132 && std::memcmp(b + 128, "DICM", 4) == 0;
}

namespace {

// A walk over a DICOM file's elements (meta group explicit VR little endian, then the data set in
// its transfer syntax), reading only tags and lengths: every length must fit in the file.
class DicomWalk {
 public:
  explicit DicomWalk(const fs::path& p) : in_(p, std::ios::binary) {
    in_.seekg(0, std::ios::end);
    size_ = static_cast<uint64_t>(in_.tellg());
  }

  uint64_t size() const { return size_; }
  // The elements found at the top level of the data set.
  struct Element {
    uint16_t group = 0, element = 0;
    uint64_t offset = 0, length = 0;
    bool undefined = false;
    std::string vr;     // explicit VR only
    std::string value;  // the first bytes of short values
  };
  std::vector<Element> top;
  std::string problem;

  bool walk() {
    uint64_t pos = 132;
    bool explicitVr = true, bigEndian = false;
    bool inMeta = true;
    while (pos < size_) {
      if (inMeta) {
        uint16_t g = 0;
        if (!peek16(pos, g, false)) return cut(pos);
        if (g != 0x0002) {
          inMeta = false;
          const std::string ts = metaTransferSyntax_;
          explicitVr = ts != "1.2.840.10008.1.2";
          bigEndian = ts == "1.2.840.10008.1.2.2";
          continue;
        }
      }
      Element e;
      if (!element(pos, inMeta ? true : explicitVr, inMeta ? false : bigEndian, e, 0)) return false;
      // Items and delimiters belong inside sequences (GDCM asserts on one at the top level).
      if (e.group == 0xfffe) return fail(fmt::format("holds a DICOM item outside any sequence at byte {}", e.offset));
      // The file meta group comes first and once (GDCM's meta reader asserts otherwise).
      if (!inMeta && e.group == 0x0002)
        return fail(fmt::format("holds a file meta element (0002,{:04x}) after the data set began", e.element));
      if (e.group == 0x0002 && e.element == 0x0010) {
        metaTransferSyntax_ = e.value;
        while (!metaTransferSyntax_.empty() && (metaTransferSyntax_.back() == '\0' || metaTransferSyntax_.back() == ' '))
          metaTransferSyntax_.pop_back();
      }
      top.push_back(e);
    }
    if (top.empty()) return fail("holds nothing after its DICOM preamble");
    // GDCM asserts when the stream ends right after the file meta group.
    bool dataSet = false;
    for (const Element& el : top) dataSet |= el.group != 0x0002;
    if (!dataSet) return fail("holds a file meta group but no data set (no image)");
    return true;
  }

 private:
  std::ifstream in_;
  uint64_t size_ = 0;
  std::string metaTransferSyntax_ = "1.2.840.10008.1.2.1";

  bool fail(const std::string& m) {
    problem = m;
    return false;
  }
  bool cut(uint64_t pos) { return fail(fmt::format("ends inside a DICOM element at byte {} (truncated file)", pos)); }

  bool bytes(uint64_t pos, void* out, std::size_t n) {
    if (pos + n > size_) return false;
    in_.seekg(static_cast<std::streamoff>(pos));
    in_.read(static_cast<char*>(out), static_cast<std::streamsize>(n));
    return static_cast<std::size_t>(in_.gcount()) == n;
  }
  bool peek16(uint64_t pos, uint16_t& v, bool be) {
    unsigned char b[2];
    if (!bytes(pos, b, 2)) return false;
    v = be ? static_cast<uint16_t>(b[0] << 8 | b[1]) : static_cast<uint16_t>(b[1] << 8 | b[0]);
    return true;
  }
  bool peek32(uint64_t pos, uint32_t& v, bool be) {
    unsigned char b[4];
    if (!bytes(pos, b, 4)) return false;
    v = be ? (uint32_t(b[0]) << 24 | uint32_t(b[1]) << 16 | uint32_t(b[2]) << 8 | b[3])
           : (uint32_t(b[3]) << 24 | uint32_t(b[2]) << 16 | uint32_t(b[1]) << 8 | b[0]);
    return true;
  }

  // One element at pos (advanced past it); items and sequences of undefined length are walked to
  // their delimiters.
  bool element(uint64_t& pos, bool explicitVr, bool be, Element& e, int depth) {
    if (depth > 32) return fail("nests DICOM sequences more than 32 deep");
    e.offset = pos;
    if (!peek16(pos, e.group, be) || !peek16(pos + 2, e.element, be)) return cut(pos);
    uint32_t len = 0;
    std::string vr;
    if (e.group == 0xfffe) {  // item or delimiter: no VR
      if (!peek32(pos + 4, len, be)) return cut(pos);
      pos += 8;
    } else if (explicitVr) {
      char v[2];
      if (!bytes(pos + 4, v, 2)) return cut(pos);
      vr.assign(v, 2);
      // GDCM asserts ("Should not happen") on a value representation it does not know.
      static const char* kVrs[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT", "OB",
                                   "OD", "OF", "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST", "SV", "TM",
                                   "UC", "UI", "UL", "UN", "UR", "US", "UT", "UV"};
      bool known = false;
      for (const char* k : kVrs) known |= vr == k;
      if (!known)
        return fail(fmt::format("holds DICOM element ({:04x},{:04x}) with an invalid value representation at byte {}",
                                e.group, e.element, pos));
      static const char* kLong[] = {"OB", "OW", "OF", "OD", "OL", "OV", "SQ", "UT", "UN", "UC", "UR", "SV", "UV"};
      bool longForm = false;
      for (const char* l : kLong) longForm |= vr == l;
      if (longForm) {
        if (!peek32(pos + 8, len, be)) return cut(pos);
        pos += 12;
      } else {
        uint16_t l16 = 0;
        if (!peek16(pos + 6, l16, be)) return cut(pos);
        len = l16;
        pos += 8;
      }
    } else {
      if (!peek32(pos + 4, len, be)) return cut(pos);
      pos += 8;
    }
    e.offset = pos;
    e.vr = vr;
    if (len == 0xffffffffu) {
      e.undefined = true;
      if (e.group == 0xfffe && e.element == 0xe000) {  // item of undefined length: elements to E00D
        while (true) {
          Element sub;
          if (!element(pos, explicitVr, be, sub, depth + 1)) return false;
          if (sub.group == 0xfffe && sub.element == 0xe00d) return true;
        }
      }
      // A sequence (or encapsulated pixel data, or UN): items to E0DD.
      const bool implicitSq = !explicitVr && !(e.group == 0x7fe0 && e.element == 0x0010);
      while (true) {
        Element item;
        if (!element(pos, explicitVr || !implicitSq ? explicitVr : explicitVr, be, item, depth + 1)) return false;
        if (item.group == 0xfffe && item.element == 0xe0dd) return true;
        if (item.group != 0xfffe) return fail(fmt::format("holds a malformed DICOM sequence at byte {}", item.offset));
      }
    }
    e.length = len;
    if (pos + len > size_)
      return fail(fmt::format("ends inside DICOM element ({:04x},{:04x}), which claims {} bytes but {} remain (truncated "
                              "file)",
                              e.group, e.element, len, size_ - std::min(size_, pos)));
    if (e.group == 0xfffe && e.element == 0xe000 && len > 0 && vr.empty() && depth > 0 &&
        !(e.group == 0x7fe0)) {
      // An item of defined length inside a sequence: its bytes are skipped whole.
    }
    if (len <= 64) {
      e.value.resize(len);
      if (len) bytes(pos, e.value.data(), len);
      if (be && len == 2) std::swap(e.value[0], e.value[1]);
    }
    pos += len;
    return true;
  }
};

uint16_t us(const std::string& v) {
  return v.size() >= 2 ? static_cast<uint16_t>(static_cast<unsigned char>(v[0]) | static_cast<unsigned char>(v[1]) << 8)
                       : 0;
}

std::string stripped(std::string v) {
  while (!v.empty() && (v.back() == '\0' || v.back() == ' ')) v.pop_back();
  while (!v.empty() && v.front() == ' ') v.erase(0, 1);
  return v;
}

// The text of a string attribute as a message may show it: control bytes as \xNN, at most 32 bytes.
std::string printable(std::string_view v) {
  std::string out;
  for (const char ch : v.substr(0, 32)) {
    const auto c = static_cast<unsigned char>(ch);
    out += c >= 0x20 && c < 0x7f ? std::string(1, ch) : fmt::format("\\x{:02x}", c);
  }
  if (v.size() > 32) out += "...";
  return out;
}

}  // namespace

std::optional<std::string> dicomFileProblem(const fs::path& path, const DicomTagCheck& undefinedLength) {
  DicomWalk w(path);
  if (!w.walk()) return w.problem;
  if (undefinedLength)
    for (const auto& el : w.top)
      if (el.undefined && !(el.group == 0x7fe0 && el.element == 0x0010))
        if (auto problem = undefinedLength(el.group, el.element)) return problem;
  auto find = [&](uint16_t g, uint16_t e) -> const DicomWalk::Element* {
    for (const auto& el : w.top)
      if (el.group == g && el.element == e) return &el;
    return nullptr;
  };
  // The attributes GDCM reads through typed gdcm::Attribute<> (image pixel module, geometry,
  // rescale): with another value representation, or a binary one of the wrong length, it asserts.
  static const std::tuple<uint16_t, uint16_t, const char*> kTyped[] = {
      {0x0018, 0x0050, "DS"}, {0x0018, 0x0088, "DS"}, {0x0020, 0x0013, "IS"}, {0x0020, 0x0032, "DS"},
      {0x0020, 0x0037, "DS"}, {0x0028, 0x0002, "US"}, {0x0028, 0x0004, "CS"}, {0x0028, 0x0006, "US"},
      {0x0028, 0x0008, "IS"}, {0x0028, 0x0010, "US"}, {0x0028, 0x0011, "US"}, {0x0028, 0x0030, "DS"},
      {0x0028, 0x0100, "US"}, {0x0028, 0x0101, "US"}, {0x0028, 0x0102, "US"}, {0x0028, 0x0103, "US"},
      {0x0028, 0x1050, "DS"}, {0x0028, 0x1051, "DS"}, {0x0028, 0x1052, "DS"}, {0x0028, 0x1053, "DS"},
      {0x0018, 0x1164, "DS"}};
  for (const auto& el : w.top)
    for (const auto& [g, e, vr] : kTyped) {
      if (el.group != g || el.element != e) continue;
      if (!el.vr.empty() && el.vr != vr && el.vr != "UN")
        return fmt::format("holds DICOM element ({:04x},{:04x}) as {}, which must be {}", g, e, el.vr, vr);
      if (std::string_view(vr) == "US" && !el.undefined && el.length != 2)
        return fmt::format("holds DICOM element ({:04x},{:04x}) of {} bytes, which must be 2 (US)", g, e, el.length);
    }
  // The retired Recognition Code: GDCM asserts that it says ACR-NEMA when it is there.
  if (const auto* rc = find(0x0008, 0x0010); rc && !rc->undefined && stripped(rc->value).rfind("ACR-NEMA", 0) != 0)
    return std::string("holds a Recognition Code (0008,0010) that is not ACR-NEMA's (a retired element GDCM checks)");
  const auto* samples = find(0x0028, 0x0002);
  if (samples && us(samples->value) != 1)
    return fmt::format("has {} samples per pixel (colour); lhvis needs one scalar per voxel", us(samples->value));
  // GDCM's MONOCHROME1 inversion (gdcm::ImageCodec::DoInvertMonochrome) asserts on signed pixels
  // of 16 bits allocated and 12 stored: exactly that combination is refused (unsigned 12-bit
  // MONOCHROME1, the common one, is read).
  // The photometric interpretation: one of the two grey-scale terms, exactly (GDCM matches other
  // text by prefix, so "MONOCHROME" would be read, and inverted, as MONOCHROME1).
  const auto* pi = find(0x0028, 0x0004);
  const std::string photometric = pi && !pi->undefined ? stripped(pi->value) : std::string();
  if (pi && photometric != "MONOCHROME1" && photometric != "MONOCHROME2")
    return fmt::format("has PhotometricInterpretation (0028,0004) \"{}\"; lhvis reads grey-scale images "
                       "(MONOCHROME1 or MONOCHROME2)",
                       printable(photometric));
  if (photometric == "MONOCHROME1") {
    const auto* allocated = find(0x0028, 0x0100);
    const auto* stored = find(0x0028, 0x0101);
    const auto* representation = find(0x0028, 0x0103);
    if (allocated && stored && representation && us(allocated->value) == 16 && us(stored->value) == 12 &&
        us(representation->value) == 1)
      return std::string("has signed 12-bit MONOCHROME1 pixels (inverted grey scale), which GDCM cannot invert");
  }
  for (auto [g, e, name] : {std::tuple<uint16_t, uint16_t, const char*>{0x0028, 0x0030, "PixelSpacing"},
                            {0x0018, 0x1164, "ImagerPixelSpacing"}}) {
    const auto* el = find(g, e);
    if (!el || el->undefined) continue;
    const std::string v = stripped(el->value);
    if (v.empty()) continue;
    std::istringstream parts(v);
    for (std::string part; std::getline(parts, part, '\\');) {
      part = stripped(part);
      double d = 0;
      const auto r = std::from_chars(part.data(), part.data() + part.size(), d);
      if (r.ec != std::errc() || r.ptr != part.data() + part.size() || !std::isfinite(d) || d <= 0)
        return fmt::format("DICOM {} ({:04x},{:04x}) is {}; a pixel spacing must be positive", name, g, e, v);
    }
  }
  const auto* pixels = find(0x7fe0, 0x0010);
  const auto* rows = find(0x0028, 0x0010);
  const auto* cols = find(0x0028, 0x0011);
  const auto* bits = find(0x0028, 0x0100);
  if (!pixels || pixels->undefined || !rows || !cols || !bits) return std::nullopt;  // encapsulated or no image
  int64_t frames = 1;
  if (const auto* f = find(0x0028, 0x0008)) {
    const std::string v = stripped(f->value);
    int64_t n = 0;
    if (!v.empty() && (!parseWhole(v, n) || n < 1))
      return fmt::format("DICOM NumberOfFrames (0028,0008) is {}; it must be a whole number of at least 1", v);
    if (n >= 1) frames = n;
  }
  const int64_t r = us(rows->value), c = us(cols->value), b = us(bits->value);
  const int64_t s = samples ? us(samples->value) : 1;
  if (b != 1 && b != 8 && b != 16 && b != 32 && b != 64)
    return fmt::format("DICOM BitsAllocated (0028,0100) is {}; lhvis reads 1, 8, 16, 32 or 64", b);
  const long double need =
      b == 1 ? std::ceil(static_cast<long double>(r) * c * frames * s / 8.0L) : static_cast<long double>(r) * c * frames * s * ((b + 7) / 8);
  if (need > static_cast<long double>(pixels->length))
    return fmt::format("DICOM Rows x Columns {}x{} of {} bits{} need {:.0f} bytes of pixel data, but its pixel data "
                       "element holds {}",
                       r, c, b, frames > 1 ? fmt::format(" in {} frames", frames) : "", static_cast<double>(need),
                       pixels->length);
  // Native pixel data holds exactly the image, padded to an even length (GDCM's raw decoder
  // asserts on any other length).
  if (static_cast<long double>(pixels->length) > need + 1)
    return fmt::format("DICOM Rows x Columns {}x{} of {} bits{} need {:.0f} bytes of pixel data, but its pixel data "
                       "element holds {} (more than the image)",
                       r, c, b, frames > 1 ? fmt::format(" in {} frames", frames) : "", static_cast<double>(need),
                       pixels->length);
  return std::nullopt;
}

}  // namespace lhvis::detail
