#pragma once
// Checks of NRRD, MetaImage and NIfTI headers against their files (header_checks.cpp), and the
// DICOM element walk (dicom_checks.cpp), run before ITK reads anything (private to io/). They include no ITK: the ITK adapter (itk_reader.cpp) passes what ITK's ImageIO
// made of the header.
#include <charconv>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "core/volume.hpp"

namespace lhvis::detail {

// Whether s is exactly one number of type T (std::from_chars: no sign for unsigned, no spaces).
template <class T>
bool parseWhole(const std::string& s, T& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

// The formats whose headers are checked here (ITK reads DICOM, Other, without these checks).
enum class HeaderFormat { Nrrd, MetaImage, Nifti, Other };

// The file name's extension in lower case, with the dot; ".nii.gz" is one extension. Empty when the
// name has no dot.
std::string lowerExtension(const std::filesystem::path& p);

// NRRD header fields ITK would reject with teem's multi-line trace, or accept although lhvis
// cannot use them: sizes below 1, spacings that are not positive (nan, for an axis without one,
// is allowed), a single data file that does not exist. Throws InputError naming the file.
void checkNrrdHeader(const std::filesystem::path& path);

// Throws InputError unless the file (or its data files) can hold the payload its header claims:
// `claimed` bytes, dims voxels of the type named typeName in the message (NIfTI: the sizes of its
// own header, since ITK reports rescaled files as float32). Refuses bzip2-encoded NRRD, which ITK's
// NRRD reader cannot decode. Run before the volume is allocated, and because ITK's MetaImage and
// NIfTI readers accept short data silently; layouts it cannot judge (NRRD line skips, data at the
// end of the file) are left to ITK. Nothing for HeaderFormat::Other.
void checkPayload(const std::filesystem::path& path, HeaderFormat format, const Dims& dims, std::string_view typeName,
                  uint64_t claimed);

// Where a NRRD's payload lies when it is one gzip stream read from its start (attached, or one data
// file; no byte or line skip): what a reader may inflate itself. nullopt for any other layout.
struct GzipPayload {
  std::filesystem::path file;
  uint64_t offset = 0;
};
std::optional<GzipPayload> nrrdGzipPayload(const std::filesystem::path& path);

// Where a NRRD's or MetaImage's voxels lie when a reader can take them from one place itself: one
// file, from one offset, stored raw or as one deflate stream (slab reading, io/slab_source.hpp).
struct PayloadLocation {
  enum class Encoding { Raw, Gzip, Zlib };  // Zlib: a MetaImage's compressed data (zlib framing)
  std::filesystem::path file;               // the header file itself when the data are attached
  uint64_t offset = 0;                      // where the data start in file
  Encoding encoding = Encoding::Raw;
  std::optional<uint64_t> compressedBytes;  // a MetaImage's CompressedDataSize
};
// The payload's location, read from the header as the checks above read it, or nullopt with *why
// saying what stands in the way (an encoding other than raw and gzip, byte or line skips, several
// data files, MetaImage data at the end of the file or in text, a header longer than 64 KiB).
// Expects a header that passed checkHeaderBeforeItk and checkPayload.
std::optional<PayloadLocation> payloadLocation(const std::filesystem::path& path, HeaderFormat format,
                                               std::string* why);

// Throws InputError(subject, ...) unless file is a regular file (a FIFO, device or socket would
// block or never end in open() or read()): role names it ("is", "its data file X").
void requireRegularFile(const std::filesystem::path& subject, const std::filesystem::path& file);

// The header checks that must run before ITK parses the header at all, because ITK (teem,
// MetaIO, niftilib) would crash, hang or silently change a field: NRRD sizes and data file
// patterns, MetaImage NDims/DimSize/HeaderSize/compression keys (no key twice), NIfTI sizeof_hdr,
// dim, datatype/bitpix and pixdim. Throws InputError naming the file and the field as written.
void checkHeaderBeforeItk(const std::filesystem::path& path, HeaderFormat format);

// Whether the file starts with a DICOM preamble (128 bytes, then "DICM").
bool hasDicomPreamble(const std::filesystem::path& path);
// What is wrong with a DICOM file before GDCM parses it (GDCM asserts on a stream that ends
// early and decodes past the end of a short pixel data element): every element's length must fit
// in the file, Rows x Columns x BitsAllocated/8 x SamplesPerPixel x NumberOfFrames must fit in
// the pixel data element, one sample per pixel, positive pixel spacing. nullopt when nothing is.
// undefinedLength (may be empty) judges each top-level element of undefined length other than the
// pixel data (a sequence, structurally): the reader asks GDCM's dictionary whether the tag may be
// one (GDCM asserts when an attribute its dictionary types as a string holds a sequence).
using DicomTagCheck = std::function<std::optional<std::string>(uint16_t group, uint16_t element)>;
std::optional<std::string> dicomFileProblem(const std::filesystem::path& path, const DicomTagCheck& undefinedLength = {});

}  // namespace lhvis::detail
