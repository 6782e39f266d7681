// GoPro GPS5.csv converter (src/io/pose_log.cpp).
#include "../support.h"
#include "io/pose_log.h"

SD_FUZZ_READER(gopro_gps5) { sd::poseLogFromGoProGps5(sd::fuzz::writeScratch("GPS5.csv", data)); }
