#pragma once
// Degree/radian factors: angles are degrees at every interface (`_deg`), radians inside the maths.
#include <numbers>

namespace sd {

inline constexpr double kDegToRad = std::numbers::pi / 180.0;
inline constexpr double kRadToDeg = 180.0 / std::numbers::pi;

}  // namespace sd
