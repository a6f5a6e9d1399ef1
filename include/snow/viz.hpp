// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "snow/fourdsg.hpp"

namespace snow {

/// Options of the bird's-eye-view picture.
struct BevOptions {
  int size_px = 1000;            ///< square picture side
  double metres_per_px = 0.08;   ///< scale (0.08: an 80 m square)
  double ahead_m = 20.0;         ///< the picture centre lies this far ahead of the newest ego pose
  bool draw_edges = true;        ///< relation edges of the newest frame
  bool draw_tracks = true;       ///< centroid trajectories over the window
};

/// Bird's-eye view of a 4DSG in the ego frame of its newest frame (x forward = up, y left = left):
/// ego trajectory, object boxes (shape-token extents of the newest observation, drawn as their
/// world-frame footprint) with ids, centroid tracks and the newest frame's relation edges.
cv::Mat3b render_bev(const FourDsg& graph, const BevOptions& options = {});

/// One object's mask in a camera image, for overlays.
struct OverlayObject {
  ObjectId id = 0;
  cv::Mat1b mask;        ///< image-sized
  const StepView* view = nullptr;  ///< patch tokens of this mask, optional
  /// Holds every non-zero pixel of `mask` (MaskResult::bounds_px), so that drawing reads only
  /// this box; empty = unknown (the mask is scanned for it).
  cv::Rect bounds_px{};
};

/// Camera overlay: masks tinted by object colour (`object_colour` of prompt.hpp, the palette of
/// every libsnow picture) with outlines, the patch-token grid cells of
/// each object outlined, and ids drawn at the mask centres.
cv::Mat3b render_overlay(const cv::Mat3b& bgr, const std::vector<OverlayObject>& objects);

/// Options of the bird's-eye view of a point map.
struct CloudBevOptions {
  double metres_per_px = 0.25;   ///< pixel side
  int max_side_px = 4096;        ///< the pixel side grows until the picture fits this (0 = no cap)
  double margin_m = 2.0;         ///< added around the points' (and trajectory's) extent
  /// Height colour range (metres, world z): a pixel's highest point runs from dark blue at
  /// `z_low_m` to yellow at `z_high_m`. Equal values = from the 2nd and 98th percentile of the points.
  double z_low_m = 0.0;
  double z_high_m = 0.0;
};

/// Bird's-eye view of a world-frame point map (x to the right, y up the picture): each pixel
/// coloured by its highest point, empty pixels black, and the trajectory (the translations of
/// `T_world_sensor`, optional) drawn on top, white, with its start marked. Deterministic.
/// Non-finite points are skipped. Throws std::invalid_argument when `metres_per_px` is not > 0.
cv::Mat3b render_cloud_bev(const std::vector<Eigen::Vector3d>& points_world,
                           const std::vector<Eigen::Isometry3d>& trajectory = {},
                           const CloudBevOptions& options = {});

}  // namespace snow
