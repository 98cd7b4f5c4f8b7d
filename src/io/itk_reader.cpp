// ITK-backed readers. ITK types stay inside this file.
#include "io/itk_reader.hpp"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageSeriesReader.h>
#include <itkMetaImageIO.h>
#include <itkNiftiImageIO.h>
#include <itkNrrdImageIO.h>

#include "io/read_checks.hpp"
#include "io/volume_io.hpp"

namespace lhvis::detail {
namespace fs = std::filesystem;
namespace {

// ITK exception texts span several lines and name ITK source files; keep the first useful line.
std::string cleanItkMessage(const itk::ExceptionObject& e) {
  std::string d = e.GetDescription();
  std::istringstream in(d);
  std::string line, best;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) {
      best = line;
      break;
    }
  }
  if (best.empty()) best = "ITK could not read the file";
  return best;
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

// What the file can hold at most, to check a header's claim before allocating.
struct PayloadBound {
  uint64_t bytes = 0;
  bool exact = false;  // uncompressed raw payload: the claim must fit exactly
  std::string source;
};

std::string readHeaderText(const fs::path& p, std::size_t maxBytes = 1 << 16) {
  std::ifstream in(p, std::ios::binary);
  std::string s(maxBytes, '\0');
  in.read(s.data(), static_cast<std::streamsize>(maxBytes));
  s.resize(static_cast<std::size_t>(in.gcount()));
  return s;
}

// Value of "key: value" (NRRD) or "Key = value" (MetaImage) in a header, or empty.
std::string headerField(const std::string& header, const std::string& key, char sep) {
  std::istringstream in(header);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line == "\r") break;  // NRRD: blank line ends an attached header
    const auto pos = line.find(sep);
    if (pos == std::string::npos) continue;
    std::string k = line.substr(0, pos);
    while (!k.empty() && k.back() == ' ') k.pop_back();
    if (k == key) {
      std::string v = line.substr(pos + 1);
      if (sep == ':' && !v.empty() && v[0] == '=') continue;  // key/value pair "k:=v"
      v.erase(0, v.find_first_not_of(' '));
      while (!v.empty() && (v.back() == '\r' || v.back() == ' ')) v.pop_back();
      return v;
    }
  }
  return {};
}

uint64_t fileSizeOr0(const fs::path& p) {
  std::error_code ec;
  const auto s = fs::file_size(p, ec);
  return ec ? 0 : s;
}

// The uncompressed size (mod 2^32) a gzip stream that ends at the end of the file declares.
std::optional<uint32_t> gzipTrailerSize(const fs::path& p) {
  std::ifstream in(p, std::ios::binary | std::ios::ate);
  const auto size = static_cast<int64_t>(in.tellg());
  if (size < 18) return std::nullopt;
  unsigned char t[4];
  in.seekg(size - 4);
  in.read(reinterpret_cast<char*>(t), 4);
  return static_cast<uint32_t>(t[0] | (t[1] << 8) | (t[2] << 16) | (uint32_t(t[3]) << 24));
}

constexpr uint64_t kMaxDeflateRatio = 1100;  // deflate cannot compress better than about 1032:1

PayloadBound payloadBound(const fs::path& path, const itk::ImageIOBase& io, uint64_t claimed) {
  const uint64_t fileSize = fileSizeOr0(path);
  PayloadBound b{fileSize * kMaxDeflateRatio, false, path.string()};
  const std::string name = io.GetNameOfClass();
  const std::string ext = lowerExtension(path);
  if (name == "NrrdImageIO") {
    const std::string header = readHeaderText(path);
    std::string enc = headerField(header, "encoding", ':');
    std::string dataFile = headerField(header, "data file", ':');
    if (dataFile.empty()) dataFile = headerField(header, "datafile", ':');
    fs::path data = path;
    uint64_t dataBytes = fileSize;
    if (!dataFile.empty()) {
      if (dataFile.starts_with("LIST") || dataFile.find('%') != std::string::npos) return {0, false, ""};  // multi-file
      data = path.parent_path() / dataFile;
      if (!fs::exists(data)) throw InputError(path, "its data file " + data.string() + " does not exist");
      dataBytes = fileSizeOr0(data);
    } else {
      const auto end = header.find("\n\n");
      dataBytes = end == std::string::npos ? 0 : fileSize - std::min<uint64_t>(fileSize, end + 2);
    }
    b.source = data.string();
    if (enc == "raw") {
      b.bytes = dataBytes;
      b.exact = true;
    } else if (enc == "gzip" || enc == "gz") {
      b.bytes = dataBytes * kMaxDeflateRatio;
      if (auto isize = gzipTrailerSize(data); isize && claimed < (uint64_t{1} << 32) && *isize < claimed)
        b.bytes = *isize;
    } else if (enc == "ascii" || enc == "text" || enc == "txt" || enc == "hex") {
      b.bytes = dataBytes * 4;  // every value takes at least one character and a separator
    } else {
      b.bytes = 0;  // bzip2 and others: no cheap bound; rely on the memory check
    }
  } else if (name == "MetaImageIO") {
    const std::string header = readHeaderText(path);
    const std::string compressed = headerField(header, "CompressedData", '=');
    std::string dataFile = headerField(header, "ElementDataFile", '=');
    fs::path data = path;
    uint64_t dataBytes = fileSize;
    if (!dataFile.empty() && dataFile != "LOCAL" && dataFile != "Local" && dataFile != "local") {
      if (dataFile.starts_with("LIST") || dataFile.find('%') != std::string::npos) return {0, false, ""};
      data = path.parent_path() / dataFile;
      if (!fs::exists(data)) throw InputError(path, "its data file " + data.string() + " does not exist");
      dataBytes = fileSizeOr0(data);
    }
    b.source = data.string();
    const bool isCompressed = compressed == "True" || compressed == "true" || compressed == "1";
    b.bytes = isCompressed ? dataBytes * kMaxDeflateRatio : dataBytes;
  } else if (name == "NiftiImageIO") {
    if (ext == ".nii.gz") {
      if (auto isize = gzipTrailerSize(path); isize && claimed < (uint64_t{1} << 32) && *isize < claimed)
        b.bytes = *isize;
    } else if (ext == ".nii") {
      b.bytes = fileSize;
    } else {
      b.bytes = 0;  // .hdr/.img pairs: rely on the memory check and ITK's own read check
    }
  }
  return b;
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
  try {
    itk::ImageIOBase::Pointer io = pickImageIO(path);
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
                                         itk::ImageIOBase::GetComponentTypeAsString(comp)));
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
    const PayloadBound bound = payloadBound(path, *io, claimed);
    if (bound.bytes > 0 || bound.exact) {
      if (bound.exact ? bound.bytes < claimed : bound.bytes < claimed)
        throw InputError(path, fmt::format("header claims {} {} = {} bytes, but {} holds {} {}", dimsText(g.dims),
                                           itk::ImageIOBase::GetComponentTypeAsString(comp), claimed, bound.source,
                                           bound.exact ? "only" : "at most", bound.bytes));
    }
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
  try {
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetUseSeriesDetails(true);
    names->SetDirectory(folder.string());
    const auto& uids = names->GetSeriesUIDs();
    if (uids.empty()) throw InputError(folder, "holds no DICOM images");
    std::string uid;
    if (!seriesUid.empty()) {
      for (const auto& u : uids)
        if (u == seriesUid || u.starts_with(seriesUid)) uid = u;
      if (uid.empty()) throw InputError(folder, "holds no DICOM series " + seriesUid);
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
      throw InputError(folder, fmt::format("unsupported DICOM pixel type {}", itk::ImageIOBase::GetComponentTypeAsString(comp)));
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
