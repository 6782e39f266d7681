// A database folder's poses.csv (`file,lat,lon,heading,pitch,fov[,alt,roll,camera_height_m]`,
// src/io/folder_view_source.cpp): `safedrive align --db-dir`, `safedrive replay --db-dir`. The folder holds
// one file, a.jpg (the name the seeds use): opening only checks that the listed images exist.
#include "../support.h"
#include "io/folder_view_source.h"

SD_FUZZ_READER(db_poses) {
  static const std::string dir = [] {
    const std::string p = sd::fuzz::writeScratch("db/a.jpg", "not decoded when the folder is opened");
    return p.substr(0, p.size() - 6);
  }();
  sd::fuzz::writeScratch("db/poses.csv", data);
  sd::FolderViewSource source(dir);
}
