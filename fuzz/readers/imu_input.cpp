// IMU / orientation logs in any of their layouts (attitude, quaternion, accelerometer; src/io/imu_input.cpp):
// `safedrive run --imu`.
#include "io/imu_input.h"

#include "../support.h"

SD_FUZZ_READER(imu_input) { sd::readImuInput(sd::fuzz::writeScratch("imu_input.csv", data)); }
