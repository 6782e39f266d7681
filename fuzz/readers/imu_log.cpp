// IMU logs (`t_s,pitch_deg,roll_deg`, src/io/pose_log.cpp): `safedrive replay --imu`.
#include "../support.h"
#include "io/pose_log.h"

SD_FUZZ_READER(imu_log) { sd::readImuLog(sd::fuzz::writeScratch("imu.csv", data)); }
