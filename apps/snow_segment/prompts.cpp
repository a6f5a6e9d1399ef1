// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "prompts.hpp"

#include <cmath>

#include <nlohmann/json.hpp>

#include "common/json_text.hpp"
#include "snow/error.hpp"

namespace snow::app {
namespace {

[[noreturn]] void fail(const std::filesystem::path& source, const std::string& field, const std::string& what) {
  throw IoError(source.string() + ": " + field + ": " + what);
}

float coordinate(const nlohmann::json& v, const std::filesystem::path& source, const std::string& field) {
  if (!v.is_number()) fail(source, field, "expected a number, got " + v.dump());
  const double x = v.get<double>();
  if (!std::isfinite(x) || std::abs(x) > 1e7) fail(source, field, "coordinate out of range: " + v.dump());
  return static_cast<float>(x);
}

}  // namespace

std::vector<ObjectPrompt> parse_prompts_json(const std::string& text, const std::filesystem::path& source) {
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw IoError(source.string() + ": not valid JSON: " + e.what());
  }
  if (!doc.is_array()) fail(source, "(top level)", "expected an array of prompts");
  std::vector<ObjectPrompt> prompts;
  prompts.reserve(doc.size());
  for (std::size_t i = 0; i < doc.size(); ++i) {
    std::string at = "[";  // built step by step: GCC 12 warns falsely (-Wrestrict) on "[" + s + "]"
    at += std::to_string(i);
    at += ']';
    const nlohmann::json& p = doc[i];
    if (!p.is_object()) fail(source, at, "expected an object with \"points\" and \"labels\"");
    for (const auto& [key, value] : p.items()) {
      (void)value;
      if (key != "points" && key != "labels" && key != "box") {
        fail(source, at + "." + key, "unknown key (known: points, labels, box)");
      }
    }
    ObjectPrompt prompt;
    if (!p.contains("points") || !p["points"].is_array()) fail(source, at + ".points", "missing or not an array");
    if (!p.contains("labels") || !p["labels"].is_array()) fail(source, at + ".labels", "missing or not an array");
    const nlohmann::json& pts = p["points"];
    const nlohmann::json& labels = p["labels"];
    for (std::size_t k = 0; k < pts.size(); ++k) {
      const std::string f = at + ".points[" + std::to_string(k) + "]";
      if (!pts[k].is_array() || pts[k].size() != 2) fail(source, f, "expected [x, y]");
      prompt.points_px.emplace_back(coordinate(pts[k][0], source, f), coordinate(pts[k][1], source, f));
    }
    if (labels.size() != pts.size()) {
      fail(source, at + ".labels", "expected " + std::to_string(pts.size()) + " labels (one per point), got " +
                                       std::to_string(labels.size()));
    }
    for (std::size_t k = 0; k < labels.size(); ++k) {
      const nlohmann::json& l = labels[k];
      if (!l.is_number_integer() || (l.get<int>() != 0 && l.get<int>() != 1)) {
        fail(source, at + ".labels[" + std::to_string(k) + "]", "expected 1 (foreground) or 0 (background), got " + l.dump());
      }
      prompt.labels.push_back(l.get<int>());
    }
    if (p.contains("box")) {
      const nlohmann::json& b = p["box"];
      if (!b.is_array() || b.size() != 4) fail(source, at + ".box", "expected [x1, y1, x2, y2]");
      const Eigen::Vector2f lo(coordinate(b[0], source, at + ".box"), coordinate(b[1], source, at + ".box"));
      const Eigen::Vector2f hi(coordinate(b[2], source, at + ".box"), coordinate(b[3], source, at + ".box"));
      if (!(lo.array() <= hi.array()).all()) fail(source, at + ".box", "expected x1 <= x2 and y1 <= y2");
      prompt.box_px = Eigen::AlignedBox2f(lo, hi);
    }
    if (prompt.points_px.empty() && !prompt.box_px) fail(source, at, "a prompt needs at least one point or a box");
    prompts.push_back(std::move(prompt));
  }
  return prompts;
}

std::string masks_json(const std::string& segmenter, int width_px, int height_px,
                       const std::vector<MaskSummary>& masks) {
  nlohmann::ordered_json doc;
  doc["schema"] = "libsnow.masks/1";
  doc["segmenter"] = segmenter;
  doc["width_px"] = width_px;
  doc["height_px"] = height_px;
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  for (std::size_t i = 0; i < masks.size(); ++i) {
    nlohmann::ordered_json m;
    m["index"] = i;
    m["file"] = masks[i].file;
    // Rounded so the text is stable (no 0.8999999761581421).
    m["score"] = std::round(static_cast<double>(masks[i].score) * 1e4) / 1e4;
    m["area_px"] = masks[i].area_px;
    list.push_back(std::move(m));
  }
  doc["masks"] = std::move(list);
  return dump_json(doc, 2) + "\n";
}

}  // namespace snow::app
