# Fuzz harnesses (docs/reliability.md, "Fuzzing"): one fuzz_<name>.cpp per input format, each an
# LLVMFuzzerTestOneInput. Two builds of the same sources:
#   - LHVIS_LIBFUZZER=ON (the `fuzz` preset, clang-14): libFuzzer executables fuzz_<name>, with
#     address and undefined-behaviour sanitizers and coverage over lhvis_core;
#   - otherwise (gcc, the release build CI runs): fuzz_<name>_standalone, the harness with
#     standalone_main.cpp (every seed, then 300 fixed pseudo-random mutations), registered as CTest
#     tests labelled "fuzz" that also replay fuzz/regressions/<name>/.
set(lhvis_fuzz_harnesses nrrd nrrd_detached metaimage nifti dicom_file dicom_folder raw_spec tf_json paraview_preset
                         view_script)
set(lhvis_fuzz_harnesses ${lhvis_fuzz_harnesses} PARENT_SCOPE)

add_library(lhvis_fuzz_common STATIC fuzz_common.cpp)
target_link_libraries(lhvis_fuzz_common PUBLIC lhvis_core)
target_include_directories(lhvis_fuzz_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

if(LHVIS_LIBFUZZER)
  foreach(h IN LISTS lhvis_fuzz_harnesses)
    add_executable(fuzz_${h} fuzz_${h}.cpp)
    target_link_libraries(fuzz_${h} PRIVATE lhvis_fuzz_common lhvis_app)
    target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  endforeach()
  return()
endif()

set(lhvis_fuzz_seeds ${PROJECT_BINARY_DIR}/fuzz-seeds)
add_library(lhvis_fuzz_standalone_main OBJECT standalone_main.cpp)
target_link_libraries(lhvis_fuzz_standalone_main PRIVATE lhvis_flags)
foreach(h IN LISTS lhvis_fuzz_harnesses)
  add_executable(fuzz_${h}_standalone fuzz_${h}.cpp $<TARGET_OBJECTS:lhvis_fuzz_standalone_main>)
  target_link_libraries(fuzz_${h}_standalone PRIVATE lhvis_fuzz_common lhvis_app)
endforeach()

if(LHVIS_BUILD_TESTS)
  # The seeds are made at test time with the lhvis just built (and the shared scans' headers when
  # ../shared/data exists), once, before the smoke runs.
  add_test(NAME fuzz_seeds COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.sh $<TARGET_FILE:lhvis> ${lhvis_fuzz_seeds})
  set_tests_properties(fuzz_seeds PROPERTIES FIXTURES_SETUP lhvis_fuzz_seeds LABELS fuzz TIMEOUT 120)
  # Every harness: its seeds, its kept regressions and 300 deterministic mutations. (The DICOM ones
  # mutate too since the reader walks each file before GDCM sees it: Debian's GDCM keeps its
  # assert()s, and corrupt DICOM used to abort the process inside gdcm::Reader.)
  foreach(h IN LISTS lhvis_fuzz_harnesses)
    set(mutations 300)
    add_test(NAME fuzz_smoke_${h}
             COMMAND fuzz_${h}_standalone --mutations ${mutations} ${lhvis_fuzz_seeds}/${h} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${h})
    set_tests_properties(fuzz_smoke_${h} PROPERTIES FIXTURES_REQUIRED lhvis_fuzz_seeds LABELS fuzz TIMEOUT 120)
  endforeach()
endif()
