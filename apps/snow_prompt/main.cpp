// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_prompt: renders a 4DSG (libsnow.4dsg/1) and a question into a token-budgeted VLM prompt,
// or into an OpenAI-compatible chat-completions request body.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/cli.hpp"
#include "common/staged_outputs.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/prompt.hpp"
#include "snow/vlm.hpp"

int main(int argc, char** argv) {
  return snow::app::run_main("snow_prompt", [&]() -> int {
    CLI::App app{"Render a 4DSG and a question into a token-budgeted VLM prompt (text, or an "
                 "OpenAI-compatible chat-completions request with --request openai)."};
    snow::PromptConfig cfg;
    std::string graph_path;
    std::string question;
    std::string request;
    std::string output = "-";
    std::string image_pattern;
    std::vector<std::string> camera_images;
    std::string save_images;
    std::string image_format = "jpeg";
    std::string response_format = "json_schema";
    bool quiet = false;
    const std::map<std::string, snow::PromptFormat> formats = {
        {"table", snow::PromptFormat::kTable}, {"json", snow::PromptFormat::kJson}};
    const std::map<std::string, snow::PromptImageMode> modes = {
        {"none", snow::PromptImageMode::kNone},
        {"keyframe", snow::PromptImageMode::kKeyframe},
        {"mosaic", snow::PromptImageMode::kMosaic}};
    const std::map<std::string, snow::ResponseFormat> response_formats = {
        {"json_schema", snow::ResponseFormat::kJsonSchema},
        {"json_object", snow::ResponseFormat::kJsonObject},
        {"none", snow::ResponseFormat::kNone}};

    app.add_option("--graph", graph_path, "4DSG file (libsnow.4dsg/1), e.g. OUT/4dsg.json")->required();
    app.add_option("--question", question, "the question to ask")->required();
    app.add_option("--budget-tokens", cfg.budget_tokens, "text budget; estimate tokens ~ bytes")
        ->capture_default_str();
    app.add_option("--format", cfg.format, "4DSG block: table or json")
        ->transform(CLI::CheckedTransformer(formats, CLI::ignore_case))
        ->default_str("table");
    app.add_option("--images", cfg.images, "images: none, keyframe (set-of-marks) or mosaic")
        ->transform(CLI::CheckedTransformer(modes, CLI::ignore_case))
        ->default_str("keyframe");
    app.add_option("--request", request, "emit a request body instead of the prompt text: openai")
        ->check(CLI::IsMember({"openai"}));
    app.add_option("--output", output, "output file, '-' = stdout")->capture_default_str();
    app.add_option("--image-pattern", image_pattern,
                   "camera image path pattern with {camera}, {frame}, {frame:06}, e.g. "
                   "DATA/image_02/0000/{frame:06}.png");
    app.add_option("--camera-image", camera_images,
                   "CAMERA=PATH: the image of CAMERA at the newest frame (repeatable)");
    app.add_option("--max-images", cfg.max_images, "at most this many images")->capture_default_str();
    app.add_option("--relations-k", cfg.relations_k, "relations listed per object")->capture_default_str();
    app.add_option("--image-format", image_format, "jpeg or png")
        ->check(CLI::IsMember({"jpeg", "png"}))
        ->capture_default_str();
    app.add_option("--model", cfg.model, "request model name")->capture_default_str();
    app.add_option("--max-tokens", cfg.max_tokens, "request max_tokens")->capture_default_str();
    app.add_option("--response-format", cfg.response_format,
                   "request response_format: json_schema, json_object or none")
        ->transform(CLI::CheckedTransformer(response_formats, CLI::ignore_case))
        ->default_str("json_schema");
    app.add_option("--save-images", save_images, "also write the images to this folder (image_N.jpg|png)");
    app.add_flag("--quiet", quiet, "do not print the token report on stderr");
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }
    cfg.image_mime = image_format == "png" ? "image/png" : "image/jpeg";
    snow::validate(cfg);

    const snow::FourDsg graph = snow::read_fourdsg(graph_path);
    std::vector<snow::ImageFile> files;
    for (const auto& spec : camera_images) {
      const auto eq = spec.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size()) {
        throw std::invalid_argument("--camera-image expects CAMERA=PATH, got '" + spec + "'");
      }
      const std::string camera = spec.substr(0, eq);
      const std::filesystem::path file = spec.substr(eq + 1);
      // A file named on the command line must exist (a --image-pattern may miss frames).
      std::error_code ec;
      if (!std::filesystem::exists(file, ec)) {
        throw snow::IoError(file.string() + ": no such image file (--camera-image " + camera + ")");
      }
      if (!std::filesystem::is_regular_file(file, ec)) {
        throw snow::IoError(file.string() + ": is not a regular file (--camera-image " + camera + ")");
      }
      const auto& known = graph.source.cameras;
      if (!known.empty() && std::find(known.begin(), known.end(), camera) == known.end()) {
        std::string names;
        for (const auto& n : known) names += (names.empty() ? "" : ", ") + n;
        throw snow::ConfigError("--camera-image " + spec + ": the graph has no camera '" + camera +
                                "' (cameras: " + names + ")");
      }
      if (graph.frames.empty()) break;
      files.push_back({graph.frames.back().frame_index, camera, file.string()});
    }
    snow::CameraImageLookup lookup;
    if (!image_pattern.empty() || !files.empty()) {
      lookup = snow::file_image_lookup(image_pattern, files);
    }

    const snow::Prompt prompt = snow::build_prompt(graph, question, cfg, lookup);
    const std::string text = request.empty()
                                 ? snow::prompt_text(prompt)
                                 : snow::to_openai_request_json(snow::to_chat_request(prompt, cfg));
    // The saved images and the prompt file appear together or not at all.
    snow::app::StagedOutputs staged;
    if (!save_images.empty()) {
      const std::string ext = image_format == "png" ? ".png" : ".jpg";
      for (std::size_t i = 0; i < prompt.images.size(); ++i) {
        snow::write_file_atomic(
            staged.stage(std::filesystem::path(save_images) / ("image_" + std::to_string(i + 1) + ext)),
            std::span<const unsigned char>(prompt.images[i].image.bytes));
      }
    }
    if (output != "-") snow::write_file_atomic(staged.stage(output), text);
    staged.commit();
    if (output == "-") {
      std::cout << text;
      std::cout.flush();
      if (!std::cout) throw snow::IoError("stdout: write failed");
    }
    if (!quiet) {
      std::cerr << "snow_prompt: " << prompt.report.brief() << '\n';
      for (const auto& n : prompt.report.notes) std::cerr << "snow_prompt: note: " << n << '\n';
    }
    return snow::app::kExitOk;
  });
}
