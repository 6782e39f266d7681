// Camera calibration YAML (CameraIntrinsics::loadCalibration, src/core/camera.cpp): `camera.calibration`,
// read by the undistortion of replay and run and by align.
#include "../support.h"
#include "core/camera.h"

SD_FUZZ_READER(calibration_yaml) {
  sd::CameraIntrinsics::loadCalibration(sd::fuzz::writeScratch("calibration.yaml", data));
}
