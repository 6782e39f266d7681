// Pose logs (`t_s,lat,lon[,alt_m,heading_deg,...]`, src/io/pose_log.cpp): `safedrive replay --poses`.
#include "../support.h"
#include "io/pose_log.h"

SD_FUZZ_READER(pose_log) { sd::readPoseLog(sd::fuzz::writeScratch("poses.log.csv", data)); }
