#include "app/cached_views.h"

namespace sd {

namespace {
std::size_t bytesOf(const cv::Mat& m) { return m.empty() ? 0 : m.total() * m.elemSize(); }
}  // namespace

ViewPrefetcher::Prepared prepareView(View&& view, const FeatureMatcher& matcher, const LaneDetector& lanes) {
  ViewPrefetcher::Prepared out;
  auto pv = std::make_shared<PreparedView>();
  pv->view = std::move(view);
  pv->features = matcher.extract(pv->view.image);
  auto det = std::make_shared<LaneDetection>(lanes.detect(pv->view.image));
  out.bytes = bytesOf(pv->view.image) + bytesOf(pv->features.descriptors) +
              pv->features.points.size() * sizeof(cv::Point2f) + bytesOf(det->marker_mask) +
              bytesOf(det->edge_mask) + sizeof(PreparedView);
  pv->lanes = std::move(det);
  out.value = std::move(pv);
  return out;
}

std::shared_ptr<const LaneDetection> lanesOf(const PreparedView& view, const LaneDetector& detector) {
  if (view.lanes) return view.lanes;
  return std::make_shared<LaneDetection>(detector.detect(view.view.image));
}

PreparedViewPtr CachedViewProvider::get(const ViewRequest& req, std::string* why) const {
  const std::string key = source_.viewKey(req);
  if (key.empty()) {
    if (why) *why = source_.fetch(req).reason;
    return nullptr;
  }
  ViewPrefetcher::Got got = prefetcher_.get(key);
  if (got.status == PrefetchStatus::kHit && got.value) return got.value;
  // A miss, a late view (still on the I/O thread) or a recent failure: prepare it here, so scoring goes on.
  ViewResult r = source_.fetch(req);
  if (!r.view) {
    if (why) *why = r.reason;
    return nullptr;
  }
  ViewPrefetcher::Prepared p = prepareView(std::move(*r.view), matcher_, lanes_);
  prefetcher_.cache().put(key, p.value, p.bytes);
  return p.value;
}

}  // namespace sd
