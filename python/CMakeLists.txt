# The Python module `lhvis` (issue 16): pybind11 bindings over the session layer, built into
# build/<preset>/python (importable with PYTHONPATH=build/<preset>/python) and installed into the
# interpreter's site-packages. Needs Debian's python3-dev, pybind11-dev and python3-numpy.
#
# The interpreter: Debian's /usr/bin/python3 unless Python_EXECUTABLE names another (a pyenv or
# venv python first on PATH usually lacks numpy and Debian's pybind11).
# Sanitizer builds leave it out: an instrumented extension needs its runtime preloaded into python.
if(LHVIS_SANITIZE OR LHVIS_TSAN OR LHVIS_LIBFUZZER)
  set(LHVIS_PYTHON_NOTE " (off in sanitizer builds: python would need the sanitizer runtime preloaded)" PARENT_SCOPE)
  return()
endif()
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python the module is built for")
endif()
find_package(Python 3.9 COMPONENTS Interpreter Development.Module)
if(NOT Python_FOUND)
  set(LHVIS_PYTHON_NOTE " (off: no Python interpreter and headers; install python3-dev)" PARENT_SCOPE)
  return()
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  set(LHVIS_PYTHON_NOTE " (off: pybind11 not found; install pybind11-dev)" PARENT_SCOPE)
  return()
endif()
execute_process(COMMAND ${Python_EXECUTABLE} -c "import numpy" RESULT_VARIABLE lhvis_numpy_missing OUTPUT_QUIET ERROR_QUIET)
if(lhvis_numpy_missing)
  set(LHVIS_PYTHON_NOTE " (off: ${Python_EXECUTABLE} has no numpy; install python3-numpy)" PARENT_SCOPE)
  return()
endif()

# The static core library goes into a shared object: position-independent code. Only lhvis_core
# (and lhvis_flags' users that link into the module) are compiled so; the programs link the same
# objects (tests/test_cli_outputs.cpp checks their outputs byte for byte).
set_target_properties(lhvis_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

file(GLOB lhvis_python_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lhvis_py/*.cpp)
# NO_EXTRAS: no LTO and no strip (the core library is not LTO-compiled; links stay fast).
pybind11_add_module(lhvis_python MODULE NO_EXTRAS ${lhvis_python_sources})
set_target_properties(lhvis_python PROPERTIES OUTPUT_NAME lhvis LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(lhvis_python PRIVATE lhvis_core)
target_compile_definitions(lhvis_python PRIVATE LHVIS_VERSION="${PROJECT_VERSION}")

# Installed into site-packages: lib/pythonX.Y/<the interpreter's folder name, dist-packages on
# Debian> under the install prefix (/usr/local/lib/python3.11/dist-packages for Debian's default
# prefix, which its python3 searches). LHVIS_PYTHON_INSTALL_DIR overrides it.
execute_process(COMMAND ${Python_EXECUTABLE} -c "import sysconfig, os; print(os.path.basename(sysconfig.get_path('platlib')))"
                OUTPUT_VARIABLE lhvis_site_folder OUTPUT_STRIP_TRAILING_WHITESPACE)
set(LHVIS_PYTHON_INSTALL_DIR "lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/${lhvis_site_folder}"
    CACHE STRING "Where cmake --install puts the Python module (relative to the install prefix)")
install(TARGETS lhvis_python LIBRARY DESTINATION ${LHVIS_PYTHON_INSTALL_DIR})

if(LHVIS_BUILD_TESTS)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import pytest" RESULT_VARIABLE lhvis_pytest_missing OUTPUT_QUIET ERROR_QUIET)
  if(lhvis_pytest_missing)
    message(STATUS "python: ${Python_EXECUTABLE} has no pytest (python3-pytest): the Python tests are not registered")
  else()
    # The Python tests (python/tests) against the command line's outputs; -p no:cacheprovider keeps
    # pytest from writing .pytest_cache into the source tree.
    add_test(NAME python_tests
             COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(python_tests PROPERTIES
      ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;LHVIS_EXE=$<TARGET_FILE:lhvis>;LHVIS_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1"
      LABELS python TIMEOUT 300)
  endif()
  # bench/quality/point_spread.py (docs/quality.md, "How sharp the real scans are") on one phantom of
  # known spread: both estimates within 0.2 of it, or it exits 1.
  add_test(NAME point_spread_smoke
           COMMAND ${Python_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/quality/point_spread.py --quick --lhvis $<TARGET_FILE:lhvis>)
  set_tests_properties(point_spread_smoke PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1" LABELS python TIMEOUT 120)
  # The install: into a temporary prefix, imported from there.
  add_test(NAME python_install
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DPREFIX=${CMAKE_CURRENT_BINARY_DIR}/install_test
                   -DPYTHON=${Python_EXECUTABLE} -DSITE_DIR=${LHVIS_PYTHON_INSTALL_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
  set_tests_properties(python_install PROPERTIES LABELS python)
endif()
set(LHVIS_PYTHON_ENABLED ON PARENT_SCOPE)
set(LHVIS_PYTHON_NOTE " (${Python_EXECUTABLE}, pybind11 ${pybind11_VERSION}; installs into ${LHVIS_PYTHON_INSTALL_DIR})" PARENT_SCOPE)
