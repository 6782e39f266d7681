#include "stages/feature_matcher.h"

#include <algorithm>
#include <bit>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/homography.h"
#include "core/image_util.h"
#include "core/time.h"

namespace sd {

namespace {

// ORB's descriptor patch; ORB drops every keypoint closer than its edge threshold (= patch size) to the
// border, so detection skips that band up front and max_corners counts points that get a descriptor.
constexpr int kPatchSize = 31;
constexpr int kBorder = kPatchSize + 1;
constexpr int kDescriptorBytes = 32;

/// Grey CV_8U copy of a CV_8UC1/3/4 image; empty for anything else.
cv::Mat grey8(const cv::Mat& image) { return image.depth() == CV_8U ? toGrey(image) : cv::Mat(); }

/// Harris response on a 7x7 block, as ORB ranks its FAST corners (cheaper than cornerHarris on the whole
/// image).
float harrisAt(const cv::Mat& img, int x, int y) {
  constexpr int r = 3;
  constexpr float k = 0.04f;
  double a = 0, b = 0, c = 0;
  for (int dy = -r; dy <= r; ++dy) {
    const uchar* up = img.ptr<uchar>(y + dy - 1);
    const uchar* row = img.ptr<uchar>(y + dy);
    const uchar* dn = img.ptr<uchar>(y + dy + 1);
    for (int dx = -r; dx <= r; ++dx) {
      const int xx = x + dx;
      // 3x3 Sobel
      const int ix = (up[xx + 1] - up[xx - 1]) + 2 * (row[xx + 1] - row[xx - 1]) + (dn[xx + 1] - dn[xx - 1]);
      const int iy = (dn[xx - 1] + 2 * dn[xx] + dn[xx + 1]) - (up[xx - 1] + 2 * up[xx] + up[xx + 1]);
      a += double(ix) * ix;
      b += double(iy) * iy;
      c += double(ix) * iy;
    }
  }
  return static_cast<float>(a * b - c * c - k * (a + b) * (a + b));
}

/// ORB's intensity-centroid orientation over a disc of radius kPatchSize/2, in degrees.
float centroidAngleDeg(const cv::Mat& img, const cv::Point2f& p) {
  constexpr int r = kPatchSize / 2;
  const int cx = cvRound(p.x), cy = cvRound(p.y);
  double m01 = 0, m10 = 0;
  for (int dy = -r; dy <= r; ++dy) {
    const int half = static_cast<int>(std::sqrt(double(r * r - dy * dy)));
    const uchar* row = img.ptr<uchar>(cy + dy);
    for (int dx = -half; dx <= half; ++dx) {
      const double v = row[cx + dx];
      m10 += dx * v;
      m01 += dy * v;
    }
  }
  return cv::fastAtan2(static_cast<float>(m01), static_cast<float>(m10));
}

/// Keeps candidates (sorted by decreasing response) that are at least min_dist from every kept one, up to
/// max_n.
std::vector<cv::Point2f> spaceOut(const std::vector<std::pair<float, cv::Point2f>>& sorted, double min_dist,
                                  int max_n, cv::Size size) {
  std::vector<cv::Point2f> kept;
  if (min_dist <= 0) {
    for (const auto& c : sorted) {
      if (static_cast<int>(kept.size()) >= max_n) break;
      kept.push_back(c.second);
    }
    return kept;
  }
  // Grid with cells of side min_dist: a conflicting point can only sit in the 3x3 neighbouring cells.
  const double cell = min_dist;
  const int gw = static_cast<int>(size.width / cell) + 1, gh = static_cast<int>(size.height / cell) + 1;
  std::vector<std::vector<cv::Point2f>> grid(static_cast<size_t>(gw) * gh);
  const double d2 = min_dist * min_dist;
  for (const auto& c : sorted) {
    if (static_cast<int>(kept.size()) >= max_n) break;
    const cv::Point2f& p = c.second;
    const int gx = static_cast<int>(p.x / cell), gy = static_cast<int>(p.y / cell);
    bool ok = true;
    for (int y = std::max(0, gy - 1); ok && y <= std::min(gh - 1, gy + 1); ++y)
      for (int x = std::max(0, gx - 1); ok && x <= std::min(gw - 1, gx + 1); ++x)
        for (const auto& q : grid[static_cast<size_t>(y) * gw + x]) {
          const double dx = q.x - p.x, dy = q.y - p.y;
          if (dx * dx + dy * dy < d2) {
            ok = false;
            break;
          }
        }
    if (!ok) continue;
    grid[static_cast<size_t>(gy) * gw + gx].push_back(p);
    kept.push_back(p);
  }
  return kept;
}

std::vector<cv::Point2f> detectGftt(const cv::Mat& img, const FeatureMatcherOptions& o,
                                    const cv::Mat& allowed) {
  cv::Mat mask = cv::Mat::zeros(img.size(), CV_8U);
  mask(cv::Rect(kBorder, kBorder, img.cols - 2 * kBorder, img.rows - 2 * kBorder)).setTo(255);
  if (!allowed.empty()) cv::bitwise_and(mask, allowed, mask);
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(img, corners, o.max_corners, o.quality_level, o.min_distance_px, mask, 3,
                          o.use_harris, 0.04);
  return corners;
}

std::vector<cv::Point2f> detectFast(const cv::Mat& img, const FeatureMatcherOptions& o,
                                    const cv::Mat& allowed) {
  std::vector<cv::KeyPoint> kps;
  cv::FAST(img, kps, o.fast_threshold, true, cv::FastFeatureDetector::TYPE_9_16);
  std::vector<std::pair<float, cv::Point2f>> cand;
  cand.reserve(kps.size());
  float best = 0;
  for (const auto& k : kps) {
    const int x = cvRound(k.pt.x), y = cvRound(k.pt.y);
    if (x < kBorder || y < kBorder || x >= img.cols - kBorder || y >= img.rows - kBorder) continue;
    if (!allowed.empty() && !allowed.at<uchar>(y, x)) continue;
    const float r = o.use_harris ? harrisAt(img, x, y) : k.response;
    best = std::max(best, r);
    cand.emplace_back(r, k.pt);
  }
  // Same relative quality floor as goodFeaturesToTrack, so quality_level means one thing for both detectors.
  const float floor = static_cast<float>(o.quality_level) * best;
  cand.erase(std::remove_if(cand.begin(), cand.end(),
                            [&](const auto& c) { return c.first < floor || c.first <= 0; }),
             cand.end());
  std::sort(cand.begin(), cand.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  return spaceOut(cand, o.min_distance_px, o.max_corners, img.size());
}

/// Why H (database -> live) is unusable, or empty. Checks on the database image's corners catch matrices that
/// RANSAC accepts on a few collinear or clustered points but that no camera motion produces.
std::string degenerateReason(const cv::Matx33d& H_raw, cv::Size db_size, double max_scale) {
  for (double v : H_raw.val)
    if (!std::isfinite(v)) return "homography has non-finite elements";
  if (std::abs(H_raw(2, 2)) < 1e-12) return "homography is degenerate (H33 = 0)";
  const cv::Matx33d H = normalizeH(H_raw);
  const double det = cv::determinant(H);
  if (!std::isfinite(det) || std::abs(det) < 1e-8)
    return "homography is near-singular (det " + formatNumber(det) + ")";
  if (db_size.width < 2 || db_size.height < 2) return {};  // no image extent to test against
  const double w = db_size.width - 1.0, h = db_size.height - 1.0;
  const cv::Point2d c[4] = {{0, 0}, {w, 0}, {w, h}, {0, h}};
  cv::Point2d m[4];
  for (int i = 0; i < 4; ++i) {
    const double den = H(2, 0) * c[i].x + H(2, 1) * c[i].y + H(2, 2);
    if (!(den > 0)) return "homography sends an image corner through the horizon";
    m[i] = applyH(H, c[i]);
  }
  // Image corners run clockwise in pixel coordinates (y down): every turn of the mapped quad must too.
  double area2 = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d a = m[(i + 1) % 4] - m[i], b = m[(i + 2) % 4] - m[(i + 1) % 4];
    if (a.x * b.y - a.y * b.x <= 0) return "homography flips or folds the image";
    area2 += m[i].x * m[(i + 1) % 4].y - m[(i + 1) % 4].x * m[i].y;
  }
  const double scale = std::sqrt(std::abs(area2) / 2.0 / (w * h));
  if (!(scale <= max_scale && scale >= 1.0 / max_scale))
    return "homography changes the image scale by " + formatNumber(scale) + " (limit " +
           formatNumber(max_scale) + ")";
  return {};
}

/// The two smallest Hamming distances from one descriptor to a set, and the index of the nearest.
struct Nearest2 {
  int best = -1;
  double d1 = HUGE_VAL, d2 = HUGE_VAL;  // HUGE_VAL: fewer than two descriptors, so no ratio test passes
};

std::vector<Nearest2> fromKnn(const std::vector<std::vector<cv::DMatch>>& knn) {
  std::vector<Nearest2> out(knn.size());
  for (size_t i = 0; i < knn.size(); ++i) {
    if (knn[i].empty()) continue;
    out[i].best = knn[i][0].trainIdx;
    out[i].d1 = knn[i][0].distance;
    if (knn[i].size() > 1) out[i].d2 = knn[i][1].distance;
  }
  return out;
}

// One pass over the distance matrix yields both directions' two nearest neighbours, so each distance is
// computed once instead of twice; the result equals BFMatcher's knnMatch(k = 2) in both directions (tested).
template <class Popcount>
inline __attribute__((always_inline)) void nearestKernel(const cv::Mat& A, const cv::Mat& B,
                                                         std::vector<Nearest2>& fa, std::vector<Nearest2>& fb,
                                                         Popcount pc) {
  const int na = A.rows, nb = B.rows;
  std::vector<std::uint64_t> bw(static_cast<size_t>(nb) * 4);
  for (int j = 0; j < nb; ++j) std::memcpy(&bw[static_cast<size_t>(j) * 4], B.ptr(j), kDescriptorBytes);
  std::vector<int> b1(static_cast<size_t>(nb), INT_MAX), b2(static_cast<size_t>(nb), INT_MAX),
      bi(static_cast<size_t>(nb), -1);
  fa.assign(static_cast<size_t>(na), Nearest2{});
  for (int i = 0; i < na; ++i) {
    std::uint64_t a[4];
    std::memcpy(a, A.ptr(i), kDescriptorBytes);
    int a1 = INT_MAX, a2 = INT_MAX, ai = -1;
    const std::uint64_t* b = bw.data();
    for (int j = 0; j < nb; ++j, b += 4) {
      const int d = pc(a[0] ^ b[0]) + pc(a[1] ^ b[1]) + pc(a[2] ^ b[2]) + pc(a[3] ^ b[3]);
      if (d < a1) {
        a2 = a1;
        a1 = d;
        ai = j;
      } else if (d < a2) {
        a2 = d;
      }
      if (d < b1[static_cast<size_t>(j)]) {
        b2[static_cast<size_t>(j)] = b1[static_cast<size_t>(j)];
        b1[static_cast<size_t>(j)] = d;
        bi[static_cast<size_t>(j)] = i;
      } else if (d < b2[static_cast<size_t>(j)]) {
        b2[static_cast<size_t>(j)] = d;
      }
    }
    Nearest2& n = fa[static_cast<size_t>(i)];
    n.best = ai;
    n.d1 = ai >= 0 ? a1 : HUGE_VAL;
    n.d2 = a2 == INT_MAX ? HUGE_VAL : a2;
  }
  fb.assign(static_cast<size_t>(nb), Nearest2{});
  for (int j = 0; j < nb; ++j) {
    Nearest2& n = fb[static_cast<size_t>(j)];
    n.best = bi[static_cast<size_t>(j)];
    n.d1 = n.best >= 0 ? b1[static_cast<size_t>(j)] : HUGE_VAL;
    n.d2 = b2[static_cast<size_t>(j)] == INT_MAX ? HUGE_VAL : b2[static_cast<size_t>(j)];
  }
}

struct PortablePopcount {
  int operator()(std::uint64_t x) const { return std::popcount(x); }
};

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
// The build targets baseline x86-64, where std::popcount is a bit-twiddling routine; this copy of the kernel
// is compiled for the POPCNT instruction and chosen at run time when the CPU has it.
__attribute__((target("popcnt"))) void nearestPopcnt(const cv::Mat& A, const cv::Mat& B,
                                                     std::vector<Nearest2>& fa, std::vector<Nearest2>& fb) {
  nearestKernel(A, B, fa, fb, [](std::uint64_t x) { return __builtin_popcountll(x); });
}
#endif

void nearestBothWays(const cv::Mat& A, const cv::Mat& B, std::vector<Nearest2>& fa,
                     std::vector<Nearest2>& fb) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  static const bool has_popcnt = __builtin_cpu_supports("popcnt");
  if (has_popcnt) {
    nearestPopcnt(A, B, fa, fb);
    return;
  }
#endif
  nearestKernel(A, B, fa, fb, PortablePopcount{});
}

struct Candidate {
  int db = 0, live = 0;
  float distance = 0;
};

int hamming(const uchar* a, const uchar* b) {
  int d = 0;
  for (int k = 0; k < kDescriptorBytes; k += 8) {
    std::uint64_t x, y;
    std::memcpy(&x, a + k, 8);
    std::memcpy(&y, b + k, 8);
    d += std::popcount(x ^ y);
  }
  return d;
}

/// For each database point, the live point within `radius` of H * p with the smallest descriptor distance, if
/// it beats the runner-up within the radius by `ratio`; a live point claimed twice goes to the closer
/// descriptor.
std::vector<Candidate> guidedMatches(const Features& db, const Features& live, const cv::Matx33d& H,
                                     double radius, double ratio, int max_distance) {
  const double cell = radius;
  const int gw = static_cast<int>(live.image_size.width / cell) + 1;
  const int gh = static_cast<int>(live.image_size.height / cell) + 1;
  std::vector<std::vector<int>> grid(static_cast<size_t>(gw) * gh);
  for (int j = 0; j < static_cast<int>(live.points.size()); ++j) {
    const cv::Point2f& q = live.points[static_cast<size_t>(j)];
    const int gx = std::clamp(static_cast<int>(q.x / cell), 0, gw - 1);
    const int gy = std::clamp(static_cast<int>(q.y / cell), 0, gh - 1);
    grid[static_cast<size_t>(gy) * gw + gx].push_back(j);
  }
  std::vector<int> owner(live.points.size(), -1);
  std::vector<Candidate> best_of_live(live.points.size());
  const double r2 = radius * radius;
  for (int i = 0; i < static_cast<int>(db.points.size()); ++i) {
    const cv::Point2d q = applyH(H, db.points[static_cast<size_t>(i)]);
    if (!std::isfinite(q.x) || !std::isfinite(q.y)) continue;
    const int gx = static_cast<int>(std::floor(q.x / cell)), gy = static_cast<int>(std::floor(q.y / cell));
    int bj = -1, d1 = INT_MAX, d2 = INT_MAX;
    for (int y = std::max(0, gy - 1); y <= std::min(gh - 1, gy + 1); ++y)
      for (int x = std::max(0, gx - 1); x <= std::min(gw - 1, gx + 1); ++x)
        for (int j : grid[static_cast<size_t>(y) * gw + x]) {
          const cv::Point2f& p = live.points[static_cast<size_t>(j)];
          if ((p.x - q.x) * (p.x - q.x) + (p.y - q.y) * (p.y - q.y) > r2) continue;
          const int d = hamming(db.descriptors.ptr(i), live.descriptors.ptr(j));
          if (d < d1) {
            d2 = d1;
            d1 = d;
            bj = j;
          } else if (d < d2) {
            d2 = d;
          }
        }
    // A lone candidate has no runner-up (d2 == INT_MAX) and passes the ratio test, so the absolute distance
    // limit is what keeps random corners of an unrelated image from joining.
    if (bj < 0 || d1 > max_distance || !(d1 < ratio * d2)) continue;
    const size_t uj = static_cast<size_t>(bj);
    if (owner[uj] < 0 || d1 < best_of_live[uj].distance) {
      owner[uj] = i;
      best_of_live[uj] = {i, bj, static_cast<float>(d1)};
    }
  }
  std::vector<Candidate> out;
  for (size_t j = 0; j < owner.size(); ++j)
    if (owner[j] >= 0) out.push_back(best_of_live[j]);
  return out;
}

}  // namespace

std::string FeatureMatcherOptions::check() const {
  if (detector != "gftt" && detector != "fast")
    return "'detector' must be \"gftt\" or \"fast\", got \"" + detector + "\"";
  if (max_corners < 4 || max_corners > 100000)
    return "'max_corners' must be in [4, 100000], got " + formatNumber(max_corners);
  if (!(quality_level > 0 && quality_level < 1))
    return "'quality_level' must be in (0, 1), got " + formatNumber(quality_level);
  if (!(min_distance_px >= 0 && min_distance_px <= 1000))
    return "'min_distance_px' must be in [0, 1000], got " + formatNumber(min_distance_px);
  if (fast_threshold < 1 || fast_threshold > 254)
    return "'fast_threshold' must be in [1, 254], got " + formatNumber(fast_threshold);
  if (blur_ksize < 0 || blur_ksize > 31 || (blur_ksize > 1 && blur_ksize % 2 == 0))
    return "'blur_ksize' must be 0, 1 or an odd size up to 31, got " + formatNumber(blur_ksize);
  if (!(working_scale >= 0.05 && working_scale <= 1.0))
    return "'working_scale' must be in [0.05, 1], got " + formatNumber(working_scale);
  if (!(ratio > 0 && ratio <= 1)) return "'ratio' must be in (0, 1], got " + formatNumber(ratio);
  if (!(ransac_threshold_px > 0 && ransac_threshold_px <= 100))
    return "'ransac_threshold_px' must be in (0, 100], got " + formatNumber(ransac_threshold_px);
  if (!(refit_threshold_px >= 0 && refit_threshold_px <= 100))
    return "'refit_threshold_px' must be in [0, 100], got " + formatNumber(refit_threshold_px);
  if (ransac_max_iters < 1 || ransac_max_iters > 1000000)
    return "'ransac_max_iters' must be in [1, 1000000], got " + formatNumber(ransac_max_iters);
  if (!(ransac_confidence > 0 && ransac_confidence < 1))
    return "'ransac_confidence' must be in (0, 1), got " + formatNumber(ransac_confidence);
  if (min_matches < 4)
    return "'min_matches' must be at least 4 (a homography needs 4 points), got " + formatNumber(min_matches);
  if (grid_cells < 0 || grid_cells > 100)
    return "'grid_cells' must be in [0, 100], got " + formatNumber(grid_cells);
  if (grid_max_per_cell < 1)
    return "'grid_max_per_cell' must be at least 1, got " + formatNumber(grid_max_per_cell);
  if (!(guided_radius_px >= 0 && guided_radius_px <= 200))
    return "'guided_radius_px' must be in [0, 200] (0 = off), got " + formatNumber(guided_radius_px);
  if (guided_max_distance < 0 || guided_max_distance > 256)
    return "'guided_max_distance' must be in [0, 256] bits, got " + formatNumber(guided_max_distance);
  if (!(max_scale_change >= 1.0))
    return "'max_scale_change' must be at least 1, got " + formatNumber(max_scale_change);
  if (!(gamma_dark_mean >= 0 && gamma_dark_mean < 255))
    return "'gamma_dark_mean' must be in [0, 255) (0 = off), got " + formatNumber(gamma_dark_mean);
  if (!(gamma_target_mean > 0 && gamma_target_mean < 255))
    return "'gamma_target_mean' must be in (0, 255), got " + formatNumber(gamma_target_mean);
  if (!(clahe_clip_limit >= 0 && clahe_clip_limit <= 100))
    return "'clahe_clip_limit' must be in [0, 100] (0 = off), got " + formatNumber(clahe_clip_limit);
  if (clahe_tiles < 1 || clahe_tiles > 64)
    return "'clahe_tiles' must be in [1, 64], got " + formatNumber(clahe_tiles);
  if (denoise_ksize < 0 || denoise_ksize > 9 || (denoise_ksize > 1 && denoise_ksize % 2 == 0))
    return "'denoise_ksize' must be 0, 1, 3, 5, 7 or 9, got " + formatNumber(denoise_ksize);
  if (!(road_mask_top >= 0 && road_mask_top <= 1))
    return "'road_mask_top' must be in [0, 1] (fraction of image height), got " + formatNumber(road_mask_top);
  if (!(road_mask_top_width >= 0 && road_mask_top_width <= 4))
    return "'road_mask_top_width' must be in [0, 4] (fraction of image width), got " +
           formatNumber(road_mask_top_width);
  if (!(road_mask_bottom_width >= 0 && road_mask_bottom_width <= 4))
    return "'road_mask_bottom_width' must be in [0, 4] (fraction of image width), got " +
           formatNumber(road_mask_bottom_width);
  if (!(bonnet_fraction >= 0 && bonnet_fraction < 0.5))
    return "'bonnet_fraction' must be in [0, 0.5), got " + formatNumber(bonnet_fraction);
  if (robust_tier != "none" && robust_tier != "sift" && robust_tier != "akaze")
    return "'robust_tier' must be \"none\", \"sift\" or \"akaze\", got \"" + robust_tier + "\"";
  if (robust_below_inliers < 0 || robust_below_inliers > 10000)
    return "'robust_below_inliers' must be in [0, 10000], got " + formatNumber(robust_below_inliers);
  if (robust_max_features < 4 || robust_max_features > 100000)
    return "'robust_max_features' must be in [4, 100000], got " + formatNumber(robust_max_features);
  if (!(robust_working_scale >= 0.1 && robust_working_scale <= 1.0))
    return "'robust_working_scale' must be in [0.1, 1], got " + formatNumber(robust_working_scale);
  if (!(robust_ratio > 0 && robust_ratio <= 1))
    return "'robust_ratio' must be in (0, 1], got " + formatNumber(robust_ratio);
  if (!(robust_max_shift >= 0 && robust_max_shift <= 2))
    return "'robust_max_shift' must be in [0, 2] (fraction of image width; 0 = anywhere), got " +
           formatNumber(robust_max_shift);
  if (!(robust_threshold >= 0 && robust_threshold < 1))
    return "'robust_threshold' must be in [0, 1) (0 = the library's default), got " +
           formatNumber(robust_threshold);
  return {};
}

FeatureMatcher::FeatureMatcher(FeatureMatcherOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("matcher: " + err);
}

cv::Mat FeatureMatcher::normalise(const cv::Mat& grey) const {
  cv::Mat out = grey;
  if (grey.empty() || grey.type() != CV_8UC1) return out;
  if (opt_.denoise_ksize > 1) {
    cv::Mat t;
    cv::medianBlur(grey, t, opt_.denoise_ksize);
    out = t;
  }
  if (opt_.gamma_dark_mean > 0) {
    const double mean = cv::mean(out)[0];
    if (mean < opt_.gamma_dark_mean && mean >= 1.0) {
      // out = 255 (in / 255)^g with g chosen so that the mean grey level lands on the target.
      const double g = std::log(opt_.gamma_target_mean / 255.0) / std::log(mean / 255.0);
      cv::Mat lut(1, 256, CV_8U);
      for (int i = 0; i < 256; ++i)
        lut.at<uchar>(i) = cv::saturate_cast<uchar>(255.0 * std::pow(i / 255.0, g));
      cv::Mat t;
      cv::LUT(out, lut, t);
      out = t;
    }
  }
  if (opt_.clahe_clip_limit > 0) {
    cv::Ptr<cv::CLAHE> clahe =
        cv::createCLAHE(opt_.clahe_clip_limit, cv::Size(opt_.clahe_tiles, opt_.clahe_tiles));
    cv::Mat t;
    clahe->apply(out, t);
    out = t;
  }
  return out;
}

cv::Mat FeatureMatcher::detectionMask(cv::Size size) const {
  if (!opt_.road_mask || size.width <= 0 || size.height <= 0) return {};
  cv::Mat m(size, CV_8U, cv::Scalar(255));
  const double w = size.width, h = size.height, cx = 0.5 * w;
  const double top = opt_.road_mask_top * h;
  const double tw = 0.5 * opt_.road_mask_top_width * w, bw = 0.5 * opt_.road_mask_bottom_width * w;
  if (top < h) {
    const std::vector<cv::Point> quad = {
        cv::Point(cvRound(cx - tw), cvRound(top)), cv::Point(cvRound(cx + tw), cvRound(top)),
        cv::Point(cvRound(cx + bw), size.height), cv::Point(cvRound(cx - bw), size.height)};
    cv::fillConvexPoly(m, quad, cv::Scalar(0));
  }
  const int strip = cvRound(opt_.bonnet_fraction * h);
  if (strip > 0) m.rowRange(std::max(0, size.height - strip), size.height).setTo(0);
  return m;
}

std::shared_ptr<RobustFeatures> FeatureMatcher::robustState(const cv::Mat& normalised) const {
  auto rf = std::make_shared<RobustFeatures>();
  rf->scale = opt_.robust_working_scale;
  if (rf->scale < 1.0)
    cv::resize(normalised, rf->image, cv::Size(), rf->scale, rf->scale, cv::INTER_AREA);
  else
    rf->image = normalised.clone();
  rf->mask = detectionMask(rf->image.size());
  return rf;
}

void FeatureMatcher::attachRobust(Features& f, const cv::Mat& image) const {
  if (opt_.robust_tier == "none" || f.robust) return;
  try {
    const cv::Mat grey = grey8(image);
    if (grey.empty()) return;
    f.robust = robustState(normalise(grey));
  } catch (const std::exception&) {
    f.robust.reset();
  }
}

Features FeatureMatcher::extract(const cv::Mat& image) const {
  Features f;
  try {
    cv::Mat grey = grey8(image);
    if (grey.empty()) return f;
    f.image_size = grey.size();
    const cv::Mat normalised = normalise(grey);
    if (opt_.fast_tier_normalised) grey = normalised;
    if (opt_.robust_tier != "none") f.robust = robustState(normalised);
    cv::Mat work = grey;
    if (opt_.working_scale < 1.0)
      cv::resize(grey, work, cv::Size(), opt_.working_scale, opt_.working_scale, cv::INTER_AREA);
    if (work.cols <= 2 * kBorder + 2 || work.rows <= 2 * kBorder + 2) return f;
    const cv::Mat allowed = opt_.fast_tier_masked ? detectionMask(work.size()) : cv::Mat();
    // A separate output: `work` may share the caller's pixels, which must stay untouched.
    cv::Mat blurred;
    if (opt_.blur_ksize > 1)
      cv::GaussianBlur(work, blurred, cv::Size(opt_.blur_ksize, opt_.blur_ksize), 0);
    else
      blurred = work;

    std::vector<cv::Point2f> corners =
        opt_.detector == "fast" ? detectFast(blurred, opt_, allowed) : detectGftt(blurred, opt_, allowed);
    if (corners.empty()) return f;

    const cv::Mat& described = opt_.describe_blurred ? blurred : work;
    std::vector<cv::KeyPoint> kps;
    kps.reserve(corners.size());
    for (const auto& p : corners)
      kps.emplace_back(p, static_cast<float>(kPatchSize),
                       opt_.oriented ? centroidAngleDeg(described, p) : -1.f, 0.f, 0);
    // One level: the points are fixed, ORB only describes them. ORB drops points near the border, so the
    // points are read back from the keypoints it keeps and stay row-aligned with the descriptors.
    cv::Ptr<cv::ORB> orb = cv::ORB::create(static_cast<int>(kps.size()), 1.2f, 1, kPatchSize, 0, 2,
                                           cv::ORB::HARRIS_SCORE, kPatchSize);
    cv::Mat desc;
    orb->compute(described, kps, desc);
    if (desc.empty() || desc.rows != static_cast<int>(kps.size()))
      return Features{{}, {}, f.image_size, f.robust};

    const double inv = 1.0 / opt_.working_scale;
    f.points.reserve(kps.size());
    for (const auto& k : kps) {
      // Inverse of OpenCV's resize mapping x' = (x + 0.5) s - 0.5.
      f.points.emplace_back(static_cast<float>((k.pt.x + 0.5) * inv - 0.5),
                            static_cast<float>((k.pt.y + 0.5) * inv - 0.5));
    }
    f.descriptors = desc;
  } catch (const cv::Exception&) {
    return Features{{}, {}, f.image_size, f.robust};
  } catch (const std::exception&) {
    return Features{{}, {}, f.image_size, f.robust};
  }
  return f;
}

MatchResult FeatureMatcher::matchFastTier(const Features& db, const Features& live) const {
  Stopwatch sw;
  MatchResult fast = matchFast(db, live);
  fast.tier = "fast";
  fast.fast_ms = sw.ms();
  fast.time_ms = fast.fast_ms;
  fast.fast_inliers = fast.ok ? fast.inliers : 0;
  return fast;
}

bool FeatureMatcher::wantsRobust(const MatchResult& fast) const {
  const int below = std::max({4, opt_.min_matches, opt_.robust_below_inliers});
  return opt_.robust_tier != "none" && !fast.robust_tried && !(fast.ok && fast.inliers >= below);
}

MatchResult FeatureMatcher::upgrade(const Features& db, const Features& live, MatchResult fast) const {
  if (!wantsRobust(fast)) return fast;
  Stopwatch sr;
  MatchResult rob = matchRobust(db, live);
  const double robust_ms = sr.ms();
  const int robust_inliers = rob.inliers;
  const bool use_robust = rob.ok && (!fast.ok || rob.inliers > fast.inliers);
  MatchResult out = use_robust ? std::move(rob) : fast;
  if (use_robust) {
    out.tier = opt_.robust_tier;
  } else if (!out.ok) {
    out.reason = "fast tier: " + fast.reason + "; " + opt_.robust_tier + " tier: " + rob.reason;
  }
  out.fast_ms = fast.fast_ms;
  out.fast_inliers = fast.fast_inliers;
  out.robust_tried = true;
  out.robust_inliers = robust_inliers;
  out.robust_ms = robust_ms;
  out.time_ms = fast.fast_ms + robust_ms;
  return out;
}

MatchResult FeatureMatcher::match(const Features& db, const Features& live) const {
  return upgrade(db, live, matchFastTier(db, live));
}

void FeatureMatcher::computeRobust(RobustFeatures& rf) const {
  Stopwatch sw;
  try {
    if (rf.image.cols >= 16 && rf.image.rows >= 16) {
      std::vector<cv::KeyPoint> kps;
      cv::Mat desc;
      if (opt_.robust_tier == "sift") {
        cv::Ptr<cv::SIFT> sift = cv::SIFT::create(
            opt_.robust_max_features, 3, opt_.robust_threshold > 0 ? opt_.robust_threshold : 0.04, 10, 1.6);
        sift->detectAndCompute(rf.image, rf.mask, kps, desc);
        // RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, square root; L2 between the results is the
        // Hellinger kernel between the original histograms, which matches better than L2 on SIFT.
        desc.convertTo(desc, CV_32F);
        for (int i = 0; i < desc.rows; ++i) {
          float* d = desc.ptr<float>(i);
          double l1 = 0;
          for (int k = 0; k < desc.cols; ++k) l1 += std::abs(d[k]);
          const float inv = l1 > 0 ? static_cast<float>(1.0 / l1) : 0.f;
          for (int k = 0; k < desc.cols; ++k) d[k] = std::sqrt(std::abs(d[k]) * inv);
        }
      } else {
        cv::Ptr<cv::AKAZE> akaze = cv::AKAZE::create(
            cv::AKAZE::DESCRIPTOR_MLDB, 0, 3,
            opt_.robust_threshold > 0 ? static_cast<float>(opt_.robust_threshold) : 0.001f, 4, 4);
        akaze->detectAndCompute(rf.image, rf.mask, kps, desc);
        if (static_cast<int>(kps.size()) > opt_.robust_max_features &&
            desc.rows == static_cast<int>(kps.size())) {
          std::vector<int> idx(kps.size());
          std::iota(idx.begin(), idx.end(), 0);
          std::stable_sort(idx.begin(), idx.end(), [&](int a, int b) {
            return kps[static_cast<size_t>(a)].response > kps[static_cast<size_t>(b)].response;
          });
          idx.resize(static_cast<size_t>(opt_.robust_max_features));
          std::vector<cv::KeyPoint> k2;
          cv::Mat d2(static_cast<int>(idx.size()), desc.cols, desc.type());
          for (size_t i = 0; i < idx.size(); ++i) {
            k2.push_back(kps[static_cast<size_t>(idx[i])]);
            desc.row(idx[i]).copyTo(d2.row(static_cast<int>(i)));
          }
          kps = std::move(k2);
          desc = d2;
        }
      }
      if (desc.rows == static_cast<int>(kps.size())) {
        const double inv = 1.0 / rf.scale;
        rf.points.reserve(kps.size());
        for (const auto& k : kps)
          rf.points.emplace_back(static_cast<float>((k.pt.x + 0.5) * inv - 0.5),
                                 static_cast<float>((k.pt.y + 0.5) * inv - 0.5));
        rf.descriptors = desc;
      }
    }
  } catch (const cv::Exception&) {
    rf.points.clear();
    rf.descriptors = cv::Mat();
  } catch (const std::exception&) {
    rf.points.clear();
    rf.descriptors = cv::Mat();
  }
  rf.image.release();
  rf.mask.release();
  rf.extract_ms = sw.ms();
}

bool FeatureMatcher::ensureRobust(const Features& f) const {
  if (!f.robust) return false;
  try {
    std::call_once(f.robust->once, [&] { computeRobust(*f.robust); });
  } catch (const std::exception&) {
    return false;
  }
  return !f.robust->points.empty();
}

MatchResult FeatureMatcher::matchRobust(const Features& db, const Features& live) const {
  MatchResult r;
  const int need = std::max(4, opt_.min_matches);
  if (!db.robust || !live.robust) {
    r.reason = "no robust-tier features (extracted with the tier off)";
    return r;
  }
  try {
    std::call_once(db.robust->once, [&] { computeRobust(*db.robust); });
    std::call_once(live.robust->once, [&] { computeRobust(*live.robust); });
    const RobustFeatures& a = *db.robust;
    const RobustFeatures& b = *live.robust;
    if (static_cast<int>(a.points.size()) < need || static_cast<int>(b.points.size()) < need) {
      r.reason = std::to_string(a.points.size()) + " database and " + std::to_string(b.points.size()) +
                 " live features, need " + std::to_string(need);
      return r;
    }
    const int norm = a.descriptors.type() == CV_32F ? cv::NORM_L2 : cv::NORM_HAMMING;
    std::vector<Nearest2> fwd, bwd;
    if (opt_.robust_max_shift > 0) {
      // Both directions' two nearest neighbours among the points within the shift limit only.
      const double lim = opt_.robust_max_shift * std::max(db.image_size.width, live.image_size.width);
      const double r2 = lim * lim;
      fwd.assign(a.points.size(), Nearest2{});
      bwd.assign(b.points.size(), Nearest2{});
      auto push = [](Nearest2& n, int idx, double d) {
        if (d < n.d1) {
          n.d2 = n.d1;
          n.d1 = d;
          n.best = idx;
        } else if (d < n.d2) {
          n.d2 = d;
        }
      };
      for (int i = 0; i < static_cast<int>(a.points.size()); ++i) {
        const cv::Point2f& p = a.points[static_cast<size_t>(i)];
        for (int j = 0; j < static_cast<int>(b.points.size()); ++j) {
          const cv::Point2f& q = b.points[static_cast<size_t>(j)];
          const double dx = p.x - q.x, dy = p.y - q.y;
          if (dx * dx + dy * dy > r2) continue;
          const double d = cv::norm(a.descriptors.row(i), b.descriptors.row(j), norm);
          push(fwd[static_cast<size_t>(i)], j, d);
          push(bwd[static_cast<size_t>(j)], i, d);
        }
      }
    } else {
      cv::BFMatcher bf(norm, false);
      std::vector<std::vector<cv::DMatch>> knn_fwd, knn_bwd;
      bf.knnMatch(a.descriptors, b.descriptors, knn_fwd, 2);
      bf.knnMatch(b.descriptors, a.descriptors, knn_bwd, 2);
      fwd = fromKnn(knn_fwd);
      bwd = fromKnn(knn_bwd);
    }
    const double ratio = opt_.robust_ratio;
    auto passes = [ratio](const Nearest2& n) { return n.best >= 0 && n.d1 < ratio * n.d2; };
    std::vector<cv::Point2f> src, dst;
    for (int i = 0; i < static_cast<int>(fwd.size()); ++i) {
      const Nearest2& f = fwd[static_cast<size_t>(i)];
      if (!passes(f)) continue;
      const Nearest2& g = bwd[static_cast<size_t>(f.best)];
      if (!passes(g) || g.best != i) continue;
      src.push_back(a.points[static_cast<size_t>(i)]);
      dst.push_back(b.points[static_cast<size_t>(f.best)]);
    }
    // The fast tier's ORB matches join the pool (within the same shift limit): where each tier alone finds
    // a few true correspondences (mixed weather: 4-5 ORB and 5-8 SIFT inliers), together they reach the
    // inliers a homography is trusted with.
    if (db.descriptors.rows == static_cast<int>(db.points.size()) && db.descriptors.rows >= 2 &&
        live.descriptors.rows == static_cast<int>(live.points.size()) && live.descriptors.rows >= 2 &&
        db.descriptors.cols == kDescriptorBytes && live.descriptors.cols == kDescriptorBytes) {
      std::vector<Nearest2> f2, b2;
      nearestBothWays(db.descriptors, live.descriptors, f2, b2);
      const double lim = opt_.robust_max_shift * std::max(db.image_size.width, live.image_size.width);
      const double ratio_fast = opt_.ratio;
      for (int i = 0; i < static_cast<int>(f2.size()); ++i) {
        const Nearest2& f = f2[static_cast<size_t>(i)];
        if (f.best < 0 || !(f.d1 < ratio_fast * f.d2)) continue;
        const Nearest2& g = b2[static_cast<size_t>(f.best)];
        if (g.best != i || !(g.d1 < ratio_fast * g.d2)) continue;
        const cv::Point2f& p = db.points[static_cast<size_t>(i)];
        const cv::Point2f& q = live.points[static_cast<size_t>(f.best)];
        if (lim > 0 && std::hypot(p.x - q.x, p.y - q.y) > lim) continue;
        src.push_back(p);
        dst.push_back(q);
      }
    }
    r.matches = static_cast<int>(src.size());
    if (r.matches < need) {
      r.reason = std::to_string(r.matches) + " matches, need " + std::to_string(need);
      return r;
    }
    std::vector<uchar> mask;
    cv::Mat Hm = cv::findHomography(src, dst, cv::RANSAC, opt_.ransac_threshold_px, mask,
                                    opt_.ransac_max_iters, opt_.ransac_confidence);
    if (Hm.empty() || Hm.rows != 3 || Hm.cols != 3) {
      r.reason = "RANSAC found no homography in " + std::to_string(r.matches) + " matches";
      return r;
    }
    Hm.convertTo(Hm, CV_64F);
    cv::Matx33d H(Hm.ptr<double>());
    std::vector<cv::Point2f> in_src, in_dst;
    for (size_t k = 0; k < src.size() && k < mask.size(); ++k)
      if (mask[k]) {
        in_src.push_back(src[k]);
        in_dst.push_back(dst[k]);
      }
    r.inliers = static_cast<int>(in_src.size());
    if (r.inliers < need) {
      r.reason = std::to_string(r.inliers) + " inliers, need " + std::to_string(need);
      return r;
    }
    if (opt_.refit_threshold_px > 0) {
      // The same shrinking least-squares refit as the fast tier (keypoints of the robust tier are sub-pixel).
      double thr = opt_.refit_threshold_px;
      for (int round = 0; round < 3; ++round, thr /= 3.0) {
        std::vector<cv::Point2f> s2, d2;
        for (size_t k = 0; k < in_src.size(); ++k) {
          const cv::Point2d q = applyH(H, in_src[k]);
          if (std::hypot(q.x - in_dst[k].x, q.y - in_dst[k].y) <= thr) {
            s2.push_back(in_src[k]);
            d2.push_back(in_dst[k]);
          }
        }
        if (static_cast<int>(s2.size()) < need) break;
        cv::Mat Hr = cv::findHomography(s2, d2, 0);
        if (Hr.empty()) break;
        Hr.convertTo(Hr, CV_64F);
        const cv::Matx33d Hn(Hr.ptr<double>());
        if (!degenerateReason(Hn, db.image_size, opt_.max_scale_change).empty()) break;
        H = Hn;
      }
    }
    if (std::string why = degenerateReason(H, db.image_size, opt_.max_scale_change); !why.empty()) {
      r.reason = why;
      return r;
    }
    r.H = normalizeH(H);
    r.db_points = std::move(in_src);
    r.live_points = std::move(in_dst);
    r.ok = true;
  } catch (const cv::Exception& e) {
    MatchResult fail;
    fail.reason = std::string("OpenCV error in robust matching: ") + e.what();
    return fail;
  } catch (const std::exception& e) {
    MatchResult fail;
    fail.reason = std::string("error in robust matching: ") + e.what();
    return fail;
  }
  return r;
}

MatchResult FeatureMatcher::matchFast(const Features& db, const Features& live) const {
  MatchResult r;
  const int need = std::max(4, opt_.min_matches);
  auto invalid = [](const Features& f) {
    return f.descriptors.rows != static_cast<int>(f.points.size()) ||
           (!f.points.empty() && (f.descriptors.type() != CV_8U || f.descriptors.cols != kDescriptorBytes));
  };
  if (invalid(db) || invalid(live)) {
    r.reason = "features are inconsistent (points and descriptor rows differ, or not ORB descriptors)";
    return r;
  }
  if (static_cast<int>(db.points.size()) < need || static_cast<int>(live.points.size()) < need) {
    r.reason = std::to_string(db.points.size()) + " database and " + std::to_string(live.points.size()) +
               " live features, need " + std::to_string(need);
    return r;
  }
  try {
    std::vector<Nearest2> fwd, bwd;
    if (opt_.fused_knn) {
      nearestBothWays(db.descriptors, live.descriptors, fwd, bwd);
    } else {
      cv::BFMatcher bf(cv::NORM_HAMMING, false);
      // Separate output vectors: knnMatch appends to a non-empty one rather than replacing it.
      std::vector<std::vector<cv::DMatch>> knn_fwd, knn_bwd;
      bf.knnMatch(db.descriptors, live.descriptors, knn_fwd, 2);
      fwd = fromKnn(knn_fwd);
      if (opt_.cross_check) {
        bf.knnMatch(live.descriptors, db.descriptors, knn_bwd, 2);
        bwd = fromKnn(knn_bwd);
      }
    }
    // A ratio of 1 keeps every best match that is strictly better than the runner-up.
    const double ratio = opt_.ratio;
    auto passes = [ratio](const Nearest2& n) { return n.best >= 0 && n.d1 < ratio * n.d2; };
    std::vector<Candidate> cand;
    for (int i = 0; i < static_cast<int>(fwd.size()); ++i) {
      const Nearest2& f = fwd[static_cast<size_t>(i)];
      if (!passes(f)) continue;
      if (opt_.cross_check) {
        const Nearest2& b = bwd[static_cast<size_t>(f.best)];
        if (!passes(b) || b.best != i) continue;
      }
      cand.push_back({i, f.best, static_cast<float>(f.d1)});
    }
    r.matches = static_cast<int>(cand.size());
    if (r.matches < need) {
      r.reason = std::to_string(r.matches) + " matches, need " + std::to_string(need);
      return r;
    }

    // RANSAC on a candidate set; returns the inlier subset and sets H.
    auto ransac = [&](const std::vector<Candidate>& set, cv::Matx33d& H) {
      std::vector<cv::Point2f> src, dst;
      src.reserve(set.size());
      dst.reserve(set.size());
      for (const auto& c : set) {
        src.push_back(db.points[static_cast<size_t>(c.db)]);
        dst.push_back(live.points[static_cast<size_t>(c.live)]);
      }
      std::vector<uchar> mask;
      cv::Mat Hm = cv::findHomography(src, dst, cv::RANSAC, opt_.ransac_threshold_px, mask,
                                      opt_.ransac_max_iters, opt_.ransac_confidence);
      std::vector<Candidate> in;
      if (Hm.empty() || Hm.rows != 3 || Hm.cols != 3) return in;
      Hm.convertTo(Hm, CV_64F);
      H = cv::Matx33d(Hm.ptr<double>());
      for (size_t k = 0; k < set.size() && k < mask.size(); ++k)
        if (mask[k]) in.push_back(set[k]);
      return in;
    };

    cv::Matx33d H = cv::Matx33d::eye();
    std::vector<Candidate> in = ransac(cand, H);
    if (static_cast<int>(in.size()) < need) {
      r.inliers = static_cast<int>(in.size());
      r.reason = in.empty() ? "RANSAC found no homography in " + std::to_string(r.matches) + " matches"
                            : std::to_string(in.size()) + " inliers, need " + std::to_string(need);
      return r;
    }

    if (opt_.guided_radius_px > 0) {
      // Guided matching: with a first homography known, each database point is matched only against live
      // points near its predicted position, which recovers correct matches the global ratio test rejected on
      // repetitive texture. RANSAC then re-estimates on the larger, more even set.
      std::vector<Candidate> guided =
          guidedMatches(db, live, H, opt_.guided_radius_px, opt_.ratio, opt_.guided_max_distance);
      if (guided.size() > in.size()) {
        cv::Matx33d Hg = cv::Matx33d::eye();
        std::vector<Candidate> in_g = ransac(guided, Hg);
        if (in_g.size() > in.size() && degenerateReason(Hg, db.image_size, opt_.max_scale_change).empty()) {
          H = Hg;
          in = std::move(in_g);
        }
      }
    }

    if (opt_.grid_cells > 0) {
      // The original code's second pass: at most grid_max_per_cell best inliers per cell of the database
      // image, so that a dense textured patch does not dominate the re-estimated homography.
      const int n = opt_.grid_cells;
      const double cw = std::max(1, db.image_size.width) / double(n);
      const double ch = std::max(1, db.image_size.height) / double(n);
      std::vector<std::vector<Candidate>> cells(static_cast<size_t>(n) * n);
      for (const auto& c : in) {
        const cv::Point2f& p = db.points[static_cast<size_t>(c.db)];
        const int gx = std::clamp(static_cast<int>(p.x / cw), 0, n - 1);
        const int gy = std::clamp(static_cast<int>(p.y / ch), 0, n - 1);
        cells[static_cast<size_t>(gy) * n + gx].push_back(c);
      }
      std::vector<Candidate> kept;
      for (auto& cell : cells) {
        std::stable_sort(cell.begin(), cell.end(),
                         [](const Candidate& a, const Candidate& b) { return a.distance < b.distance; });
        const size_t keep = std::min(cell.size(), static_cast<size_t>(opt_.grid_max_per_cell));
        kept.insert(kept.end(), cell.begin(), cell.begin() + static_cast<std::ptrdiff_t>(keep));
      }
      cv::Matx33d H2 = cv::Matx33d::eye();
      std::vector<Candidate> in2 = ransac(kept, H2);
      if (static_cast<int>(in2.size()) < need) {
        r.inliers = static_cast<int>(in2.size());
        r.reason = "grid pass: " + std::to_string(in2.size()) + " inliers, need " + std::to_string(need);
        return r;
      }
      H = H2;
      in = std::move(in2);
    }

    if (opt_.refit_threshold_px > 0) {
      // RANSAC's final fit weighs every inlier within the threshold equally, so a few points a pixel or two
      // off (a corner cut by an occluder in one image) bias it. Refit by least squares on the inliers that
      // agree with the model, three times with a threshold shrinking from refit_threshold_px to a ninth of
      // it: exact correspondences then give an exact homography.
      double thr = opt_.refit_threshold_px;
      for (int round = 0; round < 3; ++round, thr /= 3.0) {
        std::vector<cv::Point2f> src, dst;
        for (const auto& c : in) {
          const cv::Point2f& a = db.points[static_cast<size_t>(c.db)];
          const cv::Point2f& b = live.points[static_cast<size_t>(c.live)];
          const cv::Point2d q = applyH(H, a);
          if (std::hypot(q.x - b.x, q.y - b.y) <= thr) {
            src.push_back(a);
            dst.push_back(b);
          }
        }
        if (static_cast<int>(src.size()) < need) break;
        cv::Mat Hr = cv::findHomography(src, dst, 0);
        if (Hr.empty()) break;
        Hr.convertTo(Hr, CV_64F);
        const cv::Matx33d Hn(Hr.ptr<double>());
        if (!degenerateReason(Hn, db.image_size, opt_.max_scale_change).empty()) break;
        H = Hn;
      }
    }

    r.inliers = static_cast<int>(in.size());
    if (std::string why = degenerateReason(H, db.image_size, opt_.max_scale_change); !why.empty()) {
      r.reason = why;
      return r;
    }
    r.H = normalizeH(H);
    r.db_points.reserve(in.size());
    r.live_points.reserve(in.size());
    for (const auto& c : in) {
      r.db_points.push_back(db.points[static_cast<size_t>(c.db)]);
      r.live_points.push_back(live.points[static_cast<size_t>(c.live)]);
    }
    r.ok = true;
  } catch (const cv::Exception& e) {
    MatchResult fail;
    fail.reason = std::string("OpenCV error in matching: ") + e.what();
    return fail;
  } catch (const std::exception& e) {
    MatchResult fail;
    fail.reason = std::string("error in matching: ") + e.what();
    return fail;
  }
  return r;
}

}  // namespace sd
