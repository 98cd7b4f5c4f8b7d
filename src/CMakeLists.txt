# The core library: everything that computes. Programs, tests and benchmarks link it.
# Dependencies point one way: core <- io, analysis <- tf <- render <- cli (see docs/architecture.md).
file(GLOB lhvis_core_sources CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/analysis/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/tf/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/render/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/session/*.cpp)
add_library(lhvis_core STATIC ${lhvis_core_sources})
target_include_directories(lhvis_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# The LH tracer's one-voxel path and its eight-lane AVX path must agree bit for bit: no FMA
# contraction there, so that every a * b + c rounds twice in both.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/analysis/lh.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_link_libraries(lhvis_core PUBLIC lhvis_flags fmt::fmt TBB::tbb nlohmann_json::nlohmann_json
                                 PRIVATE ${ITK_LIBRARIES} PNG::PNG ZLIB::ZLIB PkgConfig::ISAL)
# ITK headers are visible to the library's own sources only; only io/itk_reader.cpp includes them.
# /usr/include must not become an -isystem path (it breaks libstdc++'s #include_next).
set(lhvis_itk_includes ${ITK_INCLUDE_DIRS})
list(REMOVE_ITEM lhvis_itk_includes /usr/include)
set(LHVIS_ITK_INCLUDES ${lhvis_itk_includes} PARENT_SCOPE)
target_include_directories(lhvis_core SYSTEM PRIVATE ${lhvis_itk_includes})

# The viewer's logic (commands, state, background work; no GL): testable without a display.
file(GLOB lhvis_app_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/*.cpp)
add_library(lhvis_app STATIC ${lhvis_app_sources})
target_link_libraries(lhvis_app PUBLIC lhvis_core)

# The OpenGL ray caster (src/render/gl): the GLSL twin of the CPU ray march, headless through EGL.
# GL and EGL (through libepoxy) are included here and in the viewer's window only; the core
# library stays GL-free. The shader is embedded at build time with the shared constants in front.
if(LHVIS_BUILD_GL)
  set(lhvis_gl_shader_cpp ${CMAKE_CURRENT_BINARY_DIR}/gl_shader_source.cpp)
  add_custom_command(OUTPUT ${lhvis_gl_shader_cpp}
    COMMAND ${CMAKE_COMMAND} -DSHADER=${CMAKE_CURRENT_SOURCE_DIR}/render/gl/ray_cast.comp
            -DCONSTANTS=${CMAKE_CURRENT_SOURCE_DIR}/render/ray_constants.h -DOUT=${lhvis_gl_shader_cpp}
            -P ${CMAKE_CURRENT_SOURCE_DIR}/render/gl/embed_shader.cmake
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/render/gl/ray_cast.comp ${CMAKE_CURRENT_SOURCE_DIR}/render/ray_constants.h
            ${CMAKE_CURRENT_SOURCE_DIR}/render/gl/embed_shader.cmake
    COMMENT "Embedding the GLSL ray caster")
  file(GLOB lhvis_gl_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/render/gl/*.cpp)
  add_library(lhvis_gl STATIC ${lhvis_gl_sources} ${lhvis_gl_shader_cpp})
  target_link_libraries(lhvis_gl PUBLIC lhvis_core PRIVATE PkgConfig::EPOXY ${CMAKE_DL_LIBS})
endif()

# The viewer's window: GLFW, Dear ImGui and OpenGL (through libepoxy) live here only.
if(LHVIS_BUILD_VIEWER)
  file(GLOB lhvis_gui_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/gui/*.cpp)
endif()
if(LHVIS_BUILD_VIEWER AND lhvis_gui_sources)
  add_library(lhvis_gui STATIC ${lhvis_gui_sources})
  target_link_libraries(lhvis_gui PUBLIC lhvis_app PRIVATE glfw PkgConfig::EPOXY PkgConfig::IMGUI)
  if(TARGET lhvis_gl)
    target_link_libraries(lhvis_gui PRIVATE lhvis_gl)
    target_compile_definitions(lhvis_gui PRIVATE LHVIS_HAVE_GL=1)
  endif()
  target_compile_definitions(lhvis_gui PRIVATE GLFW_INCLUDE_NONE)
endif()

# The `lhvis` command line: one small file per subcommand.
file(GLOB lhvis_cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
# MPI ranks for the streamed analysis (src/mpi: the only code that includes mpi.h).
if(LHVIS_BUILD_MPI AND MPI_C_FOUND)
  add_library(lhvis_mpi STATIC mpi/mpi_ranks.cpp)
  target_link_libraries(lhvis_mpi PUBLIC lhvis_core PRIVATE MPI::MPI_C fmt::fmt)
  target_compile_definitions(lhvis_mpi PUBLIC LHVIS_HAVE_MPI=1)
endif()

add_executable(lhvis ${lhvis_cli_sources})
target_link_libraries(lhvis PRIVATE lhvis_core lhvis_app CLI11::CLI11)
if(TARGET lhvis_mpi)
  target_link_libraries(lhvis PRIVATE lhvis_mpi)
endif()
if(TARGET lhvis_gl)
  target_link_libraries(lhvis PRIVATE lhvis_gl)
  target_compile_definitions(lhvis PRIVATE LHVIS_HAVE_GL=1)
endif()
if(TARGET lhvis_gui)
  target_link_libraries(lhvis PRIVATE lhvis_gui)
  target_compile_definitions(lhvis PRIVATE LHVIS_HAVE_VIEWER=1)
endif()
