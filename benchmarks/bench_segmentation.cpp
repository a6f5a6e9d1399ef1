// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// The default segmenter on one image with the prompts the pipeline builds (SNOW stage 3 alone):
// synthetic urban frame 20 (front camera, one prompt per ground-truth instance) and KITTI tracking
// frame 0 (HDBSCAN* proposals of configs/kitti.json on the visible points; skipped without
// ../shared/data). Variants show what the refinement costs. Mask quality of the same settings:
// `snow_eval segmentation` (docs/benchmarks.md, "Segmentation").
// The nuScenes sample (6 cameras, 1600 x 900) is timed as the pipeline's first proposal round
// runs it: the segmenter over all six images, the whole stage (`segment_frame`: projection,
// prompts, segmenter, association) and the STEP encoding of its objects (configs/nuscenes.json;
// skipped without ../shared/data/nuscenes-sample), the segmenter also with cv::grabCut and without
// refinement. BM_GrabCutRegion{Own,OpenCv}: one GrabCut call on the same 2304-pixel region.
// The data folder is $SNOW_DATA_DIR or <source>/../shared/data.
//   build/bin/bench_segmentation
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <opencv2/imgproc.hpp>

#include "detail/grabcut.hpp"
#include "grabcut_test_scene.hpp"
#include "detail/object_cap.hpp"
#include "snow/association.hpp"
#include "snow/cluster.hpp"
#include "snow/config_io.hpp"
#include "snow/default_segmenter.hpp"
#include "snow/io.hpp"
#include "snow/pipeline.hpp"
#include "snow/step.hpp"
#include "snow/synth.hpp"

namespace {

namespace fs = std::filesystem;

// One image and the prompts of its clusters.
struct Workload {
  cv::Mat3b image;
  std::vector<snow::ObjectPrompt> prompts;
  std::string error;  // non-empty: the data is missing
};

Workload synth_workload() {
  static const Workload w = [] {
    const snow::SynthScene scene(snow::SynthConfig{});
    const snow::SynthFrame f = snow::render_frame(scene, 20);
    std::map<std::uint32_t, std::vector<std::uint32_t>> by_instance;
    for (std::size_t i = 0; i < f.labels.size(); ++i) {
      if ((f.labels[i] >> 16U) != 0) by_instance[f.labels[i] >> 16U].push_back(static_cast<std::uint32_t>(i));
    }
    std::vector<std::vector<std::uint32_t>> clusters;
    for (auto& [id, points] : by_instance) clusters.push_back(std::move(points));
    const std::vector<snow::CameraProjection> proj = snow::project_cloud(f.cloud, scene.cameras());
    Workload out;
    out.image = f.images[0];
    out.prompts = snow::build_prompts(proj, clusters)[0].prompts;
    return out;
  }();
  return w;
}

fs::path data_dir() {
  const char* env = std::getenv("SNOW_DATA_DIR");
  return env != nullptr ? fs::path(env) : fs::path(SNOW_SOURCE_DIR) / ".." / "shared" / "data";
}

Workload kitti_workload() {
  static const Workload w = [] {
    Workload out;
    const fs::path root = data_dir() / "kitti-tracking-2011_09_26";
    if (!fs::exists(root / "training" / "calib" / "0000.txt")) {
      out.error = "no KITTI tracking data under " + root.string();
      return out;
    }
    const snow::PipelineConfig config =
        snow::load_pipeline_config(fs::path(SNOW_SOURCE_DIR) / "configs" / "kitti.json");
    const auto loader = snow::open_dataloader("kitti_tracking", root, "0000");
    const snow::Frame frame = loader->load(0);
    const snow::PinholeCamera& cam = loader->info().cameras.at(0);
    const snow::CameraProjection proj = snow::project_cloud(frame.cloud, cam, config.segmentation.projection);
    const std::vector<std::size_t> visible(proj.visible.begin(), proj.visible.end());
    const snow::LidarClusterResult clusters = snow::cluster_lidar(frame.cloud.select(visible), config.cluster);
    std::vector<std::vector<std::uint32_t>> proposals;
    for (const auto& members : clusters.clusters) {
      std::vector<std::uint32_t> c;
      for (std::size_t j : members) c.push_back(static_cast<std::uint32_t>(visible[j]));
      proposals.push_back(std::move(c));
    }
    const std::vector<snow::CameraProjection> projs{proj};
    out.prompts = snow::build_prompts(projs, proposals, config.segmentation.prompts)[0].prompts;
    out.image = frame.find_image(cam.name)->bgr;
    return out;
  }();
  return w;
}

// The nuScenes sample frame with the pipeline's round-0 proposals: HDBSCAN* (configs/nuscenes.json)
// on the points some camera sees, the largest max_objects_per_frame of them.
struct RigWorkload {
  snow::PipelineConfig config;
  snow::PointCloud cloud;  // the points some camera sees (U^0)
  std::vector<snow::PinholeCamera> cameras;
  std::vector<cv::Mat3b> images;
  std::vector<std::vector<std::uint32_t>> clusters;  // into `cloud`
  std::string error;
};

const RigWorkload& nuscenes_workload() {
  static const RigWorkload w = [] {
    RigWorkload out;
    const fs::path info = data_dir() / "nuscenes-sample" / "info.json";
    if (!fs::exists(info)) {
      out.error = "no nuScenes sample at " + info.string();
      return out;
    }
    out.config = snow::load_pipeline_config(fs::path(SNOW_SOURCE_DIR) / "configs" / "nuscenes.json");
    const auto loader = snow::open_dataloader("nuscenes_info", info);
    const snow::Frame frame = loader->load(0);
    std::vector<std::uint8_t> seen(frame.cloud.size(), 0);
    for (std::size_t c : snow::cameras_with_images(loader->info(), frame)) {
      out.cameras.push_back(loader->info().cameras[c]);
      out.images.push_back(frame.find_image(out.cameras.back().name)->bgr);
      const snow::CameraProjection proj =
          snow::project_cloud(frame.cloud, out.cameras.back(), out.config.segmentation.projection);
      for (std::size_t i : proj.visible) seen[i] = 1;
    }
    std::vector<std::size_t> visible;
    for (std::size_t i = 0; i < seen.size(); ++i) {
      if (seen[i] != 0) visible.push_back(i);
    }
    out.cloud = frame.cloud.select(visible);
    const snow::LidarClusterResult clusters = snow::cluster_lidar(out.cloud, out.config.cluster);
    std::vector<std::size_t> sizes;
    for (const auto& members : clusters.clusters) sizes.push_back(members.size());
    for (std::size_t k : snow::detail::keep_largest(sizes, out.config.max_objects_per_frame)) {
      out.clusters.emplace_back(clusters.clusters[k].begin(), clusters.clusters[k].end());
    }
    return out;
  }();
  return w;
}

// The segmenter of configs/nuscenes.json over the six images; `refine` (when given) replaces its
// refinement method, `refine_with_image = false` when `no_refine`.
void nuscenes_6_cameras(benchmark::State& state, std::optional<snow::ImageRefinement> refine, bool no_refine) {
  const RigWorkload& w = nuscenes_workload();
  if (!w.error.empty()) {
    state.SkipWithError(w.error.c_str());
    return;
  }
  const std::vector<snow::CameraProjection> proj =
      snow::project_cloud(w.cloud, w.cameras, w.config.segmentation.projection);
  const std::vector<snow::CameraPrompts> prompts = snow::build_prompts(proj, w.clusters, w.config.segmentation.prompts);
  snow::DefaultSegmenterConfig config = w.config.segmenter.default_backend;
  if (refine) config.refinement = *refine;
  if (no_refine) config.refine_with_image = false;
  const auto segmenter = snow::make_default_segmenter(config);
  std::size_t n = 0;
  for (const auto& p : prompts) n += p.prompts.size();
  for (auto _ : state) {
    for (std::size_t c = 0; c < w.cameras.size(); ++c) {
      std::vector<snow::MaskResult> masks = segmenter->segment(w.images[c], prompts[c].prompts);
      benchmark::DoNotOptimize(masks.data());
    }
  }
  state.counters["prompts"] = static_cast<double>(n);
}

void BM_DefaultSegmenterNuscenes6Cameras(benchmark::State& state) { nuscenes_6_cameras(state, std::nullopt, false); }
// The previous default refinement: the same GrabCut model through cv::grabCut.
void BM_DefaultSegmenterNuscenes6CamerasOpenCvGrabCut(benchmark::State& state) {
  nuscenes_6_cameras(state, snow::ImageRefinement::kGrabCutOpenCv, false);
}
// Without refinement: the difference to the two above is the cost of GrabCut (with its downscaling).
void BM_DefaultSegmenterNuscenes6CamerasNoRefine(benchmark::State& state) {
  nuscenes_6_cameras(state, std::nullopt, true);
}

void BM_SegmentFrameNuscenes(benchmark::State& state) {
  const RigWorkload& w = nuscenes_workload();
  if (!w.error.empty()) {
    state.SkipWithError(w.error.c_str());
    return;
  }
  const auto segmenter = snow::make_default_segmenter(w.config.segmenter.default_backend);
  std::size_t objects = 0;
  for (auto _ : state) {
    const snow::FrameSegmentation seg =
        snow::segment_frame(w.cloud, w.cameras, w.images, w.clusters, *segmenter, w.config.segmentation);
    objects = seg.association.objects.size();
    benchmark::DoNotOptimize(objects);
  }
  state.counters["clusters"] = static_cast<double>(w.clusters.size());
  state.counters["objects"] = static_cast<double>(objects);
}

// STEP tokens of the objects of one segment_frame result, as Pipeline::propose builds them.
void BM_EncodeStepNuscenes(benchmark::State& state) {
  const RigWorkload& w = nuscenes_workload();
  if (!w.error.empty()) {
    state.SkipWithError(w.error.c_str());
    return;
  }
  const auto segmenter = snow::make_default_segmenter(w.config.segmenter.default_backend);
  const snow::FrameSegmentation seg =
      snow::segment_frame(w.cloud, w.cameras, w.images, w.clusters, *segmenter, w.config.segmentation);
  std::vector<snow::ObjectObservation> observations;
  for (const snow::SegmentedObject& object : seg.association.objects) {
    snow::ObjectObservation obs;
    obs.point_indices = object.point_indices;
    for (const snow::MaskRef& ref : object.views) {
      const snow::ViewMask& vm = seg.masks[ref.camera_index][ref.mask_index];
      snow::ObjectView view;
      view.camera = w.cameras[ref.camera_index].name;
      view.mask = vm.mask;
      view.bounds_px = vm.bounds_px;
      view.bgr = w.images[ref.camera_index];
      view.score = vm.score;
      obs.views.push_back(std::move(view));
    }
    observations.push_back(std::move(obs));
  }
  for (auto _ : state) {
    for (const snow::ObjectObservation& obs : observations) {
      snow::StepToken t = snow::encode_step(0, 0.0, w.cloud, Eigen::Isometry3d::Identity(), obs, w.config.step);
      benchmark::DoNotOptimize(t.views.data());
    }
  }
  state.counters["objects"] = static_cast<double>(observations.size());
}

void run(benchmark::State& state, const Workload& w, const snow::DefaultSegmenterConfig& config) {
  if (!w.error.empty()) {
    state.SkipWithError(w.error.c_str());
    return;
  }
  const auto segmenter = snow::make_default_segmenter(config);
  for (auto _ : state) {
    std::vector<snow::MaskResult> masks = segmenter->segment(w.image, w.prompts);
    benchmark::DoNotOptimize(masks.data());
  }
  state.counters["prompts"] = static_cast<double>(w.prompts.size());
  state.counters["per_prompt"] = benchmark::Counter(static_cast<double>(w.prompts.size()),
                                                    benchmark::Counter::kIsIterationInvariantRate |
                                                        benchmark::Counter::kInvert);
}

// One GrabCut call on a region at the segmenter's cap (64 x 36 = 2304 pixels): a textured object
// whose support is shifted 3 px, labelled as `refine` labels it (definite core, probable band of
// ±6 px, definite background beyond). Own implementation against cv::grabCut on the same input.
struct GrabCutRegion {
  cv::Mat3b image;
  cv::Mat1b labels;
};

const GrabCutRegion& grabcut_region() {
  static const GrabCutRegion r = [] {
    GrabCutRegion out;
    const cv::Size size(64, 36);
    cv::Mat1b truth(size, std::uint8_t{0});
    cv::ellipse(truth, cv::Point(32, 18), cv::Size(20, 11), 0, 0, 360, cv::Scalar(255), cv::FILLED);
    cv::RNG rng(7);
    out.image = snow::test::paint_striped_scene(truth, [&rng] { return rng.gaussian(8.0); });
    out.labels = snow::test::shifted_support_labels(truth, 9);
    return out;
  }();
  return r;
}

void BM_GrabCutRegionOwn(benchmark::State& state) {
  const GrabCutRegion& r = grabcut_region();
  for (auto _ : state) {
    cv::Mat1b labels = r.labels.clone();
    benchmark::DoNotOptimize(snow::detail::grab_cut(r.image, labels).energy);
  }
  state.counters["probable_px"] =
      static_cast<double>(cv::countNonZero((r.labels == cv::GC_PR_FGD) | (r.labels == cv::GC_PR_BGD)));
}

void BM_GrabCutRegionOpenCv(benchmark::State& state) {
  const GrabCutRegion& r = grabcut_region();
  for (auto _ : state) {
    cv::Mat1b labels = r.labels.clone();
    cv::Mat bgd;
    cv::Mat fgd;
    cv::theRNG().state = 0x5EED5EEDULL;
    cv::grabCut(r.image, labels, cv::Rect(), bgd, fgd, 1, cv::GC_INIT_WITH_MASK);
    benchmark::DoNotOptimize(labels.data);
  }
}

snow::DefaultSegmenterConfig without_refinement() {
  snow::DefaultSegmenterConfig c;
  c.refine_with_image = false;
  return c;
}

void BM_DefaultSegmenterSynthFrame20(benchmark::State& state) { run(state, synth_workload(), {}); }
void BM_DefaultSegmenterSynthFrame20NoRefine(benchmark::State& state) {
  run(state, synth_workload(), without_refinement());
}
void BM_DefaultSegmenterKittiFrame0(benchmark::State& state) { run(state, kitti_workload(), {}); }
void BM_DefaultSegmenterKittiFrame0NoRefine(benchmark::State& state) {
  run(state, kitti_workload(), without_refinement());
}

BENCHMARK(BM_GrabCutRegionOwn)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GrabCutRegionOpenCv)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DefaultSegmenterSynthFrame20)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_DefaultSegmenterSynthFrame20NoRefine)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_DefaultSegmenterKittiFrame0)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_DefaultSegmenterKittiFrame0NoRefine)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_DefaultSegmenterNuscenes6Cameras)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_DefaultSegmenterNuscenes6CamerasOpenCvGrabCut)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_DefaultSegmenterNuscenes6CamerasNoRefine)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_SegmentFrameNuscenes)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_EncodeStepNuscenes)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
