#include "io/frame_source.h"

#include <algorithm>

namespace sd {

std::optional<double> frameRateFromTimes(const std::vector<double>& times_s) {
  if (times_s.size() < 2) return std::nullopt;
  std::vector<double> dt;
  dt.reserve(times_s.size() - 1);
  for (size_t i = 1; i < times_s.size(); ++i) dt.push_back(times_s[i] - times_s[i - 1]);
  auto mid = dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2);
  std::nth_element(dt.begin(), mid, dt.end());
  if (!(*mid > 0)) return std::nullopt;
  return 1.0 / *mid;
}

}  // namespace sd
