# One GoogleTest executable from every tests/test_*.cpp and the test support (support.cpp: paths,
# temporary folders, running lhvis; image_compare.cpp: the golden metric and PSNR); CTest runs
# each test case on its own.
find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB lhvis_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
# The GL ray caster's tests (test_gl_*.cpp) need an OpenGL context: their own executable below.
list(FILTER lhvis_test_sources EXCLUDE REGEX "/test_gl_[^/]*\\.cpp$")
# The classification quality suite's cases and scores (bench/quality) are shared with its tests.
add_executable(lhvis_tests ${lhvis_test_sources} support.cpp image_compare.cpp
                           ${PROJECT_SOURCE_DIR}/bench/quality/quality_suite.cpp)
target_include_directories(lhvis_tests PRIVATE ${PROJECT_SOURCE_DIR}/bench/quality)
target_link_libraries(lhvis_tests PRIVATE lhvis_core lhvis_app GTest::gtest GTest::gtest_main ${ITK_LIBRARIES} PNG::PNG
                                          ZLIB::ZLIB)
# Tests may use ITK directly (to build inputs such as DICOM series, and to read outputs back).
target_include_directories(lhvis_tests SYSTEM PRIVATE ${LHVIS_ITK_INCLUDES})
target_compile_definitions(lhvis_tests PRIVATE
  LHVIS_EXE="$<TARGET_FILE:lhvis>"
  LHVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  LHVIS_BINARY_DIR="${PROJECT_BINARY_DIR}")
# test_mpi.cpp runs `mpirun -np 2|3 lhvis analyze` when lhvis was built with MPI.
if(TARGET lhvis_mpi)
  target_compile_definitions(lhvis_tests PRIVATE LHVIS_TEST_MPI=1)
else()
  target_compile_definitions(lhvis_tests PRIVATE LHVIS_TEST_MPI=0)
endif()
add_dependencies(lhvis_tests lhvis)
# test_fuzz_regressions.cpp replays kept fuzz inputs through the standalone harnesses (fuzz/).
foreach(h IN LISTS lhvis_fuzz_harnesses)
  if(TARGET fuzz_${h}_standalone)
    add_dependencies(lhvis_tests fuzz_${h}_standalone)
  endif()
endforeach()
gtest_discover_tests(lhvis_tests
  DISCOVERY_TIMEOUT 120
  TEST_FILTER "-Compress.*"
  PROPERTIES TIMEOUT 600 ENVIRONMENT "LHVIS_CACHE_DIR=${PROJECT_BINARY_DIR}/test-cache")
# The Compress tests compare the bytes written at 1 and 2 threads. ISA-L has been seen to encode a
# block differently (valid, decoding the same) only while other processes loaded both cores
# (docs/reliability.md), so CTest runs them alone.
gtest_discover_tests(lhvis_tests
  DISCOVERY_TIMEOUT 120
  TEST_FILTER "Compress.*"
  TEST_LIST lhvis_compress_tests
  PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE ENVIRONMENT "LHVIS_CACHE_DIR=${PROJECT_BINARY_DIR}/test-cache")

# The viewer through its window: needs an OpenGL context (Xvfb and Mesa's llvmpipe in CI), hence
# its own executable and the CTest label "gl".
if(TARGET lhvis_gui)
  add_executable(lhvis_gui_tests gui/test_view_gui.cpp support.cpp image_compare.cpp)
  target_include_directories(lhvis_gui_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(lhvis_gui_tests PRIVATE lhvis_core GTest::gtest GTest::gtest_main PNG::PNG ZLIB::ZLIB)
  target_compile_definitions(lhvis_gui_tests PRIVATE
    LHVIS_EXE="$<TARGET_FILE:lhvis>"
    LHVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    LHVIS_BINARY_DIR="${PROJECT_BINARY_DIR}")
  add_dependencies(lhvis_gui_tests lhvis)
  gtest_discover_tests(lhvis_gui_tests
    DISCOVERY_TIMEOUT 120
    PROPERTIES TIMEOUT 600 LABELS gl ENVIRONMENT "LHVIS_CACHE_DIR=${PROJECT_BINARY_DIR}/test-cache")
endif()

# The OpenGL ray caster against the CPU one: a headless EGL context (Mesa's llvmpipe through the
# surfaceless platform in CI, no display needed), hence its own executable and the label "gl".
if(TARGET lhvis_gl)
  file(GLOB lhvis_gl_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_gl_*.cpp)
  add_executable(lhvis_gl_tests ${lhvis_gl_test_sources} support.cpp image_compare.cpp)
  target_link_libraries(lhvis_gl_tests PRIVATE lhvis_gl lhvis_core GTest::gtest GTest::gtest_main PNG::PNG ZLIB::ZLIB)
  target_compile_definitions(lhvis_gl_tests PRIVATE
    LHVIS_EXE="$<TARGET_FILE:lhvis>"
    LHVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    LHVIS_BINARY_DIR="${PROJECT_BINARY_DIR}")
  add_dependencies(lhvis_gl_tests lhvis)
  gtest_discover_tests(lhvis_gl_tests
    DISCOVERY_TIMEOUT 120
    PROPERTIES TIMEOUT 600 LABELS gl ENVIRONMENT "LHVIS_CACHE_DIR=${PROJECT_BINARY_DIR}/test-cache")
endif()
