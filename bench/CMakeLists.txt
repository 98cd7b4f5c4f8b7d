# Benchmarks: one executable per bench/bench_*.cpp (Google Benchmark or a plain main printing a
# table). They run on the real scans in ../shared/data and compare with peers measured in the same run.
find_package(benchmark REQUIRED)
file(GLOB lhvis_bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${lhvis_bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE lhvis_core benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE LHVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
# bench_end_to_end measures ITK's own reader beside lhvis' (the peer for reading).
target_link_libraries(bench_end_to_end PRIVATE ${ITK_LIBRARIES})
target_include_directories(bench_end_to_end SYSTEM PRIVATE ${LHVIS_ITK_INCLUDES})

# The classification quality suite (issue 13): build/<preset>/bench/lhvis_quality. Its cases and
# scores (quality/quality_suite.cpp) are compiled into the tests as well (tests/test_quality.cpp).
add_executable(lhvis_quality quality/lhvis_quality.cpp quality/quality_suite.cpp)
target_link_libraries(lhvis_quality PRIVATE lhvis_core)
target_include_directories(lhvis_quality PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/quality)
# The tool's own command line, once, on the smallest case (the scores are tests/test_quality.cpp's):
# --seed reaches the phantoms and the summary says so.
add_test(NAME lhvis_quality_smoke
         COMMAND lhvis_quality --side 24 --seed 2 --cases nested-low --methods thesis
                 --json ${CMAKE_CURRENT_BINARY_DIR}/quality_smoke.json)
set_tests_properties(lhvis_quality_smoke PROPERTIES
                     PASS_REGULAR_EXPRESSION "1 cases at 24 voxels per side, 1 methods, noise seed 2, .*\\| nested-low \\| thesis \\|"
                     TIMEOUT 60)
# The case-changing flags reach the phantoms: a skin of 4 voxels is resolved (2 of 2 boundaries
# their own clusters, where the suite's 1.5-voxel skin gives 0), and the summary names each flag.
add_test(NAME lhvis_quality_case_flags
         COMMAND lhvis_quality --side 24 --cases thinlayer,anisotropic --methods thesis --layer 4 --slices 3
                 --noise-scale 0.5 --json ${CMAKE_CURRENT_BINARY_DIR}/quality_case_flags.json)
set_tests_properties(lhvis_quality_case_flags PROPERTIES
                     PASS_REGULAR_EXPRESSION "thin layer 4 voxels, slices 3 times as thick, noise 0.5 times the cases'.*\\| thinlayer \\| thesis \\|[^|]*\\|[^|]*\\|[^|]*\\| 2 / 2 \\|"
                     TIMEOUT 60)
