// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/types.hpp"

#include "snow/error.hpp"

namespace snow {

PointCloud PointCloud::select(const std::vector<std::size_t>& indices) const {
  PointCloud out;
  out.xyz.reserve(indices.size());
  if (has_intensity()) out.intensity.reserve(indices.size());
  if (has_time()) out.time_s.reserve(indices.size());
  if (has_ring()) out.ring.reserve(indices.size());
  for (std::size_t i : indices) {
    SNOW_CHECK(i < xyz.size(), "point index out of range");
    out.xyz.push_back(xyz[i]);
    if (has_intensity()) out.intensity.push_back(intensity[i]);
    if (has_time()) out.time_s.push_back(time_s[i]);
    if (has_ring()) out.ring.push_back(ring[i]);
  }
  return out;
}

std::vector<std::size_t> cameras_with_images(const SequenceInfo& info, const Frame& frame) {
  std::vector<std::size_t> out;
  for (std::size_t c = 0; c < info.cameras.size(); ++c) {
    const CameraImage* image = frame.find_image(info.cameras[c].name);
    if (image && !image->bgr.empty()) out.push_back(c);
  }
  return out;
}

}  // namespace snow
