#include "core/time.h"

#include <cstdio>
#include <ctime>

namespace sd {

std::string formatUtcIso(Nanos utc_ns) {
  std::time_t secs = static_cast<std::time_t>(utc_ns / 1000000000);
  Nanos frac = utc_ns % 1000000000;
  if (frac < 0) {
    frac += 1000000000;
    --secs;
  }
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%09lldZ", tm.tm_year + 1900, tm.tm_mon + 1,
                tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<long long>(frac));
  return buf;
}

}  // namespace sd
