cmake_minimum_required(VERSION 3.25)
project(SafeDrive VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(SAFEDRIVE_WERROR "Treat compiler warnings as errors" OFF)
option(SAFEDRIVE_BUILD_TESTS "Build the doctest suite" ON)
option(SAFEDRIVE_UNITY "Compile each library as a few unity files (a cold build in about half the time)" ON)
option(SAFEDRIVE_FUZZ "Build the libFuzzer targets in fuzz/ (clang only: the fuzz preset, tools/fuzz.sh)" OFF)
set(SAFEDRIVE_SANITIZE "" CACHE STRING "Sanitizers to enable: address,undefined | thread | empty")

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

# lld links the 60 executables about 5x faster than ld.bfd (one test: 8.4 s -> 1.7 s, measured on the 2-core
# machine), a large part of a cold build; used where it is installed (tools/bootstrap.sh installs it).
include(CheckLinkerFlag)
check_linker_flag(CXX "-fuse-ld=lld" SAFEDRIVE_HAVE_LLD)
if(SAFEDRIVE_HAVE_LLD)
  add_link_options(-fuse-ld=lld)
endif()

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d video videoio highgui)
find_package(TBB REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CURL REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBV4L2 REQUIRED IMPORTED_TARGET libv4l2)  # the V4L2 camera source (src/io/v4l2_camera.cpp)
# `--display` (src/pipeline/display_sink.cpp): the X server is probed with xcb before highgui (Qt 5) is called,
# which aborts the process when it cannot connect.
pkg_check_modules(XCB REQUIRED IMPORTED_TARGET xcb)
find_library(GEOGRAPHICLIB_LIBRARY NAMES Geographic GeographicLib REQUIRED)
find_path(GEOGRAPHICLIB_INCLUDE_DIR GeographicLib/Geodesic.hpp REQUIRED)
find_path(CONCURRENTQUEUE_INCLUDE_DIR NAMES concurrentqueue/moodycamel/concurrentqueue.h concurrentqueue.h
          PATH_SUFFIXES concurrentqueue REQUIRED)

add_library(safedrive_warnings INTERFACE)
target_compile_options(safedrive_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow=local -Wno-deprecated-enum-enum-conversion)
if(SAFEDRIVE_WERROR)
  target_compile_options(safedrive_warnings INTERFACE -Werror)
endif()
if(SAFEDRIVE_SANITIZE)
  add_compile_options(-fsanitize=${SAFEDRIVE_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${SAFEDRIVE_SANITIZE})
endif()

# One static library per source folder; every .cpp in the folder belongs to it.
function(safedrive_library name dir)
  file(GLOB _srcs CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/${dir}/*.cpp")
  list(FILTER _srcs EXCLUDE REGEX ".*/main\\.cpp$")
  if(_srcs)
    add_library(${name} STATIC ${_srcs})
    target_include_directories(${name} PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/src")
    target_link_libraries(${name} PRIVATE safedrive_warnings)
    # Unity files of 8 sources: the headers every file includes (OpenCV, Eigen, CLI11, nlohmann/json) are
    # compiled, and their inline code generated, once per batch instead of once per file. Measured on the
    # 2-core machine, cold, -O2 -g, idle: the five libraries in 2 min 16 s instead of 5 min 21 s. A source
    # changed rebuilds its batch; -DSAFEDRIVE_UNITY=OFF builds file by file. (A precompiled header was
    # tried and gave nothing: parsing is not where the time goes, code generation and debug info are.)
    set_target_properties(${name} PROPERTIES UNITY_BUILD ${SAFEDRIVE_UNITY} UNITY_BUILD_BATCH_SIZE 8)
  else()  # a folder with headers only (so far)
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE "${CMAKE_CURRENT_SOURCE_DIR}/src")
  endif()
endfunction()

# Links a folder library whether it is a static or (headers only) an interface library.
function(safedrive_link name)
  get_target_property(_type ${name} TYPE)
  if(_type STREQUAL "INTERFACE_LIBRARY")
    target_link_libraries(${name} INTERFACE ${ARGN})
  else()
    target_link_libraries(${name} PUBLIC ${ARGN})
  endif()
endfunction()

safedrive_library(sd_core core)
target_include_directories(sd_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS} ${GEOGRAPHICLIB_INCLUDE_DIR}
                                                 ${CONCURRENTQUEUE_INCLUDE_DIR})
target_link_libraries(sd_core PUBLIC ${OpenCV_LIBS} TBB::tbb Eigen3::Eigen nlohmann_json::nlohmann_json ${GEOGRAPHICLIB_LIBRARY}
                                     Threads::Threads)
safedrive_library(sd_io io)
# The pose-log readers, one module per format (src/io/poses/), belong to sd_io.
file(GLOB _pose_readers CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/io/poses/*.cpp")
target_sources(sd_io PRIVATE ${_pose_readers})
safedrive_link(sd_io sd_core CURL::libcurl OpenSSL::Crypto SQLite::SQLite3)
safedrive_library(sd_stages stages)
safedrive_link(sd_stages sd_core sd_io)
safedrive_library(sd_sim sim)
safedrive_link(sd_sim sd_core sd_io)
# The runtime: configuration, relocalizer, pipeline (sequential runner and flow graph), sinks, view cache.
safedrive_library(sd_pipeline pipeline)
safedrive_link(sd_pipeline sd_stages sd_io sd_core opencv_highgui PkgConfig::XCB)
# The CLI commands.
safedrive_library(sd_app app)
safedrive_link(sd_app sd_pipeline sd_stages sd_sim sd_io sd_core CLI11::CLI11)
target_link_libraries(sd_io PUBLIC PkgConfig::LIBV4L2)  # the V4L2 camera source (src/io/v4l2_camera.cpp)
# config/default.yaml is compiled in: it is what every command uses when no --config is given.
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/config/default.yaml" SAFEDRIVE_DEFAULT_YAML)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/config/default.yaml")
configure_file(src/pipeline/default_config.cpp.in "${CMAKE_BINARY_DIR}/generated/default_config.cpp" @ONLY)
target_sources(sd_pipeline PRIVATE "${CMAKE_BINARY_DIR}/generated/default_config.cpp")

add_executable(safedrive src/app/main.cpp)
target_link_libraries(safedrive PRIVATE sd_app safedrive_warnings)

# Benchmarks: every tools/bench_*.cpp is an executable of that name.
file(GLOB _benches CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tools/bench_*.cpp")
foreach(_b ${_benches})
  get_filename_component(_n ${_b} NAME_WE)
  add_executable(${_n} ${_b})
  target_link_libraries(${_n} PRIVATE sd_app safedrive_warnings)
  get_filename_component(_shared_data "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
  target_compile_definitions(${_n} PRIVATE SAFEDRIVE_DATA_DIR="${_shared_data}" SAFEDRIVE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()

if(SAFEDRIVE_BUILD_TESTS OR SAFEDRIVE_FUZZ)
  enable_testing()
endif()
if(SAFEDRIVE_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(SAFEDRIVE_FUZZ)
  add_subdirectory(fuzz)
endif()
