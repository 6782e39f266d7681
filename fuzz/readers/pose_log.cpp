// Pose logs (`t_s,lat,lon[,alt_m,heading_deg,...]`, src/io/pose_log.cpp): `safedrive replay --poses`.
#include "io/pose_log.h"

#include "../support.h"

SD_FUZZ_READER(pose_log) { sd::readPoseLog(sd::fuzz::writeScratch("poses.log.csv", data)); }
