// One line from a live gpsd (io/poses/gpsd_json.h gpsdTpvToSample, what io/gpsd_source.cpp hands every line
// of the socket to): `safedrive run --gps`.
#include "../support.h"
#include "io/poses/gpsd_json.h"

SD_FUZZ_READER(gpsd_tpv) {
  std::string field;
  sd::gpsdTpvToSample(data, &field);
}
