// comma2k19 imu_accelerometer.csv converter (src/io/pose_log.cpp), against a fixed speed log (8 m/s over the
// seeds' times).
#include "../support.h"
#include "io/pose_log.h"

SD_FUZZ_READER(comma2k19_accel) {
  sd::PoseLog speed;
  speed.source = "fuzz speed log";
  for (double t : {46408.0, 46408.5, 46409.0, 46409.5}) {
    sd::PoseSample s;
    s.t_s = t;
    s.lat_deg = 37.72;
    s.lon_deg = -122.47;
    s.speed_mps = 8.0;
    speed.samples.push_back(s);
  }
  sd::imuLogFromComma2k19Accel(sd::fuzz::writeScratch("imu_accelerometer.csv", data), speed);
}
