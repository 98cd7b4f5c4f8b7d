# CTest's python_install: `cmake --install` of the build into a temporary prefix, then `import lhvis`
# there with nothing else on the path (run in the prefix: python -c puts the working folder first). Arguments: -DBUILD_DIR, -DPREFIX, -DPYTHON, -DSITE_DIR.
file(REMOVE_RECURSE ${PREFIX})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${PREFIX} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed: ${out}${err}")
endif()
set(ENV{PYTHONPATH} ${PREFIX}/${SITE_DIR})
set(ENV{PYTHONNOUSERSITE} 1)
execute_process(COMMAND ${PYTHON} -c
  "import lhvis, numpy as np, os, sys; p = os.path.realpath(lhvis.__file__); assert p.startswith(os.path.realpath(sys.argv[1])), p; a = lhvis.analyze(lhvis.Volume(np.zeros((8, 8, 8), np.uint8))); print(p, a.histogram.sum())"
  ${PREFIX} WORKING_DIRECTORY ${PREFIX} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT out MATCHES " 512\n$")
  message(FATAL_ERROR "import lhvis from ${PREFIX}/${SITE_DIR} failed: ${out}${err}")
endif()
message(STATUS "installed and imported: ${out}")
file(REMOVE_RECURSE ${PREFIX})
