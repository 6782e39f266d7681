#pragma once
// One progress line for long work (db build/import/check/fetch, synth, replay), on stderr by default.
// On a terminal: a bar redrawn in place, at most every min_interval_ms (and always at the end). Not a
// terminal (a log file, CI): a line at each tenth of the total, so that logs of long runs stay short; with
// no known total, a line every `untotalled_every` items.
#include <cstdint>
#include <cstdio>
#include <string>

namespace sd {

class ProgressBar {
 public:
  /// what: the label ("db build"); on: false prints nothing. out: where to (stderr; tests give a file)
  /// and whether it is a terminal (-1: ask isatty()).
  ProgressBar(std::string what, bool on, std::FILE* out = stderr, int is_tty = -1);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  /// done of total items (total <= 0: unknown); phase: an optional word after the figures. Never throws.
  void update(long long done, long long total, const std::string& phase = {});
  /// The same as a fraction in [0, 1] of work measured otherwise (synth's rendering units).
  void updateFraction(double fraction, const std::string& phase = {});
  /// Ends the line on a terminal (once; the destructor calls it).
  void finish();

  int min_interval_ms = 200;          ///< terminal redraws no oftener (the last item is always drawn)
  long long untotalled_every = 1000;  ///< not a terminal, unknown total: a line every this many items

 private:
  void draw(double fraction, const std::string& figures, const std::string& phase, bool last);
  std::string what_;
  bool on_;
  std::FILE* out_;
  bool tty_;
  bool drawn_ = false, finished_ = false;
  int last_decile_ = -1;
  long long last_count_line_ = 0;
  std::int64_t last_draw_ns_ = 0;
};

}  // namespace sd
