// IMU / orientation input (io/imu_input.h): pitch and roll from an attitude CSV, an orientation quaternion
// (body FRD -> NED) or accelerometer gravity (FRD), against angles the test chooses.
#include <doctest/doctest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <numbers>
#include <random>

#include "io/imu_input.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

/// body FRD -> NED for yaw, pitch (nose up), roll (right side down): R = Rz(yaw) Ry(pitch) Rx(roll)
Eigen::Quaterniond frdToNed(double yaw_deg, double pitch_deg, double roll_deg) {
  return Eigen::AngleAxisd(yaw_deg * kDeg, Eigen::Vector3d::UnitZ()) *
         Eigen::AngleAxisd(pitch_deg * kDeg, Eigen::Vector3d::UnitY()) *
         Eigen::AngleAxisd(roll_deg * kDeg, Eigen::Vector3d::UnitX());
}

/// The specific force an accelerometer at rest reads in body FRD axes: minus gravity (NED down) in the body.
Eigen::Vector3d restingForce(double pitch_deg, double roll_deg) {
  const Eigen::Matrix3d R = frdToNed(0, pitch_deg, roll_deg).toRotationMatrix();
  return R.transpose() * Eigen::Vector3d(0, 0, -9.80665);
}
}  // namespace

TEST_CASE("imu quaternion FRD->NED: pitch and roll recovered whatever the yaw, nose up is positive pitch") {
  for (double yaw : {0.0, 37.0, 181.0, -95.0})
    for (double pitch : {-12.0, 0.0, 3.5, 20.0})
      for (double roll : {-8.0, 0.0, 2.0, 15.0}) {
        const Eigen::Quaterniond q = frdToNed(yaw, pitch, roll);
        double p = 0, r = 0;
        quaternionPitchRoll(q.w(), q.x(), q.y(), q.z(), p, r);
        CHECK(p == doctest::Approx(pitch).epsilon(1e-9));
        CHECK(r == doctest::Approx(roll).epsilon(1e-9));
      }
  // nose up: the body's forward axis points up (NED z negative)
  const Eigen::Vector3d fwd = frdToNed(0, 10, 0) * Eigen::Vector3d::UnitX();
  CHECK(fwd.z() < 0);
  // right side down: the body's right axis points down (NED z positive)
  const Eigen::Vector3d right = frdToNed(0, 0, 10) * Eigen::Vector3d::UnitY();
  CHECK(right.z() > 0);
}

TEST_CASE("imu accelerometer FRD: gravity gives pitch and roll, the window is trailing (no look-ahead)") {
  double p = 0, r = 0;
  const Eigen::Vector3d f = restingForce(4, -3);
  gravityPitchRoll(f.x(), f.y(), f.z(), p, r);
  CHECK(p == doctest::Approx(4).epsilon(1e-9));
  CHECK(r == doctest::Approx(-3).epsilon(1e-9));

  // 100 Hz with noise: 2 deg nose up until t = 5 s, then 6 deg
  const fs::path csv = tempDir("imu") / "accel.csv";
  {
    std::ofstream out(csv);
    out << "t_s,ax,ay,az,temp_c\n";
    std::mt19937 rng(3);
    std::normal_distribution<double> noise(0, 0.1);  // the mean of 50 samples: 0.08 deg of pitch (1 sigma)
    for (int i = 0; i < 1000; ++i) {
      const double t = i * 0.01;
      const Eigen::Vector3d g = restingForce(t < 5 ? 2 : 6, 1);
      out << t << "," << g.x() + noise(rng) << "," << g.y() + noise(rng) << "," << g.z() + noise(rng)
          << ",21\n";
    }
  }
  ImuInputOptions opt;
  opt.accel_window_s = 0.5;
  const ImuLog log = readImuInput(csv.string(), opt);
  REQUIRE(log.samples.size() == 1000);
  for (const ImuSample& s : log.samples) {
    CAPTURE(s.t_s);
    if (s.t_s > 0.5 && s.t_s < 5) {  // a full window before the step, and none of it after
      CHECK(std::abs(s.pitch_deg - 2) < 0.4);
      CHECK(std::abs(s.roll_deg - 1) < 0.4);
    }
    if (s.t_s > 5.55) CHECK(std::abs(s.pitch_deg - 6) < 0.4);
  }

  // braking at 1 m/s^2 reads as 5.8 deg of nose-down pitch unless the speed log takes it out
  const fs::path brake = tempDir("imu_brake") / "accel.csv";
  PoseLog speeds;
  {
    std::ofstream out(brake);
    out << "t_s,ax,ay,az\n";
    for (int i = 0; i < 500; ++i) {
      const double t = i * 0.01;
      const Eigen::Vector3d g = restingForce(0, 0);
      out << t << "," << g.x() - 1.0 << "," << g.y() << "," << g.z() << "\n";
    }
    for (int k = 0; k <= 5; ++k) {
      PoseSample s;
      s.t_s = k;
      s.speed_mps = 20.0 - k;
      speeds.samples.push_back(s);
    }
  }
  const ImuLog raw = readImuInput(brake.string());
  CHECK(raw.samples.back().pitch_deg == doctest::Approx(-5.8).epsilon(0.02));
  opt.speed_log = &speeds;
  const ImuLog corrected = readImuInput(brake.string(), opt);
  CHECK(std::abs(corrected.samples.back().pitch_deg) < 0.1);
}

TEST_CASE("imu input: the layout by its header, errors name file, line and column") {
  const fs::path dir = tempDir("imu_layouts");
  std::ofstream(dir / "att.csv") << "t_s,pitch_deg,roll_deg\n0,1.5,-0.5\n0.1,1.6,-0.4\n";
  const ImuLog att = readImuInput((dir / "att.csv").string());
  REQUIRE(att.samples.size() == 2);
  CHECK(att.samples[1].pitch_deg == 1.6);
  const Eigen::Quaterniond q = frdToNed(90, 5, -2);
  std::ofstream(dir / "quat.csv") << "t_s,qw,qx,qy,qz\n0," << q.w() << "," << q.x() << "," << q.y() << ","
                                  << q.z() << "\n";
  const ImuLog quat = readImuInput((dir / "quat.csv").string());
  CHECK(quat.samples[0].pitch_deg == doctest::Approx(5).epsilon(1e-5));
  CHECK(quat.samples[0].roll_deg == doctest::Approx(-2).epsilon(1e-5));

  std::ofstream(dir / "notunit.csv") << "t_s,qw,qx,qy,qz\n0,1,0,0,0\n0.1,0.5,0,0,0\n";
  CHECK(errorOf([&] {
          readImuInput((dir / "notunit.csv").string());
        }).find((dir / "notunit.csv").string() + ":3:2 (qw): the quaternion's length is 0.5") == 0);
  std::ofstream(dir / "back.csv") << "t_s,ax,ay,az\n1,0,0,-9.8\n0.5,0,0,-9.8\n";
  CHECK(errorOf([&] {
          readImuInput((dir / "back.csv").string());
        }).find(":3:1 (t_s): t_s 0.5 does not increase") != std::string::npos);
  std::ofstream(dir / "g.csv") << "t_s,ax,ay,az\n0,0,0,-1.0e-3\n";
  CHECK(errorOf([&] { readImuInput((dir / "g.csv").string()); }).find("not an accelerometer in m/s^2") !=
        std::string::npos);
  std::ofstream(dir / "other.csv") << "time,x,y,z\n0,0,0,0\n";
  const std::string err = errorOf([&] { readImuInput((dir / "other.csv").string()); });
  CHECK(err.find((dir / "other.csv").string() + ":1: not an IMU log (columns: time,x,y,z)") == 0);
  CHECK(err.find("t_s,qw,qx,qy,qz") != std::string::npos);
}
