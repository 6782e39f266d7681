# Fails the build of a test executable when one of its doctest test cases has a ';' in its name.
# Why: doctest_discover_tests reads the names from `--list-test-cases` into a CMake list, so a ';' splits one
# name into two ctest tests whose --test-case filters match nothing; doctest then runs 0 cases and exits 0,
# and the test "passes" without running.
# Run as a POST_BUILD step (tests/CMakeLists.txt):
#   cmake -D TEST_EXECUTABLE=<exe> -D TEST_SOURCE=<tests/test_x.cpp> -P check_test_names.cmake
execute_process(COMMAND "${TEST_EXECUTABLE}" --list-test-cases --no-version OUTPUT_VARIABLE _out
                RESULT_VARIABLE _rc)
if(NOT _rc EQUAL 0)
  message(FATAL_ERROR "${TEST_EXECUTABLE} --list-test-cases failed (${_rc}):\n${_out}")
endif()
# Keep every ';' out of CMake's list handling: mark them, split the output into lines, restore them in messages.
string(REPLACE ";" "<semicolon>" _out "${_out}")
string(REPLACE "\n" ";" _lines "${_out}")
set(_bad "")
foreach(_line IN LISTS _lines)
  if(_line MATCHES "<semicolon>")
    string(REPLACE "<semicolon>" ";" _name "${_line}")
    string(APPEND _bad "\n  ${TEST_SOURCE}: TEST_CASE(\"${_name}\")")
  endif()
endforeach()
if(_bad)
  message(FATAL_ERROR
          "doctest test case names with ';' (ctest would split each into two tests that run nothing; "
          "use ',' or ':' instead):${_bad}")
endif()
