#include "io/provider_view_source.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/geodesy.h"
#include "core/trace.h"

namespace sd {

std::string StoreProviderOptions::check() const {
  if (service != "none" && service != "gsv" && service != "mapillary")
    return "service must be none, gsv or mapillary (got '" + service + "')";
  if (!(fill_distance_m > 0)) return "fill_distance_m must be > 0";
  if (!(fill_heading_diff_deg > 0 && fill_heading_diff_deg <= 180))
    return "fill_heading_diff_deg must be in (0, 180]";
  if (!(cell_m > 0)) return "cell_m must be > 0";
  if (!(cell_heading_deg > 0 && cell_heading_deg <= 360)) return "cell_heading_deg must be in (0, 360]";
  if (max_queued < 1) return "max_queued must be >= 1";
  if (!(retry_failed_s >= 0)) return "retry_failed_s must be >= 0";
  if (max_consecutive_failures < 1) return "max_consecutive_failures must be >= 1";
  if (!(pause_s >= 0)) return "pause_s must be >= 0";
  return {};
}

std::unique_ptr<ImageryProvider> makeProvider(const StoreProviderOptions& o, const StreetViewOptions& gsv,
                                              const MapillaryOptions& mly) {
  if (o.service == "gsv") return std::make_unique<StreetViewProvider>(gsv);
  if (o.service == "mapillary") return std::make_unique<MapillaryProvider>(mly);
  throw std::runtime_error("provider.service: '" + o.service +
                           "' names no network provider (gsv, mapillary)");
}

namespace {

std::unique_ptr<ImageryStore> openWriter(const std::string& path) {
  return std::make_unique<ImageryStore>(path, ImageryStore::Mode::kCreate);
}

}  // namespace

ProviderViewSource::ProviderViewSource(const std::string& path, const FolderSourceOptions& folder,
                                       StoreProviderOptions options,
                                       std::unique_ptr<ImageryProvider> provider)
    : log([](const std::string& m) { std::fprintf(stderr, "%s\n", m.c_str()); }),
      opt_(std::move(options)),
      writer_(openWriter(path)),
      store_(std::make_unique<StoreViewSource>(path, folder, true)),
      provider_(std::move(provider)) {
  if (const std::string why = opt_.check(); !why.empty()) throw std::invalid_argument("provider: " + why);
  if (!provider_) throw std::invalid_argument("provider: no provider given");
  service_ = provider_->describe();
  worker_ = std::thread([this] { run(); });
}

ProviderViewSource::~ProviderViewSource() {
  waitIdle();  // drain: what a run planned is stored (after stop() nothing is left: counted as cancelled)
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
    c_.cancelled += queue_.size();
    queue_.clear();
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

std::string ProviderViewSource::describe() const { return store_->describe() + " filled from " + service_; }

std::string ProviderViewSource::cellKey(const ViewRequest& req) const {
  // Metres north and east of (0, 0) by the local scale: cells of about cell_m (exact enough for a key).
  const double north = req.lat_deg * 111'320.0;
  const double east = req.lon_deg * 111'320.0 * std::cos(req.lat_deg * M_PI / 180.0);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%lld,%lld,%d", static_cast<long long>(std::floor(north / opt_.cell_m)),
                static_cast<long long>(std::floor(east / opt_.cell_m)),
                static_cast<int>(std::floor(wrap360(req.heading_deg) / opt_.cell_heading_deg)));
  return buf;
}

bool ProviderViewSource::want(const ViewRequest& req) const {
  if (!std::isfinite(req.lat_deg) || !std::isfinite(req.lon_deg) || !std::isfinite(req.heading_deg))
    return false;
  const std::string key = cellKey(req);
  const Nanos now = steadyNowNs();
  std::lock_guard<std::mutex> lock(mu_);
  if (stopping_ || denied_) return false;
  if (const auto it = cells_.find(key); it != cells_.end()) {
    if (!it->second.failed || now - it->second.at_ns < sToNs(opt_.retry_failed_s)) return false;
    cells_.erase(it);
  }
  if (queue_.size() >= static_cast<std::size_t>(opt_.max_queued)) {
    ++c_.backlog_full;
    return false;
  }
  cells_[key] = {now, false};
  queue_.push_back({key, req});
  ++c_.queued;
  cv_.notify_one();
  return true;
}

void ProviderViewSource::run() {
  Trace::global().nameThread("provider-fill");
  for (;;) {
    Cell cell;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      cell = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
    }
    FetchOutcome o;
    try {
      o = fill(cell.req);
    } catch (const std::exception& e) {  // the store cannot be written: say so, go on without imagery
      o.status = FetchStatus::kFailed;
      o.message = std::string("imagery store: ") + e.what();
    }
    std::lock_guard<std::mutex> lock(mu_);
    if (o.status == FetchStatus::kFailed || o.status == FetchStatus::kOverQuota)
      cells_[cell.key] = {steadyNowNs(), true};  // queued again after retry_failed_s
    busy_ = false;
    if (queue_.empty()) idle_cv_.notify_all();
  }
}

FetchOutcome ProviderViewSource::fill(const ViewRequest& req) {
  // Covered already? (the store's own R*Tree; no network)
  const auto near = store_->near(req.lat_deg, req.lon_deg, opt_.fill_distance_m, req.heading_deg,
                                 opt_.fill_heading_diff_deg);
  FetchOutcome o;
  if (!near.empty()) {
    std::lock_guard<std::mutex> lock(mu_);
    ++c_.covered;
    o.status = FetchStatus::kAlready;
    o.already = 1;
    o.message = "covered by the store";
    return o;
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    const Nanos now = steadyNowNs();
    if (denied_ || now < paused_until_) {
      ++c_.paused;
      o.status = FetchStatus::kFailed;
      o.message = "the service is not asked for now";
      return o;
    }
    ++c_.asked;
  }
  ProviderRequest p;
  p.lat_deg = req.lat_deg;
  p.lon_deg = req.lon_deg;
  p.heading_deg = wrap360(req.heading_deg);
  p.pitch_deg = 0;  // one view per place and heading: the store's views turn to the search's pitches
  p.fov_deg = req.fov_deg;
  p.width = req.width;
  p.height = req.height;
  {
    TraceScope t("provider.fill", "io");
    std::lock_guard<std::mutex> lock(provider_mu_);
    o = provider_->fetchInto(p, *writer_);
  }
  if (o.stored > 0) store_->invalidate();
  note(o);
  return o;
}

void ProviderViewSource::note(const FetchOutcome& o) {
  std::string line;
  {
    std::lock_guard<std::mutex> lock(mu_);
    c_.views_stored += static_cast<std::uint64_t>(o.stored);
    c_.already += static_cast<std::uint64_t>(o.already);
    c_.http_requests = provider_->requests();
    switch (o.status) {
      case FetchStatus::kStored:
      case FetchStatus::kAlready:
        consecutive_failures_ = 0;
        return;
      case FetchStatus::kNoImagery:
        consecutive_failures_ = 0;
        ++c_.no_imagery;
        return;
      case FetchStatus::kDenied:
        denied_ = true;
        ++c_.failed;
        line = ": the service refuses the credential: not asked again in this run";
        break;
      case FetchStatus::kOverQuota:
        ++c_.failed;
        paused_until_ = steadyNowNs() + sToNs(opt_.pause_s);
        line = ": over quota: not asked for " + std::to_string(std::lround(opt_.pause_s)) + " s";
        break;
      case FetchStatus::kFailed:
        ++c_.failed;
        if (++consecutive_failures_ >= opt_.max_consecutive_failures) {
          paused_until_ = steadyNowNs() + sToNs(opt_.pause_s);
          consecutive_failures_ = 0;
          line = " (" + std::to_string(opt_.max_consecutive_failures) + " failures in a row: not asked for " +
                 std::to_string(std::lround(opt_.pause_s)) + " s)";
        }
        break;
    }
    if (!told_.insert(o.status).second && line.empty()) return;  // each kind of failure printed once
    line = "imagery: " + service_ + ": " + o.message + line + "; the frames there have no imagery";
  }
  if (log) log(line);
}

FetchOutcome ProviderViewSource::fillNow(const ViewRequest& req) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++c_.queued;
    cells_[cellKey(req)] = {steadyNowNs(), false};
  }
  return fill(req);
}

void ProviderViewSource::waitIdle() {
  std::unique_lock<std::mutex> lock(mu_);
  idle_cv_.wait(lock, [this] { return stopping_ || (queue_.empty() && !busy_); });
}

void ProviderViewSource::stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return;
    stopping_ = true;
    c_.cancelled += queue_.size();
    queue_.clear();
  }
  cv_.notify_all();
  idle_cv_.notify_all();
}

FillCounters ProviderViewSource::counters() const {
  std::lock_guard<std::mutex> lock(mu_);
  return c_;
}

nlohmann::json ProviderViewSource::json() const {
  const FillCounters c = counters();
  return {{"service", service_},
          {"cells_queued", c.queued},
          {"covered", c.covered},
          {"asked", c.asked},
          {"views_stored", c.views_stored},
          {"already_stored", c.already},
          {"no_imagery", c.no_imagery},
          {"failed", c.failed},
          {"paused", c.paused},
          {"cancelled", c.cancelled},
          {"backlog_full", c.backlog_full},
          {"http_requests", c.http_requests}};
}

}  // namespace sd
