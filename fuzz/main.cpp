// libFuzzer entry point of one fuzz executable (fuzz/CMakeLists.txt links it with exactly one reader).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const sd::fuzz::Reader reader = [] {
    if (sd::fuzz::readers().size() != 1) {
      std::fprintf(stderr, "fuzz: %zu readers linked into one target, need exactly 1\n",
                   sd::fuzz::readers().size());
      std::abort();
    }
    return sd::fuzz::readers().begin()->second;
  }();
  sd::fuzz::runReader(reader, std::string(reinterpret_cast<const char*>(data), size));
  return 0;
}
