// ITK-backed readers. ITK types stay inside this file.
#include "io/itk_reader.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cctype>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <type_traits>
#include <vector>

#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageSeriesReader.h>
#include <itkMetaImageIO.h>
#include <itkNiftiImageIO.h>
#include <itkNrrdImageIO.h>

#include "io/compress.hpp"
#include "io/read_checks.hpp"
#include "io/volume_io.hpp"

namespace lhvis::detail {
namespace fs = std::filesystem;
namespace {

// ITK exception texts span several lines and name ITK source files; keep one useful line. NRRD
// errors carry teem's trace ("[nrrd] function: message", innermost last): its last line says
// what is wrong. Other ITK texts start "itk::ERROR: ClassName(0x...): ", which says nothing to a user.
std::string cleanItkMessage(const itk::ExceptionObject& e) {
  std::istringstream in(e.GetDescription());
  std::string line, first, innermost;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.empty()) continue;
    if (first.empty()) first = line;
    if (line.starts_with("[nrrd] ")) {
      const auto colon = line.find(": ");
      if (colon != std::string::npos && colon + 2 < line.size()) innermost = line.substr(colon + 2);
    }
  }
  if (!innermost.empty()) return "cannot read the NRRD file: " + innermost;
  for (const char* prefix : {"itk::ERROR: ", "ITK ERROR: "}) {
    if (!first.starts_with(prefix)) continue;
    first.erase(0, std::strlen(prefix));
    const auto close = first.find("): ");
    if (close != std::string::npos && first.find('(') < close) first.erase(0, close + 3);
  }
  if (first.empty()) first = "ITK could not read the file";
  return first;
}

// ITK's warnings (for instance "No Series were found" from the DICOM series scanner) go to stderr
// as several lines; every problem that matters becomes an InputError instead.
void silenceItkWarnings() {
  static std::once_flag once;
  std::call_once(once, [] { itk::Object::GlobalWarningDisplayOff(); });
}

std::string lowerExtension(const fs::path& p) {
  std::string name = p.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (name.ends_with(".nii.gz")) return ".nii.gz";
  const auto dot = name.rfind('.');
  return dot == std::string::npos ? "" : name.substr(dot);
}

itk::ImageIOBase::Pointer pickImageIO(const fs::path& path) {
  std::vector<itk::ImageIOBase::Pointer> candidates = {itk::NrrdImageIO::New().GetPointer(),
                                                       itk::MetaImageIO::New().GetPointer(),
                                                       itk::NiftiImageIO::New().GetPointer(),
                                                       itk::GDCMImageIO::New().GetPointer()};
  for (auto& io : candidates)
    if (io->CanReadFile(path.c_str())) return io;
  const std::string ext = lowerExtension(path);
  if (ext == ".nrrd" || ext == ".nhdr") throw InputError(path, "is not a valid NRRD file (bad or missing NRRD header)");
  if (ext == ".mha" || ext == ".mhd") throw InputError(path, "is not a valid MetaImage file (bad header)");
  if (ext == ".nii" || ext == ".nii.gz" || ext == ".hdr") throw InputError(path, "is not a valid NIfTI file (bad header)");
  if (ext == ".dcm") throw InputError(path, "is not a valid DICOM file");
  if (ext == ".raw" || ext == ".bin" || ext == ".dat" || ext == ".vol")
    throw InputError(path, "is headerless raw data: give its layout with --raw DIMS:TYPE[:little|big], e.g. --raw 256x256x128:uint8");
  throw InputError(path,
                   "unknown format (lhvis reads NRRD .nrrd/.nhdr, MetaImage .mha/.mhd, NIfTI .nii/.nii.gz, DICOM folders, "
                   "and headerless raw with --raw)");
}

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

// lhvis' names for ITK's component types (the ones users know from NRRD and numpy).
std::string typeName(itk::IOComponentEnum c) {
  using E = itk::IOComponentEnum;
  switch (c) {
    case E::UCHAR: return "uint8";
    case E::CHAR: return "int8";
    case E::USHORT: return "uint16";
    case E::SHORT: return "int16";
    case E::UINT: return "uint32";
    case E::INT: return "int32";
    case E::ULONG: return sizeof(long) == 8 ? "uint64" : "uint32";
    case E::LONG: return sizeof(long) == 8 ? "int64" : "int32";
    case E::ULONGLONG: return "uint64";
    case E::LONGLONG: return "int64";
    case E::FLOAT: return "float32";
    case E::DOUBLE: return "float64";
    default: return itk::ImageIOBase::GetComponentTypeAsString(c);
  }
}

// NRRD header fields ITK would reject with teem's multi-line trace, or accept although lhvis
// cannot use them: checked first, with lhvis' own messages.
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

// Where a file's voxel payload lies, and how much there is of it.
struct Payload {
  fs::path file;            // the file that holds the data
  bool attached = true;     // file is the header file itself
  uint64_t offset = 0;      // where the data starts in it
  uint64_t available = 0;   // bytes from offset to the end of the file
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
    throw InputError(path, fmt::format("{}, but {} ({} bytes) cannot hold that much (deflate compresses at most {}:1)", claim,
                                       data, p.available, kMaxDeflateRatio));
  const InflateResult r = inflateFile(p.file, p.offset, need);
  if (r.end == InflateResult::End::Limit) return;
  const uint64_t got = r.bytes - std::min(r.bytes, skip);
  switch (r.end) {
    case InflateResult::End::Truncated:
      throw InputError(path, fmt::format("{}, but {} ends after {} bytes (truncated file)", claim, data, got));
    case InflateResult::End::Corrupt:
      throw InputError(path, fmt::format("{}, but {} is corrupt after {} bytes", claim, data, got));
    default: throw InputError(path, fmt::format("{}, but {} holds only {} bytes", claim, data, got));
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
      const std::string name = trim(header.substr(line + 1, next == std::string::npos ? std::string::npos : next - line - 1));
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
  if (compressed ? total * kMaxDeflateRatio < static_cast<long double>(claimed) : total < static_cast<long double>(claimed))
    throw InputError(path, fmt::format("{}, but its {} data files hold only {:.0f} bytes{}", claim, files.size(),
                                       static_cast<double>(total), compressed ? " of compressed data" : ""));
}

void checkNrrdPayload(const fs::path& path, uint64_t claimed, const std::string& claim) {
  const std::string header = readHeaderText(path);
  const std::string enc = headerField(header, "encoding", ':');
  // ITK 5.2's NrrdIO has no bzip2 (it says so only after allocating the claimed size).
  if (enc == "bzip2" || enc == "bz2")
    throw InputError(path, "bzip2-encoded NRRD is not supported (ITK's NRRD reader lacks bzip2); re-encode it as raw or gzip");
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
      throw InputError(path, fmt::format("header says CompressedDataSize = {}, but {} holds only {} bytes{} (truncated file)",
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
      if constexpr (sizeof(v) == 2) v = static_cast<std::remove_reference_t<decltype(v)>>(__builtin_bswap16(static_cast<uint16_t>(v)));
      else if constexpr (sizeof(v) == 4) v = static_cast<std::remove_reference_t<decltype(v)>>(__builtin_bswap32(static_cast<uint32_t>(v)));
      else v = static_cast<std::remove_reference_t<decltype(v)>>(__builtin_bswap64(static_cast<uint64_t>(v)));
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
    case 2: type = "uint8"; break;
    case 4: type = "int16"; break;
    case 8: type = "int32"; break;
    case 16: type = "float32"; break;
    case 64: type = "float64"; break;
    case 256: type = "int8"; break;
    case 512: type = "uint16"; break;
    case 768: type = "uint32"; break;
    case 1024: type = "int64"; break;
    case 1280: type = "uint64"; break;
    default: type = fmt::format("{}-bit", bitpix);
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

// Throws InputError unless the file holds the payload its header claims: checked before the
// volume is allocated, and because ITK's MetaImage and NIfTI readers accept short data silently.
void checkPayload(const fs::path& path, const itk::ImageIOBase& io, const Dims& dims, uint64_t claimed) {
  const std::string name = io.GetNameOfClass();
  const std::string claim =
      fmt::format("header claims {} {} = {} bytes", dimsText(dims), typeName(io.GetComponentType()), claimed);
  if (name == "NrrdImageIO") checkNrrdPayload(path, claimed, claim);
  else if (name == "MetaImageIO") checkMetaImagePayload(path, claimed, claim);
  else if (name == "NiftiImageIO") checkNiftiPayload(path);
}

std::optional<VoxelType> mapComponent(itk::IOComponentEnum c) {
  using E = itk::IOComponentEnum;
  switch (c) {
    case E::UCHAR: return VoxelType::UInt8;
    case E::CHAR: return VoxelType::Int8;
    case E::USHORT: return VoxelType::UInt16;
    case E::SHORT: return VoxelType::Int16;
    case E::UINT: return VoxelType::UInt32;
    case E::INT: return VoxelType::Int32;
    case E::FLOAT: return VoxelType::Float32;
    case E::LONG: return sizeof(long) == 4 ? std::optional(VoxelType::Int32) : std::nullopt;
    case E::ULONG: return sizeof(long) == 4 ? std::optional(VoxelType::UInt32) : std::nullopt;
    default: return std::nullopt;
  }
}

Geometry geometryFromIO(const fs::path& path, const itk::ImageIOBase& io) {
  Geometry g;
  const unsigned nd = io.GetNumberOfDimensions();
  int64_t d[3] = {1, 1, 1};
  for (unsigned i = 0; i < std::min(nd, 3u); ++i) d[i] = static_cast<int64_t>(io.GetDimensions(i));
  g.dims = {d[0], d[1], d[2]};
  for (unsigned i = 0; i < std::min(nd, 3u); ++i) {
    g.spacing[static_cast<int>(i)] = io.GetSpacing(i);
    g.origin[static_cast<int>(i)] = io.GetOrigin(i);
    const auto dir = io.GetDirection(i);
    Vec3d col{0, 0, 0};
    for (unsigned r = 0; r < std::min<std::size_t>(dir.size(), 3); ++r) col[static_cast<int>(r)] = dir[r];
    g.direction.setColumn(static_cast<int>(i), col);
  }
  checkSpacing(path, g.spacing);
  return g;
}

}  // namespace

Volume readWithItk(const fs::path& path, ReadReport& report) {
  silenceItkWarnings();
  try {
    itk::ImageIOBase::Pointer io = pickImageIO(path);
    if (std::string(io->GetNameOfClass()) == "NrrdImageIO") checkNrrdHeader(path);
    io->SetFileName(path.string());
    io->ReadImageInformation();
    {
      const std::string cls = io->GetNameOfClass();
      report.format = cls == "NrrdImageIO" ? "NRRD" : cls == "MetaImageIO" ? "MetaImage" : cls == "NiftiImageIO" ? "NIfTI" : "DICOM";
    }
    const unsigned nd = io->GetNumberOfDimensions();
    if (nd < 3) {
      throw InputError(path, fmt::format("is a {}D image; lhvis needs a 3D volume", nd));
    }
    for (unsigned i = 3; i < nd; ++i)
      if (io->GetDimensions(i) > 1)
        throw InputError(path, fmt::format("is a {}D image with {} volumes; lhvis reads one 3D volume", nd, io->GetDimensions(i)));
    if (io->GetNumberOfComponents() != 1)
      throw InputError(path, fmt::format("has {} values per voxel (colour or vector data); lhvis needs one scalar per voxel",
                                         io->GetNumberOfComponents()));
    const auto comp = io->GetComponentType();
    const bool isDouble = comp == itk::IOComponentEnum::DOUBLE;
    const auto type = isDouble ? std::optional(VoxelType::Float32) : mapComponent(comp);
    if (!type)
      throw InputError(path, fmt::format("unsupported voxel type {} (supported: uint8 int8 uint16 int16 uint32 int32 float32, "
                                         "float64 is converted to float32)",
                                         typeName(comp)));
    Geometry g;
    {
      const unsigned n = std::min(nd, 3u);
      int64_t d[3] = {1, 1, 1};
      for (unsigned i = 0; i < n; ++i) d[i] = static_cast<int64_t>(io->GetDimensions(i));
      checkDims(path, Dims{d[0], d[1], d[2]}, isDouble ? VoxelType::Float32 : *type);
      if (isDouble) checkDims(path, Dims{d[0] * 2, d[1], d[2]}, VoxelType::Float32);
      g = geometryFromIO(path, *io);
    }
    const uint64_t claimed = static_cast<uint64_t>(g.dims.count()) * io->GetComponentSize();
    checkPayload(path, *io, g.dims, claimed);
    itk::ImageIORegion region(nd);
    for (unsigned i = 0; i < nd; ++i) {
      region.SetIndex(i, 0);
      region.SetSize(i, io->GetDimensions(i));
    }
    io->SetIORegion(region);
    Volume v(g, *type);
    if (isDouble) {
      report.notes.push_back("float64 voxels converted to float32");
      std::vector<double> tmp(static_cast<std::size_t>(g.dims.count()));
      io->Read(tmp.data());
      float* d = v.data<float>();
      for (std::size_t i = 0; i < tmp.size(); ++i) d[i] = static_cast<float>(tmp[i]);
    } else {
      io->Read(v.mutableBytes());
    }
    checkFinite(path, v);
    return v;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path, cleanItkMessage(e));
  }
}

}  // namespace lhvis::detail

namespace lhvis {

VectorVolume readVectorVolume(const std::filesystem::path& path, int components) {
  namespace fs = std::filesystem;
  using namespace detail;
  silenceItkWarnings();
  try {
    if (!fs::exists(path)) throw InputError(path, "no such file");
    itk::ImageIOBase::Pointer io = pickImageIO(path);
    io->SetFileName(path.string());
    io->ReadImageInformation();
    if (io->GetNumberOfDimensions() != 3)
      throw InputError(path, fmt::format("is {}D; expected a 3D grid of {}-value voxels", io->GetNumberOfDimensions(), components));
    if (static_cast<int>(io->GetNumberOfComponents()) != components)
      throw InputError(path, fmt::format("has {} values per voxel; expected {}", io->GetNumberOfComponents(), components));
    if (io->GetComponentType() != itk::IOComponentEnum::FLOAT)
      throw InputError(path, fmt::format("holds {} values; expected float32", itk::ImageIOBase::GetComponentTypeAsString(io->GetComponentType())));
    VectorVolume out;
    out.geometry = geometryFromIO(path, *io);
    out.components = components;
    checkDims(path, Dims{out.geometry.dims.x * components, out.geometry.dims.y, out.geometry.dims.z}, VoxelType::Float32);
    const uint64_t claimed = static_cast<uint64_t>(out.geometry.dims.count()) * components * sizeof(float);
    checkPayload(path, *io, out.geometry.dims, claimed);
    itk::ImageIORegion region(3);
    for (unsigned i = 0; i < 3; ++i) {
      region.SetIndex(i, 0);
      region.SetSize(i, io->GetDimensions(i));
    }
    io->SetIORegion(region);
    out.data.resize(static_cast<std::size_t>(out.geometry.dims.count()) * components);
    io->Read(out.data.data());
    for (float f : out.data)
      if (!std::isfinite(f)) throw InputError(path, "holds NaN or infinite values");
    return out;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path, cleanItkMessage(e));
  }
}

}  // namespace lhvis

namespace lhvis::detail {

namespace {
template <class T>
Volume readSeriesTyped(const fs::path& folder, const std::vector<std::string>& files, itk::GDCMImageIO* io, VoxelType type) {
  using ImageType = itk::Image<T, 3>;
  auto reader = itk::ImageSeriesReader<ImageType>::New();
  reader->SetImageIO(io);
  reader->SetFileNames(files);
  reader->Update();
  ImageType* img = reader->GetOutput();
  const auto size = img->GetLargestPossibleRegion().GetSize();
  Geometry g;
  g.dims = {static_cast<int64_t>(size[0]), static_cast<int64_t>(size[1]), static_cast<int64_t>(size[2])};
  for (int i = 0; i < 3; ++i) {
    g.spacing[i] = img->GetSpacing()[static_cast<unsigned>(i)];
    g.origin[i] = img->GetOrigin()[static_cast<unsigned>(i)];
    for (int r = 0; r < 3; ++r) g.direction.m[r][i] = img->GetDirection()[static_cast<unsigned>(r)][static_cast<unsigned>(i)];
  }
  checkSpacing(folder, g.spacing);
  Volume v(g, type);
  std::memcpy(v.mutableBytes(), img->GetBufferPointer(), v.byteSize());
  return v;
}
}  // namespace

Volume readDicomSeries(const fs::path& folder, const std::string& seriesUid) {
  silenceItkWarnings();
  try {
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetUseSeriesDetails(true);
    names->SetDirectory(folder.string());
    const auto& uids = names->GetSeriesUIDs();
    if (uids.empty()) throw InputError(folder, "holds no DICOM images");
    std::string uid;
    if (!seriesUid.empty()) {
      // The scanner's ids are the SeriesInstanceUID with details appended ("<uid>.<more>"): take an
      // exact id, else the one id that continues the given UID at a component boundary. A plain
      // starts_with would let "1.2.3.1" pick "1.2.3.12..." as well.
      std::vector<std::string> matches;
      for (const auto& u : uids) {
        if (u == seriesUid) {
          matches = {u};
          break;
        }
        if (u.starts_with(seriesUid) && u[seriesUid.size()] == '.') matches.push_back(u);
      }
      if (matches.empty()) throw InputError(folder, "holds no DICOM series " + seriesUid);
      if (matches.size() > 1) {
        std::string list;
        for (const auto& u : matches) list += (list.empty() ? "" : ", ") + u;
        throw InputError(folder, fmt::format("--series {} matches {} DICOM series ({}); give the whole UID", seriesUid,
                                             matches.size(), list));
      }
      uid = matches.front();
    } else if (uids.size() > 1) {
      std::string list;
      for (const auto& u : uids) list += (list.empty() ? "" : ", ") + u;
      throw InputError(folder, fmt::format("holds {} DICOM series ({}); pick one with --series UID", uids.size(), list));
    } else {
      uid = uids.front();
    }
    const auto files = names->GetFileNames(uid);
    if (files.empty()) throw InputError(folder, "holds no DICOM images");
    auto io = itk::GDCMImageIO::New();
    io->SetFileName(files.front());
    io->ReadImageInformation();
    if (io->GetNumberOfComponents() != 1)
      throw InputError(folder, fmt::format("DICOM series has {} values per pixel (colour); lhvis needs one scalar",
                                           io->GetNumberOfComponents()));
    const auto comp = io->GetComponentType();
    const auto type = comp == itk::IOComponentEnum::DOUBLE ? std::optional(VoxelType::Float32) : mapComponent(comp);
    if (!type)
      throw InputError(folder, fmt::format("unsupported DICOM pixel type {}", typeName(comp)));
    const Dims dims{static_cast<int64_t>(io->GetDimensions(0)), static_cast<int64_t>(io->GetDimensions(1)),
                    static_cast<int64_t>(files.size())};
    checkDims(folder, dims, *type);
    Volume v = dispatchVoxelType(*type, [&](auto t) {
      using T = decltype(t);
      return readSeriesTyped<T>(folder, files, io.GetPointer(), *type);
    });
    checkFinite(folder, v);
    return v;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(folder, cleanItkMessage(e));
  }
}

}  // namespace lhvis::detail
