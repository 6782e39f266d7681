// Frame-time CSVs (`frame_index,pts_time_s`, src/io/video_frame_source.cpp): `safedrive replay --frames-csv`.
#include "../support.h"
#include "io/video_frame_source.h"

SD_FUZZ_READER(frame_times) { sd::readFrameTimesCsv(sd::fuzz::writeScratch("frame_times.csv", data)); }
