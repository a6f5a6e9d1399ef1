// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// A small ray-cast scene and a spinning LiDAR on a moving ego, for the ICP and odometry tests.
// Street canyon: ground plane, building blocks on both sides, parked boxes and poles.
// The sensor spins clockwise (like KITTI's HDL-64): azimuth +pi (behind) at the start of the sweep.

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "snow/icp.hpp"
#include "snow/types.hpp"

namespace snow::test {

struct Box {
  Eigen::Vector3d lo;
  Eigen::Vector3d hi;
};
struct Pole {
  Eigen::Vector2d xy;
  double radius_m;
  double height_m;
};

struct Scene {
  double ground_z_m = 0.0;
  std::vector<Box> boxes;
  std::vector<Pole> poles;

  /// Distance along the unit ray from `o` to the first surface, or nullopt.
  [[nodiscard]] std::optional<double> cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                           double max_range_m) const {
    double best = max_range_m;
    bool hit = false;
    if (d.z() < -1e-9) {
      const double t = (ground_z_m - o.z()) / d.z();
      if (t > 0 && t < best) {
        best = t;
        hit = true;
      }
    }
    for (const Box& b : boxes) {  // slab test
      double t0 = 0;
      double t1 = best;
      bool ok = true;
      for (int a = 0; a < 3 && ok; ++a) {
        if (std::abs(d(a)) < 1e-12) {
          ok = o(a) >= b.lo(a) && o(a) <= b.hi(a);
          continue;
        }
        double ta = (b.lo(a) - o(a)) / d(a);
        double tb = (b.hi(a) - o(a)) / d(a);
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        ok = t0 <= t1;
      }
      if (ok && t0 > 1e-6 && t0 < best) {
        best = t0;
        hit = true;
      }
    }
    for (const Pole& p : poles) {  // vertical cylinder from the ground
      const Eigen::Vector2d oc = o.head<2>() - p.xy;
      const Eigen::Vector2d dd = d.head<2>();
      const double a = dd.squaredNorm();
      if (a < 1e-12) continue;
      const double bq = 2 * oc.dot(dd);
      const double c = oc.squaredNorm() - p.radius_m * p.radius_m;
      const double disc = bq * bq - 4 * a * c;
      if (disc < 0) continue;
      const double t = (-bq - std::sqrt(disc)) / (2 * a);
      const double z = o.z() + t * d.z();
      if (t > 1e-6 && t < best && z >= ground_z_m && z <= ground_z_m + p.height_m) {
        best = t;
        hit = true;
      }
    }
    if (!hit) return std::nullopt;
    return best;
  }
};

/// Street canyon along +x from x = -60 to 160 m.
inline Scene make_street_scene(unsigned seed = 7) {
  Scene s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (double x = -60; x < 160;) {
    const double len = 4 + 6 * u(rng);
    for (int side : {-1, 1}) {
      const double setback = 9 + 4 * u(rng);
      const double depth = 6 + 4 * u(rng);
      const double h = 5 + 10 * u(rng);
      const double y0 = side > 0 ? setback : -setback - depth;
      s.boxes.push_back({Eigen::Vector3d(x, y0, 0), Eigen::Vector3d(x + len - 1.5, y0 + depth, h)});
    }
    x += len;
  }
  for (double x = -50; x < 150; x += 6 + 5 * u(rng)) {  // parked cars
    const double y = (u(rng) < 0.5 ? -1 : 1) * (5.5 + u(rng));
    s.boxes.push_back({Eigen::Vector3d(x, y - 0.9, 0), Eigen::Vector3d(x + 4.2, y + 0.9, 1.5)});
    s.boxes.push_back({Eigen::Vector3d(x + 0.8, y - 0.8, 1.5), Eigen::Vector3d(x + 3.0, y + 0.8, 2.0)});
  }
  for (double x = -55; x < 155; x += 2 + 3 * u(rng)) {  // poles and trunks on both sides
    const double y = (u(rng) < 0.5 ? -1 : 1) * (7.0 + 1.5 * u(rng));
    s.poles.push_back({Eigen::Vector2d(x, y), 0.15 + 0.25 * u(rng), 3 + 5 * u(rng)});
  }
  for (double x = -50; x < 150; x += 15 + 10 * u(rng)) {  // kiosks and bus shelters
    const double y = (u(rng) < 0.5 ? -1 : 1) * (7.5 + u(rng));
    s.boxes.push_back({Eigen::Vector3d(x, y - 0.6, 0), Eigen::Vector3d(x + 1.2 + u(rng), y + 0.6, 2.5)});
  }
  return s;
}

/// Road tunnel along +x: a 10 m wide, 6 m high rectangular bore from the portal at `portal_x_m`
/// to 400 m past it (floor, two walls, ceiling: nothing varies along x inside), entered from an
/// open forecourt with two buildings, a kiosk and poles 15-35 m before the portal, which
/// constrain the motion along x only while they are in range.
inline Scene make_tunnel_scene(double portal_x_m = 5.0) {
  Scene s;
  const double x0 = portal_x_m;
  const double x1 = portal_x_m + 400;
  s.boxes.push_back({Eigen::Vector3d(x0, 5, 0), Eigen::Vector3d(x1, 6, 7)});     // left wall
  s.boxes.push_back({Eigen::Vector3d(x0, -6, 0), Eigen::Vector3d(x1, -5, 7)});   // right wall
  s.boxes.push_back({Eigen::Vector3d(x0, -6, 6), Eigen::Vector3d(x1, 6, 7)});    // ceiling
  s.boxes.push_back({Eigen::Vector3d(x0, 6, 0), Eigen::Vector3d(x0 + 1, 40, 15)});   // portal face
  s.boxes.push_back({Eigen::Vector3d(x0, -40, 0), Eigen::Vector3d(x0 + 1, -6, 15)});
  s.boxes.push_back({Eigen::Vector3d(x0, -6, 7), Eigen::Vector3d(x0 + 1, 6, 15)});
  const Eigen::Vector3d o(x0 - 5, 0, 0);
  s.boxes.push_back({o + Eigen::Vector3d(-30, 8, 0), o + Eigen::Vector3d(-18, 16, 9)});  // buildings
  s.boxes.push_back({o + Eigen::Vector3d(-26, -17, 0), o + Eigen::Vector3d(-16, -9, 7)});
  s.boxes.push_back({o + Eigen::Vector3d(-12, -8.5, 0), o + Eigen::Vector3d(-10.5, -7, 2.5)});  // kiosk
  for (int k = 0; k < 6; ++k) {
    const double x = o.x() - 14.0 + 3.0 * k;
    s.poles.push_back({Eigen::Vector2d(x, k % 2 == 0 ? 7.5 : -7.5), 0.2, 4.0});
  }
  return s;
}

/// Ego trajectory: speed varying around `speed_mps` (so the sweep skew changes from frame to
/// frame), a constant yaw rate and a small roll/pitch wobble.
struct EgoMotion {
  double speed_mps = 10.0;
  double speed_swing_mps = 4.0;  ///< speed = speed_mps + swing sin(2 t)
  double yaw_rate_rps = 0.1;
  double wobble_rad = 0.004;
  double sensor_height_m = 1.8;

  [[nodiscard]] double speed(double t_s) const {
    return speed_mps + speed_swing_mps * std::sin(2.0 * t_s);
  }
  [[nodiscard]] Eigen::Isometry3d T_world_lidar(double t_s) const {
    // Planar path: integral of speed * (cos yaw, sin yaw), Simpson's rule (exact enough: the
    // ground truth uses the same function).
    constexpr int kSteps = 64;
    const double h = t_s / kSteps;
    Eigen::Vector2d xy = Eigen::Vector2d::Zero();
    for (int k = 0; k <= kSteps; ++k) {
      const double t = k * h;
      const double w = (k == 0 || k == kSteps) ? 1.0 : (k % 2 == 1 ? 4.0 : 2.0);
      xy += w * speed(t) * Eigen::Vector2d(std::cos(yaw_rate_rps * t), std::sin(yaw_rate_rps * t));
    }
    xy *= h / 3.0;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = (Eigen::AngleAxisd(yaw_rate_rps * t_s, Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(wobble_rad * std::sin(3.1 * t_s), Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(wobble_rad * std::cos(2.3 * t_s), Eigen::Vector3d::UnitX()))
                     .toRotationMatrix();
    T.translation() = Eigen::Vector3d(xy.x(), xy.y(), sensor_height_m + 0.05 * std::sin(0.7 * t_s));
    return T;
  }
};

struct LidarModel {
  int beams = 64;
  int azimuth_steps = 1024;
  double min_elevation_deg = -24.8;  // HDL-64-like
  double max_elevation_deg = 2.0;
  double max_range_m = 80;
  double range_noise_m = 0.01;
  double sweep_period_s = 0.1;
};

/// One sweep at stamp `stamp_s` (mid-sweep). With `skewed`, point i is measured from the pose at
/// its own time (stamp + time_s); otherwise every point is measured from the stamp pose.
/// `time_s` is filled either way.
/// The tunnel tests' motion: a constant 15 m/s straight along the axis, no wobble.
inline EgoMotion tunnel_ego() {
  EgoMotion ego;
  ego.speed_mps = 15.0;
  ego.speed_swing_mps = 0.0;
  ego.yaw_rate_rps = 0.0;
  ego.wobble_rad = 0.0;
  return ego;
}

/// The tunnel tests' sensor: 32 beams over +-25 deg, 0.5 deg azimuth steps, 40 m range.
inline LidarModel tunnel_lidar() {
  LidarModel lidar;
  lidar.beams = 32;
  lidar.azimuth_steps = 720;
  lidar.min_elevation_deg = -25;
  lidar.max_elevation_deg = 25;
  lidar.max_range_m = 40;
  return lidar;
}

inline PointCloud simulate_sweep(const Scene& scene, const EgoMotion& ego, const LidarModel& lidar,
                                 double stamp_s, bool skewed, std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, lidar.range_noise_m);
  PointCloud cloud;
  const double pi = std::numbers::pi;
  for (int a = 0; a < lidar.azimuth_steps; ++a) {
    const double frac = (a + 0.5) / lidar.azimuth_steps;       // 0..1 over the sweep
    const double t_rel = (frac - 0.5) * lidar.sweep_period_s;  // relative to the stamp
    const double azimuth = pi - 2 * pi * frac;                 // clockwise from behind
    const Eigen::Isometry3d T = ego.T_world_lidar(skewed ? stamp_s + t_rel : stamp_s);
    for (int b = 0; b < lidar.beams; ++b) {
      const double el = (lidar.min_elevation_deg +
                         (lidar.max_elevation_deg - lidar.min_elevation_deg) * b / (lidar.beams - 1)) *
                        pi / 180.0;
      const Eigen::Vector3d d_lidar(std::cos(el) * std::cos(azimuth), std::cos(el) * std::sin(azimuth),
                                    std::sin(el));
      const Eigen::Vector3d d_world = T.linear() * d_lidar;
      const auto range = scene.cast(T.translation(), d_world, lidar.max_range_m);
      if (!range) continue;
      const double r = *range + noise(rng);
      if (r < 1.0) continue;
      cloud.xyz.push_back((r * d_lidar).cast<float>());
      cloud.time_s.push_back(static_cast<float>(t_rel));
    }
  }
  return cloud;
}

}  // namespace snow::test
