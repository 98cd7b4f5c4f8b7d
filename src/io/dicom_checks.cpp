// The DICOM element walk that runs before GDCM parses a file (GDCM asserts, or decodes past a
// short pixel data element, on files a hostile or broken writer makes): docs/reliability.md,
// "Fuzzing". No GDCM here: the reader (itk_reader.cpp) passes its dictionary in as a callback.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <tuple>
#include <vector>

#include <fmt/format.h>

#include "io/header_checks.hpp"

namespace lhvis::detail {
namespace fs = std::filesystem;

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
