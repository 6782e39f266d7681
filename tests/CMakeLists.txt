find_package(doctest REQUIRED)
include(doctest)

# Every tests/test_*.cpp is one doctest executable; its test cases are registered with ctest one by one.
# Tests find ../shared/data through SAFEDRIVE_DATA_DIR and the safedrive binary through SAFEDRIVE_BIN.
get_filename_component(SAFEDRIVE_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
add_library(sd_test_main STATIC test_main.cpp test_support.cpp http_test_server.cpp)
target_link_libraries(sd_test_main PUBLIC sd_app doctest::doctest safedrive_warnings)
target_compile_definitions(sd_test_main PUBLIC SAFEDRIVE_DATA_DIR="${SAFEDRIVE_SHARED_DATA}"
                                               SAFEDRIVE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                               SAFEDRIVE_BIN="$<TARGET_FILE:safedrive>")

set(SAFEDRIVE_TSAN_TESTS test_prefetch test_trace test_stats test_pipeline test_pipeline_realtime
                         test_pipeline_faults)
file(GLOB _tests CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
list(FILTER _tests EXCLUDE REGEX ".*/test_(main|support)\\.cpp$")
foreach(_t ${_tests})
  get_filename_component(_n ${_t} NAME_WE)
  add_executable(${_n} ${_t})
  target_link_libraries(${_n} PRIVATE sd_test_main)
  # GCC 12 at -O1 with the sanitizers (the asan/tsan presets) warns "may be used uninitialized" inside
  # libstdc++'s <regex> (std::function moved in regex_automaton.h), a false positive of its flow analysis: off
  # for the tests that include <regex>, in sanitizer builds only (the Release build keeps it as an error).
  file(STRINGS "${_t}" _uses_regex REGEX "^#include <regex>")
  if(SAFEDRIVE_SANITIZE AND _uses_regex)
    target_compile_options(${_n} PRIVATE -Wno-maybe-uninitialized)
  endif()
  add_dependencies(${_n} safedrive)
  # A test case name with ';' fails the build (ctest would split it into two tests that run nothing).
  add_custom_command(TARGET ${_n} POST_BUILD
                     COMMAND "${CMAKE_COMMAND}" -D "TEST_EXECUTABLE=$<TARGET_FILE:${_n}>" -D "TEST_SOURCE=${_t}" -P
                             "${CMAKE_CURRENT_SOURCE_DIR}/check_test_names.cmake"
                     VERBATIM)
  # Labels: "long" for test_long_* (run on purpose: ctest -L long), "tsan" for the concurrent code that must
  # run clean under ThreadSanitizer (ctest --preset tsan).
  set(_labels "")
  if(_n MATCHES "^test_long_")
    set(_labels "long")
  elseif(_n IN_LIST SAFEDRIVE_TSAN_TESTS)
    set(_labels "tsan")
  endif()
  if(_labels)
    doctest_discover_tests(${_n} WORKING_DIRECTORY "${PROJECT_BINARY_DIR}" PROPERTIES TIMEOUT 900 LABELS ${_labels})
  else()
    doctest_discover_tests(${_n} WORKING_DIRECTORY "${PROJECT_BINARY_DIR}" PROPERTIES TIMEOUT 900)
  endif()
endforeach()
# tools/tsan.sh builds this target: the tests of the label "tsan" and what they run, nothing else.
add_custom_target(safedrive_tsan_tests)
add_dependencies(safedrive_tsan_tests safedrive ${SAFEDRIVE_TSAN_TESTS})

# The fuzz readers (fuzz/readers/*.cpp) run on their seeds and former crashes in the normal suite.
file(GLOB _fuzz_readers CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/fuzz/readers/*.cpp")
target_sources(test_fuzz_regressions PRIVATE "${PROJECT_SOURCE_DIR}/fuzz/support.cpp" ${_fuzz_readers})

# test_display finds its window on the X server (Xvfb) and closes it as a window manager would, through xcb.
target_link_libraries(test_display PRIVATE PkgConfig::XCB)
