#pragma once
// Deterministic random numbers for the synthetic world. Every generator is seeded from (seed, item id)
// through these hashes, never from time or thread order, so the same seed gives the same bytes on every run.
// The generator and its distributions are our own (not std::*_distribution, whose output differs between
// standard libraries).
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string_view>

namespace sd::sim {

/// splitmix64 finaliser: a well-mixed 64-bit hash of x.
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
inline std::uint64_t hashCombine(std::uint64_t a, std::uint64_t b) {
  return mix64(a ^ mix64(b + 0x632be59bd9b4e019ULL));
}
inline std::uint64_t hashCombine(std::uint64_t a, std::uint64_t b, std::uint64_t c) {
  return hashCombine(hashCombine(a, b), c);
}
/// FNV-1a of a name, so that items can be keyed by words ("db", "live", "pano").
inline std::uint64_t hashName(std::string_view s) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (char c : s) h = (h ^ static_cast<unsigned char>(c)) * 0x100000001b3ULL;
  return mix64(h);
}
/// Uniform in [0, 1) from the top 53 bits of a hash.
inline double unitFromHash(std::uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

/// Smooth value noise over the plane in [0, 1]: lattice values at integer points, smoothstep blend.
inline double valueNoise(std::uint64_t seed, double x, double y) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<std::uint64_t>(static_cast<std::int64_t>(fx));
  const auto iy = static_cast<std::uint64_t>(static_cast<std::int64_t>(fy));
  const double tx = x - fx, ty = y - fy;
  const double sx = tx * tx * (3 - 2 * tx), sy = ty * ty * (3 - 2 * ty);
  auto v = [&](std::uint64_t a, std::uint64_t b) { return unitFromHash(hashCombine(seed, a, b)); };
  const double v00 = v(ix, iy), v10 = v(ix + 1, iy), v01 = v(ix, iy + 1), v11 = v(ix + 1, iy + 1);
  return (v00 + (v10 - v00) * sx) + ((v01 + (v11 - v01) * sx) - (v00 + (v10 - v00) * sx)) * sy;
}

/// Small generator (splitmix64 stream) with the distributions the simulator needs.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(mix64(seed)) {}
  std::uint64_t next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    return mix64(state_);
  }
  double uniform() { return unitFromHash(next()); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Integer in [lo, hi].
  int uniformInt(int lo, int hi) { return lo + static_cast<int>(uniform() * (hi - lo + 1) * 0.999999999); }
  bool chance(double p) { return uniform() < p; }
  /// Standard normal (Box-Muller).
  double normal() {
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }

 private:
  std::uint64_t state_;
};

}  // namespace sd::sim
