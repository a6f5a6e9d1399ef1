// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Reading human box annotations from an mmdetection3d-style nuScenes info JSON (the layout of
// ../shared/data/nuscenes-sample/info.json, docs/datasets.md).
#include <cmath>
#include <map>

#include "detail/io_json.hpp"
#include "snow/box_eval.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow {

using nlohmann::json;

namespace {

int integer(const detail::JsonCtx& ctx, const json& v, const std::string& field, double lo, double hi) {
  const double d = ctx.number(v, field);
  if (d != std::floor(d) || d < lo || d > hi) {
    ctx.fail(field, "expected an integer in " + std::to_string(static_cast<long long>(lo)) + ".." +
                        std::to_string(static_cast<long long>(hi)));
  }
  return static_cast<int>(d);
}

AnnotatedBox parse_box(const detail::JsonCtx& ctx, const json& inst, const std::string& f,
                       const std::map<int, std::string>& names) {
  AnnotatedBox a;
  const json& b = ctx.at(inst, f, "bbox_3d");
  const std::string bf = f + ".bbox_3d";
  if (!b.is_array() || b.size() < 7) {
    ctx.fail(bf, "expected [x, y, z, l, w, h, yaw] (7 numbers), got " +
                     (b.is_array() ? std::to_string(b.size()) + " entries" : std::string(b.type_name())));
  }
  double v[7];
  for (std::size_t k = 0; k < 7; ++k) v[k] = ctx.number(b[k], bf + "[" + std::to_string(k) + "]");
  for (std::size_t k = 3; k < 6; ++k) {
    if (!(v[k] > 0)) ctx.fail(bf + "[" + std::to_string(k) + "]", "box sizes must be > 0, got " + std::to_string(v[k]));
  }
  a.box.center_m = Eigen::Vector3d(v[0], v[1], v[2]);
  a.box.size_m = Eigen::Vector3d(v[3], v[4], v[5]);
  a.box.yaw_rad = v[6];
  const char* label_key = inst.contains("bbox_label_3d") ? "bbox_label_3d" : "bbox_label";
  a.class_id = integer(ctx, ctx.at(inst, f, label_key), f + "." + label_key, -1, 65535);
  const auto n = names.find(a.class_id);
  a.class_name = a.class_id < 0 ? "other" : n != names.end() ? n->second : "class " + std::to_string(a.class_id);
  if (inst.contains("num_lidar_pts")) {
    a.annotated_points = static_cast<std::size_t>(
        integer(ctx, inst["num_lidar_pts"], f + ".num_lidar_pts", 0, static_cast<double>(kMaxPointsPerCloud)));
  }
  bool valid = true;
  if (inst.contains("bbox_3d_isvalid")) {
    const json& iv = inst["bbox_3d_isvalid"];
    if (!iv.is_boolean()) ctx.fail(f + ".bbox_3d_isvalid", "expected true or false, got " + std::string(iv.type_name()));
    valid = iv.get<bool>();
  }
  a.care = valid && a.class_id >= 0;
  return a;
}

}  // namespace

std::vector<std::vector<AnnotatedBox>> read_info_boxes(const std::filesystem::path& info_json) {
  const json root = detail::read_json(info_json, kMaxJsonFileBytes);
  const detail::JsonCtx ctx{info_json};
  std::map<int, std::string> names;
  if (root.is_object() && root.contains("metainfo") && root["metainfo"].contains("categories")) {
    const json& cats = root["metainfo"]["categories"];
    if (!cats.is_object()) ctx.fail("metainfo.categories", "expected an object {name: id}");
    for (const auto& [name, id] : cats.items()) {
      names[integer(ctx, id, "metainfo.categories." + name, 0, 65535)] = name;
    }
  }
  const json& list = ctx.at(root, "(root)", "data_list");
  if (!list.is_array() || list.empty()) ctx.fail("data_list", "expected a non-empty array");
  std::vector<std::vector<AnnotatedBox>> out;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string f = "data_list[" + std::to_string(i) + "]";
    const json& insts = ctx.at(list[i], f, "instances");
    if (!insts.is_array()) ctx.fail(f + ".instances", "expected an array, got " + std::string(insts.type_name()));
    if (insts.size() > 0xFFFFU) ctx.fail(f + ".instances", "more than 65535 boxes");
    std::vector<AnnotatedBox> boxes;
    for (std::size_t k = 0; k < insts.size(); ++k) {
      boxes.push_back(parse_box(ctx, insts[k], f + ".instances[" + std::to_string(k) + "]", names));
    }
    out.push_back(std::move(boxes));
  }
  return out;
}

}  // namespace snow
