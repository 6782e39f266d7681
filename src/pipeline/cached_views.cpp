#include "pipeline/cached_views.h"

#include <chrono>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

#include "core/config.h"
#include "io/imagery_store.h"
#include "io/store_view_source.h"

namespace sd {

std::shared_ptr<ViewSource> openDatabase(const std::string& path, const SafeDriveConfig& cfg,
                                         std::shared_ptr<ProviderViewSource>* filled) {
  if (!cfg.provider.enabled()) return openViewSource(path, cfg.folder);
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::is_directory(path, ec) || (fs::exists(path, ec) && !ImageryStore::looksLikeStore(path)))
    throw std::runtime_error(path + ": provider.service=" + cfg.provider.service +
                             " fills an imagery store: --db must name a .sqlite store (created when "
                             "missing), not a folder or another file");
  auto p = std::make_shared<ProviderViewSource>(path, cfg.folder, cfg.provider,
                                                makeProvider(cfg.provider, cfg.streetview, cfg.mapillary));
  if (filled) *filled = p;
  return p;
}

namespace {

std::size_t bytesOf(const cv::Mat& m) { return m.empty() ? 0 : m.total() * m.elemSize(); }

template <class O>
std::string paramsKey(const char* kind, O o) {  // a copy: visit() takes a non-const reference
  ConfigDumper d;
  o.visit(d);
  std::uint64_t h = 1469598103934665603ULL;  // FNV-1a 64
  auto mix = [&h](const std::string& s) {
    for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
    h = (h ^ 0xffu) * 1099511628211ULL;  // a separator no text contains
  };
  for (const auto& [k, v] : d.items) {
    mix(k);
    mix(v);
  }
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s v%d %016llx", kind, kDerivedVersion, static_cast<unsigned long long>(h));
  return buf;
}

// Little-endian-agnostic byte writer/reader (the store is read by the machine that wrote it).
struct Writer {
  std::string out;
  template <class T>
  void pod(T v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void str(const std::string& s) {
    pod(static_cast<std::uint32_t>(s.size()));
    out += s;
  }
};

struct Reader {
  const std::string& in;
  std::size_t at = 0;
  bool ok = true;
  template <class T>
  T pod() {
    T v{};
    if (!ok || in.size() - at < sizeof v) {
      ok = false;
      return v;
    }
    std::memcpy(&v, in.data() + at, sizeof v);
    at += sizeof v;
    return v;
  }
  std::string str(std::size_t max) {
    const auto n = pod<std::uint32_t>();
    if (!ok || n > max || in.size() - at < n) {
      ok = false;
      return {};
    }
    std::string s = in.substr(at, n);
    at += n;
    return s;
  }
};

constexpr std::uint32_t kLanesMagic = 0x324c4453;  // "SDL2"
constexpr std::uint32_t kMaxItems = 1u << 20;

void putMask(Writer& w, const cv::Mat& m) {
  if (m.empty()) {
    w.str({});
    return;
  }
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", m, png, {cv::IMWRITE_PNG_COMPRESSION, 1}))
    throw std::runtime_error("lane mask: PNG encoding failed");
  w.str(std::string(png.begin(), png.end()));
}

bool getMask(Reader& r, cv::Mat* m) {
  const std::string png = r.str(64u << 20);
  if (!r.ok) return false;
  if (png.empty()) {
    *m = cv::Mat();
    return true;
  }
  std::vector<unsigned char> buf(png.begin(), png.end());
  *m = cv::imdecode(buf, cv::IMREAD_UNCHANGED);
  return !m->empty() && m->type() == CV_8UC1;
}

std::atomic<std::uint64_t> g_features_computed{0}, g_features_loaded{0}, g_lanes_computed{0},
    g_lanes_loaded{0}, g_saved{0}, g_save_failures{0}, g_compute_us{0}, g_load_us{0};

std::uint64_t usSince(std::chrono::steady_clock::time_point t0) {
  return static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count());
}

}  // namespace

std::string featureParamsKey(const FeatureMatcherOptions& o) { return paramsKey("features", o); }
std::string laneParamsKey(const LaneDetectorOptions& o) { return paramsKey("lanes", o); }

std::string encodeLanes(const LaneDetection& d) {
  Writer w;
  w.pod(kLanesMagic);
  putMask(w, d.marker_mask);
  putMask(w, d.edge_mask);
  putMask(w, d.class_mask);
  w.pod(static_cast<std::uint32_t>(d.lanes.size()));
  for (const auto& l : d.lanes) {
    w.pod(static_cast<std::uint32_t>(l.points.size()));
    for (const auto& p : l.points) {
      w.pod(p.x);
      w.pod(p.y);
    }
    w.str(l.color);
    w.str(l.style);
    w.pod(static_cast<std::uint8_t>(l.extended ? 1 : 0));
  }
  w.pod(static_cast<std::uint32_t>(d.markings.size()));
  for (const auto& m : d.markings) {
    w.pod(static_cast<std::uint8_t>(m.cls));
    w.str(m.color);
    w.pod(static_cast<std::int32_t>(m.box.x));
    w.pod(static_cast<std::int32_t>(m.box.y));
    w.pod(static_cast<std::int32_t>(m.box.width));
    w.pod(static_cast<std::int32_t>(m.box.height));
    w.pod(static_cast<std::uint32_t>(m.contour.size()));
    for (const auto& p : m.contour) {
      w.pod(static_cast<std::int32_t>(p.x));
      w.pod(static_cast<std::int32_t>(p.y));
    }
    w.pod(static_cast<std::int64_t>(m.area_px));
  }
  return std::move(w.out);
}

bool decodeLanes(const std::string& bytes, LaneDetection* d, std::string* why) {
  auto fail = [why](const char* w) {
    if (why) *why = w;
    return false;
  };
  Reader r{bytes};
  if (r.pod<std::uint32_t>() != kLanesMagic || !r.ok) return fail("not a lane detection (SDL2)");
  LaneDetection out;
  if (!getMask(r, &out.marker_mask) || !getMask(r, &out.edge_mask) || !getMask(r, &out.class_mask))
    return fail("a lane mask does not decode");
  const auto n_lanes = r.pod<std::uint32_t>();
  if (!r.ok || n_lanes > kMaxItems) return fail("bad lane count");
  for (std::uint32_t i = 0; i < n_lanes && r.ok; ++i) {
    LanePolyline l;
    const auto n = r.pod<std::uint32_t>();
    if (!r.ok || n > kMaxItems || (bytes.size() - r.at) / 8 < n) return fail("bad polyline");
    l.points.resize(n);
    for (auto& p : l.points) {
      p.x = r.pod<float>();
      p.y = r.pod<float>();
    }
    l.color = r.str(64);
    l.style = r.str(64);
    const auto extended = r.pod<std::uint8_t>();
    if (extended > 1) return fail("bad polyline flag");
    l.extended = extended == 1;
    out.lanes.push_back(std::move(l));
  }
  const auto n_marks = r.pod<std::uint32_t>();
  if (!r.ok || n_marks > kMaxItems) return fail("bad marking count");
  for (std::uint32_t i = 0; i < n_marks && r.ok; ++i) {
    RoadMarking m;
    const auto cls = r.pod<std::uint8_t>();
    if (cls > static_cast<std::uint8_t>(MarkingClass::kOther)) return fail("bad marking class");
    m.cls = static_cast<MarkingClass>(cls);
    m.color = r.str(64);
    m.box.x = r.pod<std::int32_t>();
    m.box.y = r.pod<std::int32_t>();
    m.box.width = r.pod<std::int32_t>();
    m.box.height = r.pod<std::int32_t>();
    const auto n = r.pod<std::uint32_t>();
    if (!r.ok || n > kMaxItems || (bytes.size() - r.at) / 8 < n) return fail("bad contour");
    m.contour.resize(n);
    for (auto& p : m.contour) {
      p.x = r.pod<std::int32_t>();
      p.y = r.pod<std::int32_t>();
    }
    m.area_px = static_cast<long>(r.pod<std::int64_t>());
    out.markings.push_back(std::move(m));
  }
  if (!r.ok) return fail("truncated");
  if (r.at != bytes.size()) return fail("trailing bytes");
  *d = std::move(out);
  return true;
}

DerivedCounters derivedCounters() {
  DerivedCounters c;
  c.features_computed = g_features_computed;
  c.features_loaded = g_features_loaded;
  c.lanes_computed = g_lanes_computed;
  c.lanes_loaded = g_lanes_loaded;
  c.saved = g_saved;
  c.save_failures = g_save_failures;
  c.compute_ms = static_cast<double>(g_compute_us.load()) / 1000.0;
  c.load_ms = static_cast<double>(g_load_us.load()) / 1000.0;
  return c;
}

nlohmann::json derivedJson() {
  const DerivedCounters c = derivedCounters();
  return {{"features_computed", c.features_computed},
          {"features_loaded", c.features_loaded},
          {"lanes_computed", c.lanes_computed},
          {"lanes_loaded", c.lanes_loaded},
          {"saved", c.saved},
          {"save_failures", c.save_failures},
          {"compute_ms", c.compute_ms},
          {"load_ms", c.load_ms}};
}

ViewPrefetcher::Prepared prepareView(View&& view, const FeatureMatcher& matcher, const LaneDetector& lanes,
                                     const ViewSource* source) {
  ViewPrefetcher::Prepared out;
  auto pv = std::make_shared<PreparedView>();
  pv->view = std::move(view);
  const auto* derived = dynamic_cast<const DerivedDataStore*>(source);
  const std::string& key = pv->view.key;
  auto save = [&](const char* kind, const std::string& params, const std::string& data) {
    if (derived->saveDerived(key, kind, params, data))
      ++g_saved;
    else
      ++g_save_failures;
  };

  // Features: loaded when made with these matcher options, else extracted (and kept).
  bool have_features = false;
  const std::string fparams = derived ? featureParamsKey(matcher.options()) : std::string();
  if (derived) {
    const auto t0 = std::chrono::steady_clock::now();
    if (const auto bytes = derived->loadDerived(key, "features", fparams)) {
      std::string why;
      if (decodeFeatures(*bytes, &pv->features.points, &pv->features.descriptors, &why)) {
        pv->features.image_size = pv->view.image.size();
        matcher.attachRobust(pv->features, pv->view.image);  // the robust tier is computed on need
        have_features = true;
        ++g_features_loaded;
        g_load_us += usSince(t0);
      }
    }
  }
  if (!have_features) {
    const auto t0 = std::chrono::steady_clock::now();
    pv->features = matcher.extract(pv->view.image);
    ++g_features_computed;
    g_compute_us += usSince(t0);
    if (derived) save("features", fparams, encodeFeatures(pv->features.points, pv->features.descriptors));
  }

  // Lanes: the same with the lane detector's options.
  std::shared_ptr<LaneDetection> det;
  const std::string lparams = derived ? laneParamsKey(lanes.options()) : std::string();
  if (derived) {
    const auto t0 = std::chrono::steady_clock::now();
    if (const auto bytes = derived->loadDerived(key, "lanes", lparams)) {
      auto d = std::make_shared<LaneDetection>();
      std::string why;
      if (decodeLanes(*bytes, d.get(), &why)) {
        det = std::move(d);
        ++g_lanes_loaded;
        g_load_us += usSince(t0);
      }
    }
  }
  if (!det) {
    const auto t0 = std::chrono::steady_clock::now();
    det = std::make_shared<LaneDetection>(lanes.detect(pv->view.image));
    ++g_lanes_computed;
    g_compute_us += usSince(t0);
    if (derived) {
      try {
        save("lanes", lparams, encodeLanes(*det));
      } catch (const std::exception&) {
        ++g_save_failures;
      }
    }
  }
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
  ViewPrefetcher::Prepared p = prepareView(std::move(*r.view), matcher_, lanes_, &source_);
  prefetcher_.cache().put(key, p.value, p.bytes);
  return p.value;
}

}  // namespace sd
