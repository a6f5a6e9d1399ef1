// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "poses.hpp"

#include <fstream>
#include <sstream>

#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow::app {

std::vector<Eigen::Isometry3d> read_poses_kitti_or_tum(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw IoError(path + ": cannot open");
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream is(line);
    std::size_t n = 0;
    for (std::string tok; is >> tok;) ++n;
    if (n == 8) return read_poses_tum(path);
    break;
  }
  return read_poses_kitti(path);
}

}  // namespace snow::app
