// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Links libsnow from an install tree and checks real computations through the public API only:
// a camera projection, HDBSCAN* on two separated blobs, the SAM2 factory's error on a missing
// model (which exercises the ONNX Runtime-linked part of the library when it was built with it),
// and the whole pipeline over a short synthetic sequence, as the README shows it.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <snow/camera.hpp>
#include <snow/cluster.hpp>
#include <snow/error.hpp>
#include <snow/io.hpp>
#include <snow/pipeline.hpp>
#include <snow/synth.hpp>
#include <snow/segmenter_factory.hpp>
#include <snow/types.hpp>

int main() {
  snow::PinholeCamera cam;
  cam.width_px = 640;
  cam.height_px = 480;
  cam.fx = cam.fy = 500;
  cam.cx = 320;
  cam.cy = 240;
  const auto uv = snow::project(cam, Eigen::Vector3d(1.0, 0.0, 5.0));
  if (!uv || std::abs(uv->x() - 420.0) > 1e-9 || std::abs(uv->y() - 240.0) > 1e-9) {
    std::puts("snow_consumer: projection mismatch");
    return 1;
  }

  std::vector<Eigen::Vector3d> points;
  for (int blob = 0; blob < 2; ++blob) {
    for (int i = 0; i < 40; ++i) {
      const double a = 0.37 * i;
      points.emplace_back(blob * 20.0 + 0.3 * std::cos(a), 0.3 * std::sin(a), 0.01 * i);
    }
  }
  snow::HdbscanConfig hdb;
  hdb.min_cluster_size = 10;
  const snow::HdbscanResult result = snow::cluster_hdbscan(points, hdb);
  if (result.num_clusters != 2 || result.labels.front() == result.labels.back() ||
      result.labels.front() < 0 || result.labels.back() < 0) {
    std::printf("snow_consumer: HDBSCAN found %zu clusters, expected 2\n", result.num_clusters);
    return 1;
  }

  snow::SegmenterConfig seg;
  seg.backend = "sam2";
  seg.sam2.encoder_path = "/nonexistent/encoder.onnx";
  seg.sam2.decoder_path = "/nonexistent/decoder.onnx";
  try {
    (void)snow::make_segmenter(seg);
    std::puts("snow_consumer: SAM2 factory accepted a missing model");
    return 1;
  } catch (const snow::Error& e) {
    if (std::string(e.what()).find("onnx") == std::string::npos) {
      std::printf("snow_consumer: SAM2 error does not name the model: %s\n", e.what());
      return 1;
    }
  }
  const std::filesystem::path seq = std::filesystem::temp_directory_path() / "snow_consumer_sequence";
  snow::SynthConfig synth;
  synth.num_frames = 3;
  (void)snow::generate_sequence(synth, seq);
  auto loader = snow::open_dataloader("native", seq, "");
  snow::PipelineConfig config;
  snow::apply_sequence_defaults(config.odometry, loader->info());
  snow::Pipeline pipeline(loader->info(), config);
  for (std::size_t i = 0; i < loader->size(); ++i) pipeline.process(loader->load(i));
  pipeline.finish();
  const snow::FourDsg graph = pipeline.scene_graph();
  std::filesystem::remove_all(seq);
  if (graph.frames.size() != 3 || graph.objects.empty()) {
    std::printf("snow_consumer: pipeline gave %zu frames, %zu objects\n", graph.frames.size(), graph.objects.size());
    return 1;
  }
  std::printf("snow_consumer: ok (pipeline: %zu objects over %zu frames)\n", graph.objects.size(), graph.frames.size());
  return 0;
}
