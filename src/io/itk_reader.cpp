// ITK-backed readers: the only file that includes ITK, and ITK types stay inside it. The checks of
// a header's claims that run before ITK reads the data are in header_checks.cpp.
#include "io/itk_reader.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <exception>
#include <iostream>
#include <mutex>
#include <sstream>
#include <vector>

#include <sys/mman.h>
#include <unistd.h>

#include <gdcmDirectory.h>
#include <gdcmDict.h>
#include <gdcmDicts.h>
#include <gdcmGlobal.h>
#include <gdcmTrace.h>
#include <gdcmImageReader.h>
#include <gdcmSerieHelper.h>
#include <itkGDCMImageIO.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkMath.h>
#include <itkMetaDataObject.h>
#include <itkMetaImageIO.h>
#include <itkNiftiImageIO.h>
#include <itkNrrdImageIO.h>

#include "core/parallel.hpp"
#include "core/progress.hpp"
#include "io/compress.hpp"
#include "io/header_checks.hpp"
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
  std::call_once(once, [] {
    itk::Object::GlobalWarningDisplayOff();
    // GDCM's warnings and errors go to its trace stream: to nowhere.
    static std::ostringstream gdcmTrace;
    gdcm::Trace::SetStream(gdcmTrace);
    gdcm::Trace::SetDebug(false);
    gdcm::Trace::SetWarning(false);
    gdcm::Trace::SetError(false);
  });
}

// What MetaIO and niftilib print straight to stderr (std::cerr, fprintf) while ITK calls them:
// file descriptor 2 goes to a memory file for the capture's lifetime, and the text is kept so
// that a failure can fold its useful part into the one InputError line. Not used around a stage
// that draws progress.
class StderrCapture {
 public:
  explicit StderrCapture(std::string& text) : text_(text) {
    std::fflush(stderr);
    std::cerr.flush();
    fd_ = ::memfd_create("lhvis-library-stderr", MFD_CLOEXEC);
    if (fd_ < 0) return;
    saved_ = ::dup(2);
    if (saved_ < 0 || ::dup2(fd_, 2) < 0) {
      if (saved_ >= 0) ::close(saved_);
      ::close(fd_);
      fd_ = saved_ = -1;
    }
  }
  StderrCapture(const StderrCapture&) = delete;
  StderrCapture& operator=(const StderrCapture&) = delete;
  ~StderrCapture() {
    if (fd_ < 0) return;
    std::fflush(stderr);
    std::cerr.flush();
    ::dup2(saved_, 2);
    ::close(saved_);
    char buf[4096];
    ::lseek(fd_, 0, SEEK_SET);
    for (ssize_t n; text_.size() < (1 << 16) && (n = ::read(fd_, buf, sizeof buf)) > 0;)
      text_.append(buf, static_cast<std::size_t>(n));
    ::close(fd_);
  }

 private:
  std::string& text_;
  int fd_ = -1, saved_ = -1;
};

// The last line of captured library text that says something, without niftilib's "** ERROR"
// decoration, cut to 200 characters; empty when there is none.
std::string libraryLine(const std::string& text) {
  std::istringstream in(text);
  std::string line, last;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    std::size_t b = 0;
    while (b < line.size() && (line[b] == '*' || line[b] == ' ' || line[b] == '-')) ++b;
    line.erase(0, b);
    if (line.starts_with("ERROR")) line.erase(0, 5);
    while (!line.empty() && (line.front() == ':' || line.front() == ' ')) line.erase(0, 1);
    if (!line.empty()) last = line;
  }
  if (last.size() > 200) last = last.substr(0, 200) + "...";
  return last;
}

// ITK's message with what the library printed (when it adds anything).
std::string withLibraryText(std::string message, const std::string& captured) {
  const std::string lib = libraryLine(captured);
  if (!lib.empty() && message.find(lib) == std::string::npos) message += " (" + lib + ")";
  return message;
}

// GDCM's dictionary on a top-level element of undefined length: a problem unless the tag may be a
// sequence (SQ), or is one GDCM does not know or stores as bytes (UN, OB, OW).
std::optional<std::string> sequenceAllowed(uint16_t group, uint16_t element) {
  const gdcm::Dicts& dicts = gdcm::Global::GetInstance().GetDicts();
  const gdcm::DictEntry& entry = dicts.GetDictEntry(gdcm::Tag(group, element));
  const gdcm::VR vr = entry.GetVR();
  if (vr == gdcm::VR::INVALID || vr == gdcm::VR::UN || (vr & gdcm::VR::SQ) || (vr & gdcm::VR::OB) || (vr & gdcm::VR::OW))
    return std::nullopt;
  return fmt::format("holds DICOM element ({:04x},{:04x}) as a sequence of undefined length, which must be {}", group,
                     element, gdcm::VR::GetVRString(vr));
}

itk::ImageIOBase::Pointer pickImageIO(const fs::path& path) {
  std::vector<itk::ImageIOBase::Pointer> candidates = {
      itk::NrrdImageIO::New().GetPointer(), itk::MetaImageIO::New().GetPointer(), itk::NiftiImageIO::New().GetPointer(),
      itk::GDCMImageIO::New().GetPointer()};
  for (auto& io : candidates) {
    // GDCM asserts on (and decodes past) files that end early or lie about their pixel data: a
    // file with a DICOM preamble is checked before GDCM parses it.
    // GDCM sees only files with the preamble that pass the walk: without one (ACR-NEMA, a raw data
    // set, or no DICOM at all) it is not asked, since on malformed bytes it aborts the process.
    if (std::string(io->GetNameOfClass()) == "GDCMImageIO") {
      if (!hasDicomPreamble(path)) continue;
      if (auto problem = dicomFileProblem(path, sequenceAllowed)) throw InputError(path, *problem);
    }
    if (io->CanReadFile(path.c_str())) return io;
  }
  const std::string ext = lowerExtension(path);
  if (ext == ".nrrd" || ext == ".nhdr") throw InputError(path, "is not a valid NRRD file (bad or missing NRRD header)");
  if (ext == ".mha" || ext == ".mhd") throw InputError(path, "is not a valid MetaImage file (bad header)");
  if (ext == ".nii" || ext == ".nii.gz" || ext == ".hdr")
    throw InputError(path, "is not a valid NIfTI file (bad header)");
  if (ext == ".dcm") throw InputError(path, "is not a valid DICOM file");
  if (ext == ".raw" || ext == ".bin" || ext == ".dat" || ext == ".vol")
    throw InputError(
        path,
        "is headerless raw data: give its layout with --raw DIMS:TYPE[:little|big], e.g. --raw 256x256x128:uint8");
  throw InputError(
      path,
      "unknown format (lhvis reads NRRD .nrrd/.nhdr, MetaImage .mha/.mhd, NIfTI .nii/.nii.gz, DICOM folders, "
      "and headerless raw with --raw)");
}

// lhvis' names for ITK's component types (the ones users know from NRRD and numpy).
std::string typeName(itk::IOComponentEnum c) {
  using E = itk::IOComponentEnum;
  switch (c) {
    case E::UCHAR:
      return "uint8";
    case E::CHAR:
      return "int8";
    case E::USHORT:
      return "uint16";
    case E::SHORT:
      return "int16";
    case E::UINT:
      return "uint32";
    case E::INT:
      return "int32";
    case E::ULONG:
      return sizeof(long) == 8 ? "uint64" : "uint32";
    case E::LONG:
      return sizeof(long) == 8 ? "int64" : "int32";
    case E::ULONGLONG:
      return "uint64";
    case E::LONGLONG:
      return "int64";
    case E::FLOAT:
      return "float32";
    case E::DOUBLE:
      return "float64";
    default:
      return itk::ImageIOBase::GetComponentTypeAsString(c);
  }
}

// Which of the header checks apply to the file ITK's ImageIO opened.
HeaderFormat headerFormat(const itk::ImageIOBase& io) {
  const std::string name = io.GetNameOfClass();
  if (name == "NrrdImageIO") return HeaderFormat::Nrrd;
  if (name == "MetaImageIO") return HeaderFormat::MetaImage;
  if (name == "NiftiImageIO") return HeaderFormat::Nifti;
  return HeaderFormat::Other;
}

std::optional<VoxelType> mapComponent(itk::IOComponentEnum c) {
  using E = itk::IOComponentEnum;
  switch (c) {
    case E::UCHAR:
      return VoxelType::UInt8;
    case E::CHAR:
      return VoxelType::Int8;
    case E::USHORT:
      return VoxelType::UInt16;
    case E::SHORT:
      return VoxelType::Int16;
    case E::UINT:
      return VoxelType::UInt32;
    case E::INT:
      return VoxelType::Int32;
    case E::FLOAT:
      return VoxelType::Float32;
    case E::LONG:
      return sizeof(long) == 4 ? std::optional(VoxelType::Int32) : std::nullopt;
    case E::ULONG:
      return sizeof(long) == 4 ? std::optional(VoxelType::UInt32) : std::nullopt;
    default:
      return std::nullopt;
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

namespace {

// A gzip NRRD's payload inflated straight into the volume with ISA-L instead of through teem's
// zlib (0.45 -> 0.15 s for a 150 MiB CT), when nothing but inflating stands between the file and
// the voxels: one stream, native (little-endian) byte order, no type conversion. The bytes are
// the same whoever inflates them; anything unusual (or a stream ISA-L rejects) goes to ITK, whose
// error then names the problem.
bool readGzipNrrdDirectly(const fs::path& path, const itk::ImageIOBase& io, Volume& v, const TaskContext& ctx) {
  if (headerFormat(io) != HeaderFormat::Nrrd) return false;
  if (io.GetComponentSize() > 1 && io.GetByteOrder() != itk::IOByteOrderEnum::LittleEndian) return false;
  if (static_cast<std::size_t>(io.GetComponentSize()) != voxelSize(v.type())) return false;
  const auto payload = nrrdGzipPayload(path);
  if (!payload) return false;
  std::error_code ec;
  const uint64_t size = fs::file_size(payload->file, ec);
  const uint64_t compressed = ec || size < payload->offset ? 0 : size - payload->offset;
  ProgressStage stage(ctx, "read", std::max<uint64_t>(1, (compressed + kInflateChunkBytes - 1) / kInflateChunkBytes));
  const bool ok = inflateGzipInto(payload->file, payload->offset, v.mutableBytes(), v.byteSize(), [&] {
    stage.advance(1);  // throws CancelledError when cancelled
  });
  if (ok) stage.finish();
  return ok;
}

}  // namespace

namespace {

// What readWithItk and probeVolume know once the header is read and checked.
struct CheckedHeader {
  itk::ImageIOBase::Pointer io;
  Geometry geometry;
  VoxelType type = VoxelType::UInt8;  // what the volume holds (float64 files: float32)
  bool isDouble = false;              // the file holds float64 voxels
};

// A regular file's ImageIO with its header read: the header checks that must run before ITK,
// then ReadImageInformation; ITK's messages go to libraryText.
itk::ImageIOBase::Pointer openImageIO(const fs::path& path, std::string& libraryText) {
  requireRegularFile(path, path);
  itk::ImageIOBase::Pointer io;
  {
    StderrCapture capture(libraryText);
    io = pickImageIO(path);
  }
  checkHeaderBeforeItk(path, headerFormat(*io));
  io->SetFileName(path.string());
  {
    StderrCapture capture(libraryText);
    io->ReadImageInformation();
  }
  return io;
}

// Every check readWithItk makes before it reads the voxels, in its order: the header checks before
// ITK, ITK's ImageIO's ReadImageInformation, 3D and one component, a supported type, the
// dimensions (against memory when boundByMemory), spacing and the payload's size. Fills
// report.format. ITK's messages go to libraryText.
CheckedHeader readCheckedHeader(const fs::path& path, ReadReport& report, std::string& libraryText,
                                bool boundByMemory) {
  CheckedHeader h;
  h.io = openImageIO(path, libraryText);
  itk::ImageIOBase::Pointer& io = h.io;
  {
    const std::string cls = io->GetNameOfClass();
    report.format = cls == "NrrdImageIO"    ? "NRRD"
                    : cls == "MetaImageIO"  ? "MetaImage"
                    : cls == "NiftiImageIO" ? "NIfTI"
                                            : "DICOM";
  }
  const unsigned nd = io->GetNumberOfDimensions();
  if (nd < 3) {
    throw InputError(path, fmt::format("is a {}D image; lhvis needs a 3D volume", nd));
  }
  for (unsigned i = 3; i < nd; ++i)
    if (io->GetDimensions(i) > 1)
      throw InputError(
          path, fmt::format("is a {}D image with {} volumes; lhvis reads one 3D volume", nd, io->GetDimensions(i)));
  if (io->GetNumberOfComponents() != 1)
    throw InputError(path,
                     fmt::format("has {} values per voxel (colour or vector data); lhvis needs one scalar per voxel",
                                 io->GetNumberOfComponents()));
  const auto comp = io->GetComponentType();
  const bool isDouble = h.isDouble = comp == itk::IOComponentEnum::DOUBLE;
  const auto type = isDouble ? std::optional(VoxelType::Float32) : mapComponent(comp);
  if (!type)
    throw InputError(path,
                     fmt::format("unsupported voxel type {} (supported: uint8 int8 uint16 int16 uint32 int32 float32, "
                                 "float64 is converted to float32)",
                                 typeName(comp)));
  Geometry& g = h.geometry;
  {
    const unsigned n = std::min(nd, 3u);
    int64_t d[3] = {1, 1, 1};
    for (unsigned i = 0; i < n; ++i) d[i] = static_cast<int64_t>(io->GetDimensions(i));
    checkDims(path, Dims{d[0], d[1], d[2]}, isDouble ? VoxelType::Float32 : *type, boundByMemory);
    if (isDouble) checkDims(path, Dims{d[0] * 2, d[1], d[2]}, VoxelType::Float32, boundByMemory);
    g = geometryFromIO(path, *io);
  }
  const uint64_t claimed = static_cast<uint64_t>(g.dims.count()) * io->GetComponentSize();
  checkPayload(path, headerFormat(*io), g.dims, typeName(io->GetComponentType()), claimed);
  h.type = *type;
  return h;
}

}  // namespace

Volume readWithItk(const fs::path& path, ReadReport& report, const TaskContext& ctx) {
  silenceItkWarnings();
  std::string libraryText;
  try {
    CheckedHeader h = readCheckedHeader(path, report, libraryText, true);
    itk::ImageIOBase::Pointer& io = h.io;
    const Geometry& g = h.geometry;
    const auto type = std::optional(h.type);
    const bool isDouble = h.isDouble;
    const unsigned nd = io->GetNumberOfDimensions();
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
      StderrCapture capture(libraryText);
      io->Read(tmp.data());
      float* d = v.data<float>();
      for (std::size_t i = 0; i < tmp.size(); ++i) d[i] = static_cast<float>(tmp[i]);
    } else if (!readGzipNrrdDirectly(path, *io, v, ctx)) {
      StderrCapture capture(libraryText);
      io->Read(v.mutableBytes());
    }
    checkFinite(path, v);
    return v;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path, withLibraryText(cleanItkMessage(e), libraryText));
  }
}

VolumeProbe probeVolume(const fs::path& path, ReadReport& report) {
  silenceItkWarnings();
  std::string libraryText;
  try {
    const CheckedHeader h = readCheckedHeader(path, report, libraryText, false);
    VolumeProbe p;
    p.geometry = h.geometry;
    p.type = h.type;
    p.byteOrder = h.io->GetByteOrder() == itk::IOByteOrderEnum::BigEndian ? ByteOrder::Big : ByteOrder::Little;
    const HeaderFormat format = headerFormat(*h.io);
    if (h.isDouble) {
      p.whyNot = "its float64 voxels are converted to float32 when read";
    } else if (format != HeaderFormat::Nrrd && format != HeaderFormat::MetaImage) {
      p.whyNot = report.format + " files are read whole";
    } else if (static_cast<std::size_t>(h.io->GetComponentSize()) != voxelSize(h.type)) {
      p.whyNot = "its voxels are converted when read";
    } else {
      p.payload = payloadLocation(path, format, &p.whyNot);
    }
    return p;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path, withLibraryText(cleanItkMessage(e), libraryText));
  }
}

VectorVolume readVectorWithItk(const fs::path& path, int components) {
  silenceItkWarnings();
  std::string libraryText;
  try {
    itk::ImageIOBase::Pointer io = openImageIO(path, libraryText);
    if (io->GetNumberOfDimensions() != 3)
      throw InputError(
          path, fmt::format("is {}D; expected a 3D grid of {}-value voxels", io->GetNumberOfDimensions(), components));
    if (static_cast<int>(io->GetNumberOfComponents()) != components)
      throw InputError(path,
                       fmt::format("has {} values per voxel; expected {}", io->GetNumberOfComponents(), components));
    if (io->GetComponentType() != itk::IOComponentEnum::FLOAT)
      throw InputError(path, fmt::format("holds {} values; expected float32",
                                         itk::ImageIOBase::GetComponentTypeAsString(io->GetComponentType())));
    VectorVolume out;
    out.geometry = geometryFromIO(path, *io);
    out.components = components;
    checkDims(path, Dims{out.geometry.dims.x * components, out.geometry.dims.y, out.geometry.dims.z},
              VoxelType::Float32);
    const uint64_t claimed = static_cast<uint64_t>(out.geometry.dims.count()) * components * sizeof(float);
    checkPayload(path, headerFormat(*io), out.geometry.dims, typeName(io->GetComponentType()), claimed);
    itk::ImageIORegion region(3);
    for (unsigned i = 0; i < 3; ++i) {
      region.SetIndex(i, 0);
      region.SetSize(i, io->GetDimensions(i));
    }
    io->SetIORegion(region);
    out.data.resize(static_cast<std::size_t>(out.geometry.dims.count()) * components);
    {
      StderrCapture capture(libraryText);
      io->Read(out.data.data());
    }
    for (float f : out.data)
      if (!std::isfinite(f)) throw InputError(path, "holds NaN or infinite values");
    return out;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path, withLibraryText(cleanItkMessage(e), libraryText));
  }
}

namespace {

// itk::GDCMSeriesFileNames' scan, with the files parsed on the worker threads. GDCMSeriesFileNames
// is a thin wrapper of gdcm::SerieHelper, whose SetDirectory parses every file of the folder with
// gdcm::ImageReader, one after the other and pixel data included, and groups them by series id;
// its OrderFileList then sorts a group by position along the slice normal (else by instance
// number, else by file name). Here the same reader parses each file on a worker, and the helper is
// handed the parsed files in gdcm::Directory's order, as SetDirectory hands them, so the groups,
// their ids and their order are the helper's own. The ids and file lists are built as
// GetSeriesUIDs and GetFileNames build them.
class SeriesScan : public gdcm::SerieHelper {
 public:
  SeriesScan() {
    // What itk::GDCMSeriesFileNames::SetUseSeriesDetails(true) does: the series id also holds the
    // series number, sequence name, slice thickness, rows and columns.
    SetUseSeriesDetails(true);
    CreateDefaultUniqueSeriesIdentifier();
  }

  // The folder's files (not recursive), in the order SetDirectory would take them.
  // A named pipe, device or socket in it is refused first (gdcm's listing prints a multi-line
  // error for each, and opening a pipe blocks).
  static std::vector<std::string> listFolder(const fs::path& folder) {
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
      std::error_code sec;
      const auto st = fs::status(entry.path(), sec);
      if (sec || fs::is_regular_file(st) || fs::is_directory(st)) continue;
      throw InputError(folder, fmt::format("its entry {} is {}; lhvis reads regular files only", entry.path().string(),
                                           fs::is_fifo(st) ? "a named pipe (FIFO)" : "not a regular file"));
    }
    gdcm::Directory dir;
    dir.Load(folder.string(), false);
    return dir.GetFilenames();
  }

  // Parses every file (one progress unit each); files gdcm cannot read as images are left out,
  // as SetDirectory leaves them out.
  // Every entry must be a regular file, and a file with a DICOM preamble must pass
  // dicomFileProblem, before gdcm parses it: throws InputError(folder, ...) naming the first
  // (in the folder's order) that does not.
  void scan(const fs::path& folder, const std::vector<std::string>& files, ProgressStage& stage) {
    std::vector<gdcm::SmartPointer<gdcm::FileWithName>> parsed(files.size());
    std::vector<std::string> problems(files.size());
    parallelFor(0, static_cast<int64_t>(files.size()), 1, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        const auto k = static_cast<std::size_t>(i);
        std::error_code ec;
        const auto st = fs::status(files[k], ec);
        if (ec || !fs::is_regular_file(st)) {
          problems[k] = fmt::format("its entry {} is {}; lhvis reads regular files only", files[k],
                                    fs::is_fifo(st) ? "a named pipe (FIFO)" : "not a regular file");
          stage.advance(1);
          continue;
        }
        // Files without a DICOM preamble are left out as stray files (GDCM, asked to parse
        // arbitrary bytes, may abort the process); those with one must pass the walk.
        if (!hasDicomPreamble(files[k])) {
          stage.advance(1);
          continue;
        }
        if (auto problem = dicomFileProblem(files[k], sequenceAllowed)) {
          problems[k] = "its file " + files[k] + " " + *problem;
          stage.advance(1);
          continue;
        }
        gdcm::ImageReader reader;
        reader.SetFileName(files[k].c_str());
        if (reader.Read()) {
          gdcm::SmartPointer<gdcm::FileWithName> f = new gdcm::FileWithName(reader.GetFile());
          f->filename = files[k];
          // Grouping and ordering read header elements only; the pixel data's presence (which
          // gdcm's MediaStorage guess looks at) stays, its bytes need not stay in memory for
          // every file of the folder at once.
          gdcm::DataSet& ds = f->GetDataSet();
          const gdcm::Tag pixelData(0x7fe0, 0x0010);
          if (ds.FindDataElement(pixelData)) {
            gdcm::DataElement de = ds.GetDataElement(pixelData);
            de.Empty();
            ds.Replace(de);
          }
          parsed[k] = f;
        }
        stage.advance(1);
      }
    });
    for (const auto& p : problems)
      if (!p.empty()) throw InputError(folder, p);
    for (auto& f : parsed)
      if (f) (void)AddFile(*f);
  }

  // GDCMSeriesFileNames::GetSeriesUIDs: the id of each group's first file.
  std::vector<std::string> seriesIds() {
    std::vector<std::string> ids;
    for (gdcm::FileList* l = GetFirstSingleSerieUIDFileSet(); l; l = GetNextSingleSerieUIDFileSet())
      if (!l->empty()) ids.push_back(CreateUniqueSeriesIdentifier((*l)[0]));
    return ids;
  }

  // GDCMSeriesFileNames::GetFileNames(id): the group's files in the helper's order.
  std::vector<std::string> fileNames(const std::string& id) {
    for (gdcm::FileList* l = GetFirstSingleSerieUIDFileSet(); l; l = GetNextSingleSerieUIDFileSet()) {
      if (l->empty() || CreateUniqueSeriesIdentifier((*l)[0]) != id) continue;
      OrderFileList(l);
      std::vector<std::string> names;
      for (const auto& f : *l) names.push_back(f->filename);
      return names;
    }
    return {};
  }
};

// A series as itk::ImageSeriesReader reads it: the geometry from its first and last files
// (GenerateOutputInformation), then the files one after the other with an ImageFileReader each,
// into slices of its own buffer (GenerateData), which lhvis then copied into the volume. Every
// step below is the reader's, in its order, on the same ITK classes; only the slices' reads
// overlap, each into its own part of the output, and a failure is the one ITK would have met
// first.
template <class T>
void seriesLayoutTyped(DicomSeriesLayout& L) {
  using ImageType = itk::Image<T, 3>;
  using ReaderType = itk::ImageFileReader<ImageType>;
  using SizeType = typename ImageType::SizeType;
  constexpr unsigned kDim = ImageType::ImageDimension;
  const std::vector<std::string>& files = L.files;
  const int numberOfFiles = static_cast<int>(files.size());

  // GenerateOutputInformation: the first and the last file's information, in that order.
  auto infoOf = [](const std::string& file) {
    auto reader = ReaderType::New();
    reader->SetFileName(file);
    reader->SetImageIO(itk::GDCMImageIO::New());
    reader->UpdateOutputInformation();
    return reader;
  };
  const auto firstReader = infoOf(files.front());
  const ImageType* first = firstReader->GetOutput();
  auto spacing = first->GetSpacing();
  const auto origin = first->GetOrigin();
  auto direction = first->GetDirection();
  auto largestRegion = first->GetLargestPossibleRegion();
  unsigned dimensionsInImage = std::min(firstReader->GetImageIO()->GetNumberOfDimensions(), kDim);
  if (numberOfFiles > 1) {
    // ComputeMovingDimensionIndex: the axis the files stack along, below any trailing axes of size 1.
    SizeType dimSize = largestRegion.GetSize();
    dimensionsInImage = std::min(firstReader->GetImageIO()->GetNumberOfDimensions(), kDim - 1);
    while (dimensionsInImage > 0 && dimSize[dimensionsInImage - 1] == 1) --dimensionsInImage;
    dimSize[dimensionsInImage] = static_cast<typename SizeType::SizeValueType>(numberOfFiles);
    largestRegion.SetSize(dimSize);
    typename ImageType::IndexType start;
    start.Fill(0);
    largestRegion.SetIndex(start);

    using SpacingScalarType = typename ImageType::SpacingValueType;
    const std::string key("ITK_ImageOrigin");
    itk::Array<SpacingScalarType> position1(kDim), positionN(kDim);
    for (unsigned j = 0; j < kDim; ++j) position1[j] = static_cast<SpacingScalarType>(origin[j]);
    itk::ExposeMetaData<itk::Array<SpacingScalarType>>(firstReader->GetImageIO()->GetMetaDataDictionary(), key,
                                                       position1);
    const auto lastReader = infoOf(files.back());
    for (unsigned j = 0; j < kDim; ++j)
      positionN[j] = static_cast<SpacingScalarType>(lastReader->GetOutput()->GetOrigin()[j]);
    itk::ExposeMetaData<itk::Array<SpacingScalarType>>(lastReader->GetImageIO()->GetMetaDataDictionary(), key,
                                                       positionN);
    // The slice spacing and the stacking axis' direction: from the first to the last position.
    itk::Vector<SpacingScalarType, kDim> dirN;
    for (unsigned j = 0; j < kDim; ++j) dirN[j] = positionN[j] - position1[j];
    const SpacingScalarType dirNnorm = dirN.GetNorm();
    if (itk::Math::AlmostEquals(dirNnorm, 0.0)) {
      spacing[dimensionsInImage] = 1.0;
    } else {
      spacing[dimensionsInImage] = dirNnorm / (numberOfFiles - 1);
      for (unsigned j = 0; j < kDim; ++j) direction[j][dimensionsInImage] = dirN[j] / dirNnorm;
    }
  }

  Geometry& g = L.geometry;
  const SizeType outSize = largestRegion.GetSize();
  g.dims = {static_cast<int64_t>(outSize[0]), static_cast<int64_t>(outSize[1]), static_cast<int64_t>(outSize[2])};
  for (unsigned i = 0; i < kDim; ++i) {
    g.spacing[static_cast<int>(i)] = spacing[i];
    g.origin[static_cast<int>(i)] = origin[i];
    for (unsigned r = 0; r < kDim; ++r) g.direction.m[r][i] = direction[r][i];
    L.largest[i] = static_cast<int64_t>(outSize[i]);
  }
  L.stackingAxis = dimensionsInImage;
  checkSpacing(L.folder, g.spacing);
}

// GenerateData for files [z0, z1): every file must have the first's size, one along the stacking
// axis; each decodes straight into its slice of out.
template <class T>
void readSlicesTyped(const DicomSeriesLayout& L, int64_t z0, int64_t z1, T* out, ProgressStage& stage) {
  using ImageType = itk::Image<T, 3>;
  using ReaderType = itk::ImageFileReader<ImageType>;
  using SizeType = typename ImageType::SizeType;
  constexpr unsigned kDim = ImageType::ImageDimension;
  const std::vector<std::string>& files = L.files;
  typename ImageType::RegionType largestRegion;
  SizeType size;
  for (unsigned i = 0; i < kDim; ++i) size[i] = static_cast<typename SizeType::SizeValueType>(L.largest[i]);
  largestRegion.SetSize(size);
  const unsigned dimensionsInImage = L.stackingAxis;
  SizeType validSize = largestRegion.GetSize();
  auto sliceRegion = largestRegion;
  if (dimensionsInImage != kDim) {
    validSize[dimensionsInImage] = 1;
    sliceRegion.SetSize(dimensionsInImage, 1);
    sliceRegion.SetIndex(dimensionsInImage, 0);
  }
  const std::size_t slicePixels = sliceRegion.GetNumberOfPixels();
  std::vector<std::exception_ptr> failure(static_cast<std::size_t>(z1 - z0));
  std::atomic<int64_t> firstFailure{z1};
  parallelFor(z0, z1, 1, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      // ITK stops at its first failure: slices after one are not needed.
      if (i > firstFailure.load()) continue;
      try {
        auto reader = ReaderType::New();
        reader->SetFileName(files[static_cast<std::size_t>(i)]);
        reader->SetImageIO(itk::GDCMImageIO::New());
        reader->SetUseStreaming(true);
        ImageType* slice = reader->GetOutput();
        slice->SetRequestedRegion(sliceRegion);
        slice->UpdateOutputInformation();
        slice->PropagateRequestedRegion();
        if (slice->GetLargestPossibleRegion().GetSize() != validSize) {
          std::ostringstream m;
          m << "Size mismatch! The size of  " << files[static_cast<std::size_t>(i)] << " is "
            << slice->GetLargestPossibleRegion().GetSize() << " and does not match the required size " << validSize
            << " from file " << files.front();
          throw InputError(L.folder, m.str());
        }
        // With the size checked, the region to read is the slice (GDCM reads whole files), so
        // ITK's reader decodes into the output itself.
        LHVIS_ASSERT(slice->GetRequestedRegion().GetSize() == sliceRegion.GetSize(), "slice {} reads a partial region",
                     i);
        slice->GetPixelContainer()->SetImportPointer(out + static_cast<std::size_t>(i - z0) * slicePixels,
                                                     static_cast<itk::SizeValueType>(slicePixels), false);
        slice->UpdateOutputData();
      } catch (...) {
        failure[static_cast<std::size_t>(i - z0)] = std::current_exception();
        int64_t cur = firstFailure.load();
        while (i < cur && !firstFailure.compare_exchange_weak(cur, i)) {
        }
      }
      stage.advance(1);
    }
  });
  if (firstFailure.load() < z1) std::rethrow_exception(failure[static_cast<std::size_t>(firstFailure.load() - z0)]);
}

// The scan, the series' choice and everything readDicomSeries checks before it allocates; the
// stage gets one unit per file scanned.
DicomSeriesLayout scanSeries(const fs::path& folder, const std::string& seriesUid, ProgressStage& stage,
                             const std::vector<std::string>& entries, bool boundByMemory) {
  DicomSeriesLayout L;
  L.folder = folder;
  std::vector<std::string>& files = L.files;
  {
    SeriesScan scan;
    scan.scan(folder, entries, stage);
    const std::vector<std::string> uids = scan.seriesIds();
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
        throw InputError(folder, fmt::format("--series {} matches {} DICOM series ({}); give the whole UID",
                                             seriesUid, matches.size(), list));
      }
      uid = matches.front();
    } else if (uids.size() > 1) {
      std::string list;
      for (const auto& u : uids) list += (list.empty() ? "" : ", ") + u;
      throw InputError(folder,
                       fmt::format("holds {} DICOM series ({}); pick one with --series UID", uids.size(), list));
    } else {
      uid = uids.front();
    }
    files = scan.fileNames(uid);
  }  // the scan's parsed headers are released before the volume is allocated
  if (files.empty()) throw InputError(folder, "holds no DICOM images");
  auto io = itk::GDCMImageIO::New();
  io->SetFileName(files.front());
  io->ReadImageInformation();
  if (io->GetNumberOfComponents() != 1)
    throw InputError(folder, fmt::format("DICOM series has {} values per pixel (colour); lhvis needs one scalar",
                                         io->GetNumberOfComponents()));
  const auto comp = io->GetComponentType();
  const auto type = comp == itk::IOComponentEnum::DOUBLE ? std::optional(VoxelType::Float32) : mapComponent(comp);
  if (!type) throw InputError(folder, fmt::format("unsupported DICOM pixel type {}", typeName(comp)));
  L.type = *type;
  const Dims dims{static_cast<int64_t>(io->GetDimensions(0)), static_cast<int64_t>(io->GetDimensions(1)),
                  static_cast<int64_t>(files.size())};
  checkDims(folder, dims, *type, boundByMemory);
  dispatchVoxelType(*type, [&](auto t) { seriesLayoutTyped<decltype(t)>(L); });
  return L;
}

}  // namespace

Volume readDicomSeries(const fs::path& folder, const std::string& seriesUid, const TaskContext& ctx) {
  silenceItkWarnings();
  try {
    const std::vector<std::string> entries = SeriesScan::listFolder(folder);
    // One unit per file scanned and one per slice read.
    ProgressStage stage(ctx, "read", 2 * static_cast<uint64_t>(entries.size()));
    const DicomSeriesLayout L = scanSeries(folder, seriesUid, stage, entries, true);
    Volume v(L.geometry, L.type);
    dispatchVoxelType(L.type, [&](auto t) {
      using T = decltype(t);
      readSlicesTyped<T>(L, 0, static_cast<int64_t>(L.files.size()), v.data<T>(), stage);
    });
    checkFinite(folder, v);
    stage.finish();
    return v;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(folder, cleanItkMessage(e));
  }
}

DicomSeriesLayout openDicomSeries(const fs::path& folder, const std::string& seriesUid, const TaskContext& ctx) {
  silenceItkWarnings();
  try {
    const std::vector<std::string> entries = SeriesScan::listFolder(folder);
    ProgressStage stage(ctx, "scan", static_cast<uint64_t>(entries.size()));
    DicomSeriesLayout L = scanSeries(folder, seriesUid, stage, entries, false);
    stage.finish();
    return L;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(folder, cleanItkMessage(e));
  }
}

void readDicomSlices(const DicomSeriesLayout& L, int64_t z0, int64_t z1, void* out, const TaskContext& ctx) {
  silenceItkWarnings();
  try {
    ProgressStage stage(ctx, "read", static_cast<uint64_t>(z1 - z0));
    dispatchVoxelType(L.type, [&](auto t) {
      using T = decltype(t);
      readSlicesTyped<T>(L, z0, z1, static_cast<T*>(out), stage);
      if constexpr (std::is_same_v<T, float>)
        checkFinite(L.folder, static_cast<const float*>(out), L.geometry.dims.x * L.geometry.dims.y * (z1 - z0),
                    L.geometry.dims, L.geometry.dims.x * L.geometry.dims.y * z0);
    });
    stage.finish();
  } catch (const itk::ExceptionObject& e) {
    throw InputError(L.folder, cleanItkMessage(e));
  }
}

}  // namespace lhvis::detail
