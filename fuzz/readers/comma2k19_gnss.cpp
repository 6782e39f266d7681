// comma2k19 gnss_ublox.csv converter (src/io/pose_log.cpp), the real drive's GNSS log.
#include "../support.h"
#include "io/pose_log.h"

SD_FUZZ_READER(comma2k19_gnss) {
  sd::poseLogFromComma2k19Gnss(sd::fuzz::writeScratch("gnss_ublox.csv", data));
}
