#pragma once
// One slot that always holds the newest value (the latest pose, the newest alignment): writers overwrite,
// readers copy. Simpler than any graph node for "latest wins" (pipeline-and-style.md). T is typically a
// shared_ptr<const X>, so a copy is cheap and the reader never sees a half-written value.
#include <cstdint>
#include <mutex>
#include <optional>
#include <utility>

namespace sd {

template <class T>
class LatestSlot {
 public:
  /// Replaces the value; returns its version (1 for the first put, then 2, 3, ...).
  std::uint64_t put(T value) {
    std::lock_guard<std::mutex> lock(mu_);
    value_ = std::move(value);
    return ++version_;
  }

  /// A copy of the newest value, or nullopt when empty.
  std::optional<T> get() const {
    std::lock_guard<std::mutex> lock(mu_);
    return value_;
  }

  /// The newest value when its version is newer than `seen`, which is then updated; else nullopt.
  std::optional<T> getIfNewer(std::uint64_t& seen) const {
    std::lock_guard<std::mutex> lock(mu_);
    if (!value_ || version_ <= seen) return std::nullopt;
    seen = version_;
    return value_;
  }

  /// Moves the value out and leaves the slot empty (the version stays).
  std::optional<T> take() {
    std::lock_guard<std::mutex> lock(mu_);
    std::optional<T> out = std::move(value_);
    value_.reset();
    return out;
  }

  /// Number of put() calls so far.
  std::uint64_t version() const {
    std::lock_guard<std::mutex> lock(mu_);
    return version_;
  }

  bool empty() const {
    std::lock_guard<std::mutex> lock(mu_);
    return !value_.has_value();
  }

 private:
  mutable std::mutex mu_;
  std::optional<T> value_;
  std::uint64_t version_ = 0;
};

}  // namespace sd
