#pragma once
// A thread-safe least-recently-used cache keyed by a string and bounded by a byte budget; each entry's cost
// is given by the caller. It holds the prepared database views (keyed by ViewSource::viewKey) and the view
// sources' decoded images (keyed by the stored image).
// Entries are shared_ptr<const T>: a reader keeps its entry alive after an eviction.
//
// ViewCacheBase holds the logic on type-erased pointers (one implementation, in view_cache.cpp);
// ViewCache<T> is the typed face.
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "io/view_source.h"

namespace sd {

struct CacheCounters {
  std::uint64_t hits = 0;          ///< get() found the key
  std::uint64_t misses = 0;        ///< get() did not
  std::uint64_t inserts = 0;       ///< put() stored a new key
  std::uint64_t replacements = 0;  ///< put() replaced the value of a present key
  std::uint64_t evictions = 0;     ///< entries removed to stay within the budget
  std::uint64_t rejected = 0;      ///< put() of an entry costlier than the whole budget (not stored)
  std::size_t entries = 0;         ///< now
  std::size_t bytes = 0;           ///< now, sum of the entries' costs (<= budget_bytes)
  std::size_t budget_bytes = 0;
};

class ViewCacheBase {
 public:
  explicit ViewCacheBase(std::size_t budget_bytes);
  ViewCacheBase(const ViewCacheBase&) = delete;
  ViewCacheBase& operator=(const ViewCacheBase&) = delete;

  /// The entry (now the most recently used), or null; counts a hit or a miss.
  std::shared_ptr<const void> getErased(const std::string& key);
  /// Inserts or replaces an entry as the most recently used, then evicts the least recently used ones until
  /// the budget holds. An entry costlier than the budget is not stored (false; a present value stays).
  bool putErased(const std::string& key, std::shared_ptr<const void> value, std::size_t cost);
  /// Marks a present entry as the most recently used without counting a hit; false when absent.
  bool touch(const std::string& key);
  /// Presence, without counting and without changing the order.
  bool contains(const std::string& key) const;
  bool erase(const std::string& key);
  void clear();

  CacheCounters counters() const;
  /// Keys from the most to the least recently used.
  std::vector<std::string> keysByRecency() const;
  std::size_t budgetBytes() const { return budget_; }

 private:
  struct Entry {
    std::string key;
    std::shared_ptr<const void> value;
    std::size_t cost;
  };
  using List = std::list<Entry>;

  const std::size_t budget_;
  mutable std::mutex mu_;
  List lru_;  // front = most recently used
  std::unordered_map<std::string, List::iterator> index_;
  std::size_t bytes_ = 0;
  CacheCounters c_;
};

template <class T>
class ViewCache {
 public:
  explicit ViewCache(std::size_t budget_bytes) : base_(budget_bytes) {}

  std::shared_ptr<const T> get(const std::string& key) {
    return std::static_pointer_cast<const T>(base_.getErased(key));
  }
  bool put(const std::string& key, std::shared_ptr<const T> value, std::size_t cost) {
    return base_.putErased(key, std::move(value), cost);
  }
  bool touch(const std::string& key) { return base_.touch(key); }
  bool contains(const std::string& key) const { return base_.contains(key); }
  bool erase(const std::string& key) { return base_.erase(key); }
  void clear() { base_.clear(); }
  CacheCounters counters() const { return base_.counters(); }
  std::vector<std::string> keysByRecency() const { return base_.keysByRecency(); }
  std::size_t budgetBytes() const { return base_.budgetBytes(); }

  ViewCacheBase& base() { return base_; }

 private:
  ViewCacheBase base_;
};

/// Bytes of a matrix's pixels.
std::size_t matBytes(const cv::Mat& m);
/// Cost of a view in a cache: its pixels and its strings.
std::size_t viewBytes(const View& v);

}  // namespace sd
