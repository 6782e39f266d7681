#include "core/progress.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>

namespace sd {

namespace {
std::int64_t nowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

ProgressBar::ProgressBar(std::string what, bool on, std::FILE* out, int is_tty)
    : what_(std::move(what)),
      on_(on && out != nullptr),
      out_(out),
      tty_(is_tty < 0 ? (out != nullptr && ::isatty(::fileno(out)) == 1) : is_tty != 0) {}

ProgressBar::~ProgressBar() { finish(); }

void ProgressBar::update(long long done, long long total, const std::string& phase) {
  if (!on_) return;
  if (total <= 0) {
    const std::string figures = std::to_string(done);
    if (tty_) {
      draw(-1, figures, phase, false);
    } else if (done - last_count_line_ >= untotalled_every) {
      last_count_line_ = done;
      std::fprintf(out_, "%s: %s%s%s\n", what_.c_str(), figures.c_str(), phase.empty() ? "" : " ",
                   phase.c_str());
      std::fflush(out_);
    }
    return;
  }
  const double f = std::clamp(static_cast<double>(done) / static_cast<double>(total), 0.0, 1.0);
  draw(f, std::to_string(done) + "/" + std::to_string(total), phase, done >= total);
}

void ProgressBar::updateFraction(double fraction, const std::string& phase) {
  if (!on_) return;
  const double f = std::clamp(fraction, 0.0, 1.0);
  draw(f, {}, phase, f >= 1.0);
}

void ProgressBar::draw(double f, const std::string& figures, const std::string& phase, bool last) {
  if (tty_) {
    const std::int64_t now = nowNs();
    if (drawn_ && !last && now - last_draw_ns_ < std::int64_t{min_interval_ms} * 1'000'000) return;
    last_draw_ns_ = now;
    drawn_ = true;
    finished_ = false;
    std::string line = "\r" + what_;
    if (f >= 0) {
      const int width = 40, filled = static_cast<int>(f * width + 0.5);
      std::string bar(static_cast<std::size_t>(filled), '#');
      bar.resize(width, '.');
      char pct[16];
      std::snprintf(pct, sizeof pct, " %5.1f%%", f * 100.0);
      line += " [" + bar + "]" + pct;
    }
    if (!figures.empty()) line += " (" + figures + ")";
    if (!phase.empty()) line += " " + phase;
    line += "   ";  // clears the tail of a longer previous line
    std::fputs(line.c_str(), out_);
  } else {
    const int decile = static_cast<int>(f * 10);
    if (decile <= last_decile_) return;
    last_decile_ = decile;
    // "db build: 20/200 (10.0%)", or "synth: 50.0% render" (a fraction only).
    std::string line = what_ + ":";
    char pct[16];
    std::snprintf(pct, sizeof pct, "%.1f%%", f * 100.0);
    line += figures.empty() ? " " + std::string(pct) : " " + figures + " (" + pct + ")";
    if (!phase.empty()) line += " " + phase;
    std::fprintf(out_, "%s\n", line.c_str());
  }
  std::fflush(out_);
}

void ProgressBar::finish() {
  if (!on_ || !tty_ || !drawn_ || finished_) return;
  finished_ = true;
  std::fputs("\n", out_);
  std::fflush(out_);
}

}  // namespace sd
