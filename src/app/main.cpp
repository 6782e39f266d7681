#include <cstdio>
#include <exception>

#include "app/cli.h"

int main(int argc, char** argv) {
  try {
    return sd::runCli(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "safedrive: %s\n", e.what());
    return 1;
  }
}
