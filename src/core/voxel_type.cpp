#include "core/voxel_type.hpp"

#include <algorithm>
#include <string>

namespace lhvis {

std::string_view toString(VoxelType t) {
  switch (t) {
    case VoxelType::UInt8: return "uint8";
    case VoxelType::Int8: return "int8";
    case VoxelType::UInt16: return "uint16";
    case VoxelType::Int16: return "int16";
    case VoxelType::UInt32: return "uint32";
    case VoxelType::Int32: return "int32";
    case VoxelType::Float32: return "float32";
  }
  return "unknown";
}

std::optional<VoxelType> parseVoxelType(std::string_view name) {
  std::string n(name);
  std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  struct Alias {
    const char* name;
    VoxelType type;
  };
  static constexpr Alias kAliases[] = {
      {"uint8", VoxelType::UInt8},        {"uchar", VoxelType::UInt8},         {"unsigned char", VoxelType::UInt8},
      {"uint8_t", VoxelType::UInt8},      {"u8", VoxelType::UInt8},            {"int8", VoxelType::Int8},
      {"char", VoxelType::Int8},          {"signed char", VoxelType::Int8},    {"int8_t", VoxelType::Int8},
      {"uint16", VoxelType::UInt16},      {"ushort", VoxelType::UInt16},       {"unsigned short", VoxelType::UInt16},
      {"uint16_t", VoxelType::UInt16},    {"u16", VoxelType::UInt16},          {"int16", VoxelType::Int16},
      {"short", VoxelType::Int16},        {"int16_t", VoxelType::Int16},       {"i16", VoxelType::Int16},
      {"uint32", VoxelType::UInt32},      {"uint", VoxelType::UInt32},         {"unsigned int", VoxelType::UInt32},
      {"uint32_t", VoxelType::UInt32},    {"int32", VoxelType::Int32},         {"int", VoxelType::Int32},
      {"int32_t", VoxelType::Int32},      {"float32", VoxelType::Float32},     {"float", VoxelType::Float32},
      {"f32", VoxelType::Float32},
  };
  for (const auto& a : kAliases)
    if (n == a.name) return a.type;
  return std::nullopt;
}

}  // namespace lhvis
