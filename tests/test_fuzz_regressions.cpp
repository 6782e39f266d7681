// Every fuzz reader (fuzz/readers/*.cpp, linked in here) on every committed input: the seeds in
// fuzz/corpus/NAME/ and the inputs that once crashed it in fuzz/regressions/NAME/ (each fixed, kept so that
// it stays fixed). Each must end in a return or a std::exception (the clean error); a crash or a sanitizer
// report fails the test (this runs in the release and the asan suites).
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "../fuzz/support.h"
#include "io/image_io.h"

namespace fs = std::filesystem;

namespace {

std::vector<fs::path> inputsOf(const fs::path& dir) {
  std::vector<fs::path> files;
  if (fs::is_directory(dir))
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file()) files.push_back(e.path());
  return files;
}

std::string bytesOf(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace

TEST_CASE("fuzz readers: every seed and every former crash ends cleanly") {
  const fs::path root = fs::path(SAFEDRIVE_SOURCE_DIR) / "fuzz";
  const auto& readers = sd::fuzz::readers();
  // As many readers as files in fuzz/readers/: a reader that did not register would be tested by nothing.
  REQUIRE(readers.size() == inputsOf(root / "readers").size());
  for (const auto& [name, reader] : readers) {
    const auto seeds = inputsOf(root / "corpus" / name);
    CHECK_MESSAGE(!seeds.empty(), "no seeds in fuzz/corpus/" << name);
    auto inputs = seeds;
    for (const auto& p : inputsOf(root / "regressions" / name)) inputs.push_back(p);
    for (const auto& p : inputs) {
      INFO(name << " <- " << p.string());
      std::string error;
      sd::fuzz::runReader(reader, bytesOf(p), &error);
      // A clean error says what is wrong: never an empty message.
      if (!error.empty()) CHECK(error.find_first_not_of(" \n") != std::string::npos);
    }
  }
}

TEST_CASE("fuzz readers: the seeds are valid inputs each reader accepts") {
  // The seeds are the fuzzer's starting points into the readers' accepting paths, except the ones named
  // bad_* (an input the reader must refuse) and the image of a format SafeDrive does not read.
  const fs::path root = fs::path(SAFEDRIVE_SOURCE_DIR) / "fuzz";
  for (const auto& [name, reader] : sd::fuzz::readers())
    for (const auto& p : inputsOf(root / "corpus" / name)) {
      const std::string file = p.filename().string();
      std::string error;
      sd::fuzz::runReader(reader, bytesOf(p), &error);
      if (file.rfind("bad_", 0) == 0)
        CHECK_MESSAGE(!error.empty(), name << " accepted " << file);
      else
        CHECK_MESSAGE(error.empty(), name << " refused " << file << ": " << error);
    }
}

TEST_CASE("images: the pixel limit is applied to the header, before decoding") {
  // A real 32x24 PNG whose header (with its CRC) claims 60000 x 60000 pixels: 10 GiB decoded.
  const fs::path root = fs::path(SAFEDRIVE_SOURCE_DIR) / "fuzz" / "corpus" / "image";
  const std::string huge = bytesOf(root / "bad_huge_header.png");
  const std::vector<unsigned char> bytes(huge.begin(), huge.end());
  std::string format;
  const auto size = sd::imageHeaderSize(bytes, &format);
  REQUIRE(size.has_value());
  CHECK(format == "PNG");
  CHECK(size->width == 60000);
  CHECK(size->height == 60000);
  std::string why;
  CHECK(sd::loadImage((root / "bad_huge_header.png").string(), &why).empty());
  CHECK(why.find("60000x60000") != std::string::npos);
  CHECK(why.find("limit") != std::string::npos);

  // The header sizes of the other seeds are those of the picture decoded (32x24, ffmpeg's testsrc).
  for (const char* f : {"small.png", "small.jpg", "small.ppm", "small.bmp", "gray.pgm"}) {
    INFO(f);
    const std::string s = bytesOf(root / f);
    const auto header = sd::imageHeaderSize(std::vector<unsigned char>(s.begin(), s.end()));
    REQUIRE(header.has_value());
    const cv::Mat img = sd::loadImage((root / f).string(), &why);
    REQUIRE(!img.empty());
    CHECK(header->width == img.cols);
    CHECK(header->height == img.rows);
    CHECK(img.cols == 32);
    CHECK(img.rows == 24);
  }
}
