// Images (src/io/image_io.cpp): `safedrive align --live/--db-image`, a database folder's images. The header's
// size is checked against the pixel limit before anything is decoded.
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "../support.h"
#include "io/image_io.h"

SD_FUZZ_READER(image) {
  std::string why;
  const cv::Mat img = sd::loadImage(sd::fuzz::writeScratch("image.bin", data), &why);
  if (!img.empty()) return;
  if (why.empty()) {  // a failure that says nothing is a finding too
    std::fprintf(stderr, "fuzz image: loadImage returned no image and no reason\n");
    std::abort();
  }
  throw std::runtime_error(why);  // the clean error (as loadImageOrThrow)
}
