#pragma once
// The voxel types lhvis keeps in memory, in their native width.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <type_traits>

namespace lhvis {

enum class VoxelType : uint8_t { UInt8, Int8, UInt16, Int16, UInt32, Int32, Float32 };

inline constexpr VoxelType kAllVoxelTypes[] = {VoxelType::UInt8,  VoxelType::Int8,  VoxelType::UInt16, VoxelType::Int16,
                                               VoxelType::UInt32, VoxelType::Int32, VoxelType::Float32};

constexpr std::size_t voxelSize(VoxelType t) {
  switch (t) {
    case VoxelType::UInt8:
    case VoxelType::Int8: return 1;
    case VoxelType::UInt16:
    case VoxelType::Int16: return 2;
    default: return 4;
  }
}

constexpr bool isIntegerType(VoxelType t) { return t != VoxelType::Float32; }

// Lower-case names as used on the command line and in NRRD ("uint8", "int16", "float32", ...).
std::string_view toString(VoxelType t);
// Accepts the lhvis names and the common NRRD/C spellings ("uchar", "unsigned short", "float", ...).
std::optional<VoxelType> parseVoxelType(std::string_view name);

template <class T>
constexpr VoxelType voxelTypeOf() {
  if constexpr (std::is_same_v<T, uint8_t>) return VoxelType::UInt8;
  else if constexpr (std::is_same_v<T, int8_t>) return VoxelType::Int8;
  else if constexpr (std::is_same_v<T, uint16_t>) return VoxelType::UInt16;
  else if constexpr (std::is_same_v<T, int16_t>) return VoxelType::Int16;
  else if constexpr (std::is_same_v<T, uint32_t>) return VoxelType::UInt32;
  else if constexpr (std::is_same_v<T, int32_t>) return VoxelType::Int32;
  else if constexpr (std::is_same_v<T, float>) return VoxelType::Float32;
  else static_assert(!sizeof(T), "unsupported voxel type");
}

// Calls f(T{}) with the C++ type that corresponds to t; returns what f returns.
template <class F>
decltype(auto) dispatchVoxelType(VoxelType t, F&& f) {
  switch (t) {
    case VoxelType::UInt8: return f(uint8_t{});
    case VoxelType::Int8: return f(int8_t{});
    case VoxelType::UInt16: return f(uint16_t{});
    case VoxelType::Int16: return f(int16_t{});
    case VoxelType::UInt32: return f(uint32_t{});
    case VoxelType::Int32: return f(int32_t{});
    case VoxelType::Float32: break;
  }
  return f(float{});
}

}  // namespace lhvis
