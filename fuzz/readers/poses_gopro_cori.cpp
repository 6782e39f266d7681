// GoPro CORI.csv, the camera's orientation quaternion stream that gives pitch and roll
// (src/io/poses/gopro.cpp): `replay --poses` with the telemetry folder.
#include "../support.h"
#include "io/poses/gopro.h"

SD_FUZZ_READER(poses_gopro_cori) { sd::goProCoriToImu(data, "CORI.csv", 0.0, 1.0, 0.0); }
