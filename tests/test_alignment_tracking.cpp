// Tracking of the database -> live alignment and its temporal state (issue 8): the tracker recovers a known
// alignment from a perturbed prediction on a real road image and refuses unrelated content; the state's
// confidence decays with its half-life, the overlay fades and then the alignment is lost.
#include <doctest/doctest.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/homography.h"
#include "stages/alignment_state.h"
#include "stages/alignment_tracker.h"
#include "test_support.h"

using namespace sd;

namespace {

cv::Mat roadImage() {
  const cv::Mat img = cv::imread(test::dataPath("udacity-advanced/test_images/test1.jpg"));
  REQUIRE_MESSAGE(!img.empty(), "missing " << test::dataPath("udacity-advanced/test_images/test1.jpg"));
  cv::Mat small;
  cv::resize(img, small, cv::Size(640, 360), 0, 0, cv::INTER_AREA);
  return small;
}

AlignmentTrackerOptions trackOn() {
  AlignmentTrackerOptions o;
  o.enabled = true;
  return o;
}

}  // namespace

TEST_CASE("alignment tracker: a prediction a few pixels off is refined to the true alignment on the road") {
  const cv::Mat db = roadImage();
  // The live camera moved a little: a homography with a shift, a small rotation and some perspective.
  const cv::Matx33d H_true(1.02, 0.01, 7.0, -0.008, 1.01, -5.0, 2e-5, 1e-5, 1.0);
  cv::Mat live;
  cv::warpPerspective(db, live, cv::Mat(H_true), db.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  // The prediction (the previous alignment carried by the frame-to-frame motion) is off by several pixels.
  const cv::Matx33d off(1, 0, 5.0, 0, 1, -4.0, 0, 0, 1);
  const cv::Matx33d H_pred = normalizeH(off * H_true);
  AlignmentTracker tracker(trackOn());
  tracker.setFrame(1, live);
  const double before = tracker.roadShift(H_pred, H_true, db.size());
  const TrackResult r = tracker.track("db", db, H_pred);
  REQUIRE_MESSAGE(r.ok, r.reason);
  const double after = tracker.roadShift(r.H, H_true, db.size());
  MESSAGE("road error " << before << " px predicted, " << after << " px tracked, correlation "
                        << r.correlation << ", " << r.time_ms << " ms");
  CHECK(before > 5.0);
  CHECK(after < 1.0);
  CHECK(r.correlation > 0.9);
  CHECK(r.shift_px == doctest::Approx(tracker.roadShift(r.H, H_pred, db.size())));
  // Again on the next frame (the database image is prepared once): a few milliseconds.
  tracker.setFrame(2, live);
  const TrackResult again = tracker.track("db", db, H_pred);
  MESSAGE("tracking again: " << again.time_ms << " ms");
  CHECK(again.ok);
  CHECK(again.H == r.H);
  // The true alignment scores clearly higher than one 15 px off (a relocalization refused or accepted
  // against tracking differs from it by more than reloc_consistency_px).
  const cv::Matx33d far_off = normalizeH(cv::Matx33d(1, 0, 12.0, 0, 1, -9.0, 0, 0, 1) * H_true);
  CHECK(tracker.score("db", db, H_true) > tracker.score("db", db, far_off) + 0.03);
}

TEST_CASE("alignment tracker: unrelated live content, a road outside the frame and a far jump are failures") {
  const cv::Mat db = roadImage();
  AlignmentTracker tracker(trackOn());
  SUBCASE("unrelated content (noise)") {
    cv::Mat noise(db.size(), CV_8UC3);
    cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
    tracker.setFrame(1, noise);
    const TrackResult r = tracker.track("db", db, cv::Matx33d::eye());
    CAPTURE(r.reason);
    CHECK_FALSE(r.ok);
    CHECK(r.H == cv::Matx33d::eye());  // the prediction is returned
    CHECK(r.correlation < 0.6);
  }
  SUBCASE("the predicted road lands outside the live frame") {
    tracker.setFrame(1, db);
    const TrackResult r = tracker.track("db", db, cv::Matx33d(1, 0, 0, 0, 1, 400, 0, 0, 1));
    CHECK_FALSE(r.ok);
    CHECK(r.reason.find("land in the live frame") != std::string::npos);
    CHECK(tracker.score("db", db, cv::Matx33d(1, 0, 0, 0, 1, 400, 0, 0, 1)) == -1);
  }
  SUBCASE("a refinement farther than max_shift_px from the prediction is refused") {
    AlignmentTrackerOptions o = trackOn();
    o.max_shift_px = 2;
    AlignmentTracker strict(o);
    strict.setFrame(1, db);
    const TrackResult r = strict.track("db", db, cv::Matx33d(1, 0, 6, 0, 1, 0, 0, 0, 1));
    CAPTURE(r.reason);
    CHECK_FALSE(r.ok);
    CHECK(r.shift_px > 2);
  }
  SUBCASE("invalid options") {
    AlignmentTrackerOptions o;
    o.working_scale = 0;
    CHECK_THROWS_AS(AlignmentTracker{o}, std::invalid_argument);
    o = {};
    o.reloc_every_frames = 0;
    CHECK_FALSE(o.check().empty());
  }
}

TEST_CASE(
    "alignment state: confidence decays by its half-life, the overlay fades, then the alignment is lost") {
  AlignmentStateOptions o;
  o.half_life_s = 0.5;
  o.fade_below = 0.5;
  o.lost_below = 0.2;
  AlignmentState s(o);
  CHECK_FALSE(s.active());
  CHECK_FALSE(s.usable());
  CHECK(s.opacity() == 0);
  CHECK(s.predicted(1.0) == 0);
  s.measured(10.0, 1.0);
  CHECK(s.usable());
  CHECK(s.opacity() == 1);
  CHECK(s.predicted(10.5) == doctest::Approx(0.5));  // one half-life
  CHECK(s.opacity() == doctest::Approx(1.0));
  CHECK(s.predicted(10.75) == doctest::Approx(std::exp2(-1.5)));  // from the measurement, not compounded
  CHECK(s.opacity() == doctest::Approx((std::exp2(-1.5) - 0.2) / 0.3));
  CHECK(s.opacity() > 0);
  CHECK(s.opacity() < 1);
  CHECK(s.sinceMeasured(10.75) == doctest::Approx(0.75));
  s.predicted(11.2);  // 0.5 * 2^-1.4 < 0.2: lost
  CHECK_FALSE(s.usable());
  CHECK(s.opacity() == 0);
  // A new measurement restores it; its quality is clamped to [0, 1].
  s.measured(12.0, 1.7);
  CHECK(s.confidence() == 1);
  CHECK(s.predicted(11.0) == 1);  // a time before the measurement: no decay
  s.reset();
  CHECK(s.confidence() == 0);
  CHECK_FALSE(s.usable());
  AlignmentStateOptions bad;
  bad.fade_below = 0.1;  // below lost_below
  CHECK_THROWS_AS(AlignmentState{bad}, std::invalid_argument);
}
