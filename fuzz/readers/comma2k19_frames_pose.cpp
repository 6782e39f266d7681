// comma2k19 frames_pose.csv (ECEF position + quaternion per frame, src/io/pose_log.cpp).
#include "../support.h"
#include "io/pose_log.h"

SD_FUZZ_READER(comma2k19_frames_pose) {
  sd::readComma2k19FramesPose(sd::fuzz::writeScratch("frames_pose.csv", data));
}
