# libFuzzer targets (configure preset "fuzz": Debian's clang, -fsanitize=fuzzer-no-link plus ASan and UBSan on
# all of SafeDrive's code). Every fuzz/readers/NAME.cpp is the executable fuzz_NAME with seeds in
# fuzz/corpus/NAME/; ctest label "fuzz" runs each for SAFEDRIVE_FUZZ_SECONDS (60). New inputs that libFuzzer
# finds go to the build tree (build/fuzz/corpus/NAME), crashes to build/fuzz/artifacts/; a crash's input,
# once fixed, goes to fuzz/regressions/NAME/ where tests/test_fuzz_regressions runs it in the normal suite.
set(SAFEDRIVE_FUZZ_SECONDS 60 CACHE STRING "seconds each fuzz target runs under ctest -L fuzz")
add_library(sd_fuzz_support STATIC support.cpp)
target_link_libraries(sd_fuzz_support PUBLIC sd_app)
file(GLOB _readers CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/readers/*.cpp")
file(MAKE_DIRECTORY "${CMAKE_BINARY_DIR}/artifacts")
foreach(_r ${_readers})
  get_filename_component(_n ${_r} NAME_WE)
  add_executable(fuzz_${_n} main.cpp ${_r})
  target_link_libraries(fuzz_${_n} PRIVATE sd_fuzz_support)
  target_link_options(fuzz_${_n} PRIVATE -fsanitize=fuzzer)
  file(MAKE_DIRECTORY "${CMAKE_BINARY_DIR}/corpus/${_n}")
  # The build tree's corpus first: libFuzzer adds what it finds there and never writes into the seeds.
  add_test(NAME fuzz_${_n}
           COMMAND fuzz_${_n} -max_total_time=${SAFEDRIVE_FUZZ_SECONDS} -timeout=10 -rss_limit_mb=2048
                   -print_final_stats=1 -artifact_prefix=${CMAKE_BINARY_DIR}/artifacts/${_n}-
                   "${CMAKE_BINARY_DIR}/corpus/${_n}" "${CMAKE_CURRENT_SOURCE_DIR}/corpus/${_n}")
  math(EXPR _timeout "${SAFEDRIVE_FUZZ_SECONDS} + 120")
  set_tests_properties(fuzz_${_n} PROPERTIES LABELS fuzz TIMEOUT ${_timeout})
endforeach()
