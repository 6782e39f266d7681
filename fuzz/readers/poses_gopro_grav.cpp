// GoPro GRAV.csv, the camera's gravity vector stream that gives pitch and roll (src/io/poses/gopro.cpp):
// `replay --poses` with the telemetry folder.
#include "../support.h"
#include "io/poses/gopro.h"

SD_FUZZ_READER(poses_gopro_grav) { sd::goProGravToImu(data, "GRAV.csv"); }
