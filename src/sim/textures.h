#pragma once
// Procedural textures, generated once per object from (seed, object id): building facades with windows,
// doors, shop signs, brick, stone and plaster, so that every facade differs (feature matching needs
// structure, not one repeated tile); and tree billboards with alpha.
#include <cstdint>
#include <opencv2/core.hpp>

namespace sd::sim {

struct FacadeTexture {
  cv::Mat bgr;  ///< CV_8UC3, row 0 = top of the facade
  cv::Mat lit;  ///< CV_8U, 255 on windows lit at night
  double px_per_m = 20;
};

/// A facade of width_m x height_m.
FacadeTexture makeFacade(std::uint64_t seed, double width_m, double height_m, int px_per_m);

/// A tree billboard (CV_8UC4, alpha in channel 3) of width_m x height_m, row 0 = top.
cv::Mat makeTree(std::uint64_t seed, double width_m, double height_m, int px_per_m);

/// Moves a colour out of the lane detector's white (180,180,190)-(255,255,255) and yellow
/// (0,150,170)-(150,255,255) BGR ranges, with a margin, so scenery is never mistaken for clear paint.
cv::Vec3b keepOutOfPaintRanges(cv::Vec3b bgr);

}  // namespace sd::sim
