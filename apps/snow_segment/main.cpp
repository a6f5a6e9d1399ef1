// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_segment: runs one segmenter backend on one image with point prompts (tests backends in
// isolation). Usage in docs/cli.md.
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/cli.hpp"
#include "common/staged_outputs.hpp"
#include "common/segmenter_options.hpp"
#include "prompts.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/log.hpp"

namespace fs = std::filesystem;

namespace {

// The index N of a file named mask_N.png with 3 to 9 digits (the names this tool writes), else none.
// Hand-written rather than std::regex: GCC 12 warns (-Wmaybe-uninitialized) inside libstdc++'s
// regex compiler in sanitizer builds.
std::optional<std::size_t> mask_file_index(const std::string& name) {
  const std::string prefix = "mask_";
  const std::string suffix = ".png";
  if (name.size() < prefix.size() + 3 + suffix.size() || name.compare(0, prefix.size(), prefix) != 0 ||
      name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0) {
    return std::nullopt;
  }
  const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  if (digits.size() > 9) return std::nullopt;
  std::size_t index = 0;
  for (const char c : digits) {
    if (c < '0' || c > '9') return std::nullopt;
    index = index * 10 + static_cast<std::size_t>(c - '0');
  }
  return index;
}

}  // namespace

int main(int argc, char** argv) {
  return snow::app::run_main("snow_segment", [&] {
    CLI::App app{"Segment objects in one image from point prompts; writes mask_NNN.png + masks.json"};
    std::string image_path;
    std::string prompts_path;
    std::string output_dir;
    bool verbose = false;
    snow::SegmenterConfig config;
    app.add_option("--image", image_path, "input image (PNG/JPEG)")->required();
    app.add_option("--prompts", prompts_path,
                   "PROMPTS.json: [{\"points\": [[x, y], ...], \"labels\": [1, ...]}, ...] in pixels")
        ->required();
    app.add_option("--output", output_dir, "output folder (created if missing)")->required();
    app.add_flag("--verbose", verbose, "log progress to stderr");
    snow::app::add_segmenter_options(app, config);
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }
    snow::app::install_stderr_log_sink("snow_segment", verbose);

    const std::vector<snow::ObjectPrompt> prompts =
        snow::app::parse_prompts_json(snow::read_file(prompts_path, std::size_t{1} << 28), prompts_path);
    if (!fs::is_regular_file(image_path)) throw snow::IoError(image_path + ": no such image file");
    cv::Mat image;
    try {
      image = cv::imread(image_path, cv::IMREAD_COLOR);
    } catch (const cv::Exception& e) {
      throw snow::IoError(image_path + ": cannot decode image: " + e.what());
    }
    if (image.empty()) throw snow::IoError(image_path + ": cannot decode image (not a PNG/JPEG, or corrupt)");
    const cv::Mat3b bgr(image);

    const std::unique_ptr<snow::Segmenter> segmenter = snow::make_segmenter(config);
    const std::vector<snow::MaskResult> results = segmenter->segment(bgr, prompts);
    if (results.size() != prompts.size()) {
      throw snow::Error("segmenter \"" + config.backend + "\" returned " + std::to_string(results.size()) +
                        " masks for " + std::to_string(prompts.size()) + " prompts");
    }

    // Encode everything first so that a failure leaves no partial output; masks.json goes last.
    std::vector<std::vector<unsigned char>> pngs(results.size());
    std::vector<snow::app::MaskSummary> summary(results.size());
    for (std::size_t i = 0; i < results.size(); ++i) {
      const cv::Mat1b& m = results[i].mask;
      if (m.rows != bgr.rows || m.cols != bgr.cols) {
        throw snow::Error("segmenter returned a mask of the wrong size for prompt " + std::to_string(i));
      }
      cv::Mat1b binary;
      binary = m != 0;
      if (!cv::imencode(".png", binary, pngs[i])) throw snow::Error("cannot encode mask " + std::to_string(i));
      char name[32];
      std::snprintf(name, sizeof name, "mask_%03zu.png", i);
      summary[i] = {name, results[i].score, cv::countNonZero(binary)};
    }
    // Staged, then moved into place together (masks.json last): a failure leaves no masks.
    const fs::path out(output_dir);
    snow::app::StagedOutputs staged;
    for (std::size_t i = 0; i < pngs.size(); ++i) {
      snow::write_file_atomic(staged.stage(out / summary[i].file), pngs[i]);
    }
    snow::write_file_atomic(staged.stage(out / "masks.json"),
                            snow::app::masks_json(std::string(segmenter->name()), bgr.cols, bgr.rows, summary));
    // Masks of an earlier run with more prompts would be mistaken for ours: remove them.
    for (const auto& entry : fs::directory_iterator(out)) {
      const std::optional<std::size_t> index = mask_file_index(entry.path().filename().string());
      if (index && *index >= pngs.size()) fs::remove(entry.path());
    }
    staged.commit();
    snow::log(snow::LogLevel::kInfo, "wrote " + std::to_string(pngs.size()) + " masks to " + output_dir);
    return snow::app::kExitOk;
  });
}
