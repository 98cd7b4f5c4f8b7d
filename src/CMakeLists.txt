# The core library: everything that computes. Programs, tests and benchmarks link it.
add_library(lhvis_core STATIC
  core/voxel_type.cpp
  core/volume.cpp
  core/parallel.cpp
  core/progress.cpp
  core/phantom.cpp
  io/atomic_file.cpp
  io/compress.cpp
  io/volume_io.cpp
  io/itk_reader.cpp
  io/writers.cpp
  io/png.cpp
  analysis/intensity_histogram.cpp
)
target_include_directories(lhvis_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(lhvis_core PUBLIC lhvis_flags fmt::fmt TBB::tbb nlohmann_json::nlohmann_json
                                 PRIVATE ${ITK_LIBRARIES} PNG::PNG ZLIB::ZLIB)
# ITK stays private to io/: only the file that includes it sees its headers (as system headers,
# so their warnings do not drown ours).
# /usr/include must not become an -isystem path (it breaks libstdc++'s #include_next).
set(lhvis_itk_includes ${ITK_INCLUDE_DIRS})
list(REMOVE_ITEM lhvis_itk_includes /usr/include)
target_include_directories(lhvis_core SYSTEM PRIVATE ${lhvis_itk_includes})

add_executable(lhvis
  cli/main.cpp
  cli/cli_common.cpp
  cli/cmd_info.cpp
  cli/cmd_phantom.cpp
)
target_link_libraries(lhvis PRIVATE lhvis_core CLI11::CLI11)
