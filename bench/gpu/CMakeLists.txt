# The OpenGL ray caster's frame rates (bench/gpu/run_gpu_bench.sh runs it). Apart from bench/ so
# that it builds without Google Benchmark, the tests or the viewer: a GPU machine needs only the
# library's own dependencies and EGL.
add_executable(bench_gpu ${CMAKE_CURRENT_SOURCE_DIR}/bench_gpu.cpp)
target_link_libraries(bench_gpu PRIVATE lhvis_gl lhvis_core)
