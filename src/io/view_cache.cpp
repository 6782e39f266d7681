#include "io/view_cache.h"

namespace sd {

ViewCacheBase::ViewCacheBase(std::size_t budget_bytes) : budget_(budget_bytes) {
  c_.budget_bytes = budget_bytes;
}

std::shared_ptr<const void> ViewCacheBase::getErased(const std::string& key) {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = index_.find(key);
  if (it == index_.end()) {
    ++c_.misses;
    return nullptr;
  }
  ++c_.hits;
  lru_.splice(lru_.begin(), lru_, it->second);
  return it->second->value;
}

bool ViewCacheBase::putErased(const std::string& key, std::shared_ptr<const void> value, std::size_t cost) {
  std::shared_ptr<const void> released;  // freed after the lock: a view's pixels can take a while to free
  std::vector<std::shared_ptr<const void>> evicted;
  std::lock_guard<std::mutex> lock(mu_);
  if (cost > budget_) {
    ++c_.rejected;
    return false;
  }
  if (const auto it = index_.find(key); it != index_.end()) {
    bytes_ -= it->second->cost;
    released = std::move(it->second->value);
    it->second->value = std::move(value);
    it->second->cost = cost;
    lru_.splice(lru_.begin(), lru_, it->second);
    ++c_.replacements;
  } else {
    lru_.push_front({key, std::move(value), cost});
    index_.emplace(key, lru_.begin());
    ++c_.inserts;
  }
  bytes_ += cost;
  while (bytes_ > budget_) {  // never reaches the new front entry: its cost alone fits
    Entry& victim = lru_.back();
    bytes_ -= victim.cost;
    evicted.push_back(std::move(victim.value));
    index_.erase(victim.key);
    lru_.pop_back();
    ++c_.evictions;
  }
  return true;
}

bool ViewCacheBase::touch(const std::string& key) {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = index_.find(key);
  if (it == index_.end()) return false;
  lru_.splice(lru_.begin(), lru_, it->second);
  return true;
}

bool ViewCacheBase::contains(const std::string& key) const {
  std::lock_guard<std::mutex> lock(mu_);
  return index_.count(key) != 0;
}

bool ViewCacheBase::erase(const std::string& key) {
  std::shared_ptr<const void> released;
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = index_.find(key);
  if (it == index_.end()) return false;
  bytes_ -= it->second->cost;
  released = std::move(it->second->value);
  lru_.erase(it->second);
  index_.erase(it);
  return true;
}

void ViewCacheBase::clear() {
  List old;
  std::lock_guard<std::mutex> lock(mu_);
  old.swap(lru_);
  index_.clear();
  bytes_ = 0;
}

CacheCounters ViewCacheBase::counters() const {
  std::lock_guard<std::mutex> lock(mu_);
  CacheCounters c = c_;
  c.entries = index_.size();
  c.bytes = bytes_;
  return c;
}

std::vector<std::string> ViewCacheBase::keysByRecency() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::string> keys;
  keys.reserve(lru_.size());
  for (const auto& e : lru_) keys.push_back(e.key);
  return keys;
}

std::size_t matBytes(const cv::Mat& m) { return m.empty() ? 0 : m.total() * m.elemSize(); }

std::size_t viewBytes(const View& v) {
  return matBytes(v.image) + v.key.size() + v.source.size() + sizeof(View);
}

}  // namespace sd
