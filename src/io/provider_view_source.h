#pragma once
// An imagery store with a network provider behind it (Street View or Mapillary, io/imagery_provider.h): the
// view source of `replay`, `demo` and `align` when the config's provider.service names one.
//
// Views always come from the store (a StoreViewSource, read-only connection): viewKey() and fetch() never
// touch the network. Filling is separate and never on the frame path: want(req) (ViewFiller, called by the
// prefetcher for each position it predicts ahead) only looks the request's cell up in memory and queues it;
// ONE fill thread owned by this source takes the queue, asks the store (R*Tree) whether it has a view within
// fill_distance_m looking within fill_heading_diff_deg, and only when it has none asks the provider, which
// stores what it fetches through its own read-write connection; then the store source forgets its earlier
// answers (invalidate()) so the prefetcher's next plan finds the new views. Every fetched view is stored, so
// a second run over the same road asks the network nothing.
//
// A cell (cell_m square, cell_heading_deg wide) is queued once per run; a failed one again after
// retry_failed_s. Network failures print one line naming the service and its URL (never a key or token) for
// each kind of failure, and the frames there have no imagery; after max_consecutive_failures failures in a
// row, or a quota answer, the service is not asked for pause_s; a refused key stops the asking for the run.
// The counters say what happened (summary.json "provider").
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json_fwd.hpp>
#include <set>
#include <string>
#include <thread>
#include <unordered_map>

#include "core/time.h"
#include "io/imagery_provider.h"
#include "io/mapillary_provider.h"
#include "io/store_view_source.h"
#include "io/streetview_provider.h"

namespace sd {

struct StoreProviderOptions {
  std::string service = "none";       ///< network provider behind an imagery store: none, gsv or mapillary
  double fill_distance_m = 10;        ///< the store "has a view" when one lies this near the request ...
  double fill_heading_diff_deg = 30;  ///< ... looking within this of it (panoramas at any heading)
  double cell_m = 5;                  ///< requests in one cell of this size ...
  double cell_heading_deg = 30;       ///< ... and heading sector are filled once per run
  int max_queued = 64;                ///< cells waiting for the fill thread; beyond, new ones wait a plan
  double retry_failed_s = 30;         ///< a cell whose fill failed is queued again after this long
  int max_consecutive_failures = 3;   ///< failures in a row that pause the asking ...
  double pause_s = 60;                ///< ... for this long (also after a quota answer)

  template <class V>
  void visit(V& v) {
    v("service", service);
    v("fill_distance_m", fill_distance_m);
    v("fill_heading_diff_deg", fill_heading_diff_deg);
    v("cell_m", cell_m);
    v("cell_heading_deg", cell_heading_deg);
    v("max_queued", max_queued);
    v("retry_failed_s", retry_failed_s);
    v("max_consecutive_failures", max_consecutive_failures);
    v("pause_s", pause_s);
  }
  std::string check() const;
  bool enabled() const { return service != "none"; }
};

/// A view source that can be filled: the prefetcher (stages/prefetcher.h) offers it the positions it plans.
class ViewFiller {
 public:
  virtual ~ViewFiller() = default;
  /// Queues req's cell for filling unless it was queued already this run; never blocks on I/O. True when
  /// queued.
  virtual bool want(const ViewRequest& req) const = 0;
};

struct FillCounters {
  std::uint64_t queued = 0;        ///< cells queued by want()
  std::uint64_t covered = 0;       ///< cells the store had a view for: the service not asked
  std::uint64_t asked = 0;         ///< cells the service was asked about
  std::uint64_t views_stored = 0;  ///< views fetched and stored
  std::uint64_t already = 0;       ///< answers that were stored already (Street View: the same panorama)
  std::uint64_t no_imagery = 0;    ///< the service has nothing there
  std::uint64_t failed = 0;        ///< network or service failures (the frames there have no imagery)
  std::uint64_t paused = 0;        ///< cells dropped while the asking was paused or stopped
  std::uint64_t cancelled = 0;     ///< still queued at shutdown
  std::uint64_t backlog_full = 0;  ///< want() calls refused because max_queued cells were waiting
  long long http_requests = 0;     ///< the provider's HTTP requests (every attempt)
};

class ProviderViewSource : public ViewSource, public ViewFiller, public DerivedDataStore {
 public:
  /// Opens (creates when missing) the store at path and the provider. Throws std::runtime_error naming the
  /// file, or the provider's error (a missing key names its environment variable).
  ProviderViewSource(const std::string& path, const FolderSourceOptions& folder, StoreProviderOptions options,
                     std::unique_ptr<ImageryProvider> provider);
  /// Drains the queue (a lossless run ends with what it planned stored), unless stop() was called.
  ~ProviderViewSource() override;

  std::string viewKey(const ViewRequest& req) const override { return store_->viewKey(req); }
  ViewResult fetch(const ViewRequest& req) const override { return store_->fetch(req); }
  std::string describe() const override;
  bool want(const ViewRequest& req) const override;
  std::optional<std::string> loadDerived(const std::string& view_key, const std::string& kind,
                                         const std::string& params) const override {
    return store_->loadDerived(view_key, kind, params);
  }
  bool saveDerived(const std::string& view_key, const std::string& kind, const std::string& params,
                   const std::string& data) const override {
    return store_->saveDerived(view_key, kind, params, data);
  }

  /// Fills req's cell now, on the calling thread (`safedrive align`: one frame, no frame path). Returns what
  /// happened; the store source sees the new views at once.
  FetchOutcome fillNow(const ViewRequest& req);
  /// Blocks until nothing is queued or being filled (tests, the end of a lossless run).
  void waitIdle();
  /// Drops what is queued and ends the fill thread after the current fill; does not wait.
  void stop();

  FillCounters counters() const;
  nlohmann::json json() const;
  const StoreViewSource& store() const { return *store_; }
  /// Where messages go (default: stderr); one line each, never a key or token.
  std::function<void(const std::string&)> log;

 private:
  struct Cell {
    std::string key;
    ViewRequest req;
  };
  std::string cellKey(const ViewRequest& req) const;
  void run();
  FetchOutcome fill(const ViewRequest& req);
  void note(const FetchOutcome& o);

  StoreProviderOptions opt_;
  std::unique_ptr<ImageryStore> writer_;    // the provider's connection (WAL: readers go on meanwhile)
  std::unique_ptr<StoreViewSource> store_;  // views for the pipeline (its own read-only connection)
  std::unique_ptr<ImageryProvider> provider_;
  std::string service_;  // "Street View (URL)" as messages name it

  mutable std::mutex mu_;
  mutable std::condition_variable cv_, idle_cv_;
  mutable std::deque<Cell> queue_;
  struct CellState {
    Nanos at_ns = 0;      // queued, or failed, at
    bool failed = false;  // failed: queued again after retry_failed_s
  };
  mutable std::unordered_map<std::string, CellState> cells_;
  mutable FillCounters c_;
  bool busy_ = false, stopping_ = false, denied_ = false;
  Nanos paused_until_ = 0;
  int consecutive_failures_ = 0;
  std::set<FetchStatus> told_;  // kinds of failure already printed
  std::mutex provider_mu_;      // the provider is not thread-safe (fillNow against the thread)
  std::thread worker_;          // last: starts when everything above is ready
};

/// The provider that options.service names, with the service's own options (base URL, key from the
/// environment). Throws std::runtime_error for an unknown service or the provider's error.
std::unique_ptr<ImageryProvider> makeProvider(const StoreProviderOptions& options,
                                              const StreetViewOptions& gsv, const MapillaryOptions& mly);

}  // namespace sd
