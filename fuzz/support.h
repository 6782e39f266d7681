#pragma once
// The fuzz harness (tools/fuzz.sh, ctest label "fuzz"): one reader of outside data per file in fuzz/readers/,
// registered by name with SD_FUZZ_READER. The same readers are linked into tests/test_fuzz_regressions, which
// feeds them every file of fuzz/regressions/NAME/ and fuzz/corpus/NAME/ in the normal suite.
//
// A reader gets the fuzzer's bytes, hands them to the project's code the way a user's file would reach it (as
// a file in a scratch folder, when the code reads paths) and returns. A std::exception is the clean error a
// bad input must end in (the harness catches it); a crash, a sanitizer report, a hang or an exception of
// another type is a finding.
//
// Adding a reader: fuzz/readers/NAME.cpp with `SD_FUZZ_READER(NAME) { ... }` and a few seeds in
// fuzz/corpus/NAME/; fuzz/CMakeLists.txt picks both up by themselves.
#include <map>
#include <string>

namespace sd::fuzz {

using Reader = void (*)(const std::string& data);

/// Every reader linked into this executable, by name.
std::map<std::string, Reader>& readers();

struct Registration {
  Registration(const char* name, Reader reader) { readers()[name] = reader; }
};

/// A scratch folder of this process (created once, removed at exit; readers overwrite their files).
const std::string& scratchDir();
/// Writes `data` to scratchDir()/relative (creating folders) and returns the full path.
std::string writeScratch(const std::string& relative, const std::string& data);

/// Runs a reader on `data`: returns when it returned or threw a std::exception (a clean error; its message in
/// *error). An exception of another type escapes and ends the process: a finding.
bool runReader(Reader reader, const std::string& data, std::string* error = nullptr);

}  // namespace sd::fuzz

#define SD_FUZZ_READER(name)                                                                    \
  static void sdFuzzReader_##name(const std::string& data);                                     \
  static const ::sd::fuzz::Registration sdFuzzRegistration_##name(#name, &sdFuzzReader_##name); \
  static void sdFuzzReader_##name(const std::string& data)
