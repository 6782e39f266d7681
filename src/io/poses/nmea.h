#pragma once
// NMEA 0183 logs: RMC, GGA and VTG from the talkers GP, GN, GL and GA (other sentences are ignored).
//
// Every sentence's checksum (XOR of the bytes between '$' and '*', two hex digits) is verified: a missing or
// wrong checksum is a bad line. Sentences of one epoch (the same hhmmss.ss; VTG, which has no time, joins the
// epoch before it) are merged into one fix: position from GGA or RMC, altitude from GGA, speed and course
// from RMC or VTG. An epoch whose RMC says status V or whose GGA says quality 0 has no fix (counted in
// no_fix). t_s is Unix time (UTC) once an RMC date is in the log (epochs before it are dated by counting
// midnights back), else seconds since the first epoch's midnight (UTC), a day added whenever the time of day
// wraps.
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

PoseReadResult readNmeaText(const std::string& text, const std::string& source,
                            const PoseReadOptions& options = {});
PoseReadResult readNmeaFile(const std::string& path, const PoseReadOptions& options = {});

/// Whether a line looks like an NMEA sentence ("$" + 5 letters + ",").
bool looksLikeNmea(const std::string& line);

/// The checksum of a sentence's body (between '$' and '*').
unsigned nmeaChecksum(const std::string& body);

}  // namespace sd
