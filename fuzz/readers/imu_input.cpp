// IMU / orientation logs in any of their layouts (attitude, quaternion, accelerometer; src/io/imu_input.cpp):
// `safedrive run --imu`.
#include "../support.h"
#include "io/imu_input.h"

SD_FUZZ_READER(imu_input) { sd::readImuInput(sd::fuzz::writeScratch("imu_input.csv", data)); }
