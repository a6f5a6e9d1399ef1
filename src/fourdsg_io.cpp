// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/fourdsg_io.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "snow/step.hpp"

namespace snow {
namespace {

// The values of `source.poses` (docs/4dsg.schema.json has the same list).
constexpr std::array<std::string_view, 5> kPoseSources{"odometry", "slam", "ground_truth", "prior_map", "external"};

constexpr std::array<double, 10> kPow10{1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9};

// Rounds to `decimals` decimals, half away from zero. q / 10^d with both exact integers is the
// correctly rounded double of the decimal text `format_fixed` prints, so parsing that text gives
// back exactly this value.
double round_to(double v, int decimals) {
  const double scale = kPow10[static_cast<std::size_t>(decimals)];
  const double q = std::round(v * scale);
  return q == 0.0 ? 0.0 : q / scale;  // no "-0"
}
float round_to(float v, int decimals) {
  return static_cast<float>(round_to(static_cast<double>(v), decimals));
}

std::string format_fixed(double v, int decimals) {
  SNOW_CHECK(std::isfinite(v), "4DSG writer: non-finite number");
  const double scale = kPow10[static_cast<std::size_t>(decimals)];
  const double q = std::round(v * scale);
  SNOW_CHECK(std::fabs(q) < 9.0e15, "4DSG writer: number too large for the precision grid");
  auto iq = static_cast<std::int64_t>(q);
  if (iq == 0) return "0";
  std::string out;
  if (iq < 0) {
    out += '-';
    iq = -iq;
  }
  const auto p = static_cast<std::int64_t>(scale);
  out += std::to_string(iq / p);
  std::int64_t frac = iq % p;
  if (frac != 0) {
    std::string digits = std::to_string(frac);
    digits.insert(0, static_cast<std::size_t>(decimals) - digits.size(), '0');
    while (digits.back() == '0') digits.pop_back();
    out += '.';
    out += digits;
  }
  return out;
}

// ---- writer: a tiny ordered value tree with a deterministic layout -------------------------

struct Member;

struct Value {
  enum class Kind { kScalar, kArray, kObject };
  Kind kind = Kind::kScalar;
  std::string scalar;  // JSON text of a scalar
  std::vector<Value> items;
  // A named member type rather than std::pair: pair<string, Value> would need Value complete here.
  std::vector<Member> members;

  Value& add(std::string key, Value v);
};

struct Member {
  std::string first;  // key
  Value second;       // value
};

Value& Value::add(std::string key, Value v) {
  members.push_back(Member{std::move(key), std::move(v)});
  return *this;
}

// Names and paths may hold bytes that are not UTF-8 (a Latin-1 folder name): they are written as
// `\xHH` text so that the file stays valid JSON (docs/robustness.md).
std::string quote(std::string_view raw) {
  const std::string s = escape_invalid_utf8(raw);
  std::string out = "\"";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    switch (ch) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        if (c < 0x20) {
          constexpr char kHex[] = "0123456789abcdef";
          out += "\\u00";
          out += kHex[c >> 4];
          out += kHex[c & 15];
        } else {
          out += ch;
        }
    }
  }
  out += '"';
  return out;
}

Value scalar(std::string text) {
  Value v;
  v.scalar = std::move(text);
  return v;
}
Value num(double x, int decimals) { return scalar(format_fixed(x, decimals)); }
template <typename Int>
Value integer(Int i) {
  return scalar(std::to_string(i));
}
Value str(std::string_view s) { return scalar(quote(s)); }
Value boolean(bool b) { return scalar(b ? "true" : "false"); }
Value array() {
  Value v;
  v.kind = Value::Kind::kArray;
  return v;
}
Value object() {
  Value v;
  v.kind = Value::Kind::kObject;
  return v;
}
Value vec3(const Eigen::Vector3d& p, int decimals) {
  Value a = array();
  for (int k = 0; k < 3; ++k) a.items.push_back(num(p[k], decimals));
  return a;
}
template <typename Float>
Value floats(const std::vector<Float>& xs, int decimals) {
  Value a = array();
  for (const Float x : xs) a.items.push_back(num(static_cast<double>(x), decimals));
  return a;
}

bool is_flat(const Value& v) {
  if (v.kind == Value::Kind::kScalar) return true;
  if (v.kind == Value::Kind::kArray) {
    for (const auto& i : v.items) {
      if (i.kind != Value::Kind::kScalar) return false;
    }
    return true;
  }
  return false;
}

void emit_inline(const Value& v, std::string& out) {
  switch (v.kind) {
    case Value::Kind::kScalar: out += v.scalar; return;
    case Value::Kind::kArray:
      out += '[';
      for (std::size_t i = 0; i < v.items.size(); ++i) {
        if (i) out += ", ";
        emit_inline(v.items[i], out);
      }
      out += ']';
      return;
    case Value::Kind::kObject:
      out += '{';
      for (std::size_t i = 0; i < v.members.size(); ++i) {
        if (i) out += ", ";
        out += quote(v.members[i].first);
        out += ": ";
        emit_inline(v.members[i].second, out);
      }
      out += '}';
      return;
  }
}

// Layout: scalar arrays inline; objects whose members are all flat inline when they fit in
// 100 characters; everything else one member / item per line.
void emit(const Value& v, int indent, std::string& out) {
  const std::string pad(static_cast<std::size_t>(indent + 2), ' ');
  const std::string pad_close(static_cast<std::size_t>(indent), ' ');
  if (is_flat(v)) {
    emit_inline(v, out);
    return;
  }
  if (v.kind == Value::Kind::kObject) {
    bool flat_members = true;
    for (const auto& [k, m] : v.members) flat_members = flat_members && is_flat(m);
    if (flat_members) {
      std::string line;
      emit_inline(v, line);
      if (line.size() + static_cast<std::size_t>(indent) <= 100) {
        out += line;
        return;
      }
    }
    if (v.members.empty()) {
      out += "{}";
      return;
    }
    out += "{\n";
    for (std::size_t i = 0; i < v.members.size(); ++i) {
      out += pad;
      out += quote(v.members[i].first);
      out += ": ";
      emit(v.members[i].second, indent + 2, out);
      out += i + 1 < v.members.size() ? ",\n" : "\n";
    }
    out += pad_close;
    out += '}';
    return;
  }
  out += "[\n";
  for (std::size_t i = 0; i < v.items.size(); ++i) {
    out += pad;
    emit(v.items[i], indent + 2, out);
    out += i + 1 < v.items.size() ? ",\n" : "\n";
  }
  out += pad_close;
  out += ']';
}

std::string_view rule_name(PatchOverlapRule rule) {
  return rule == PatchOverlapRule::kIou ? "iou" : "containment";
}

constexpr int kPos = kFourDsgPositionDecimals;
constexpr int kTime = kFourDsgTimeDecimals;
constexpr int kRot = kFourDsgRotationDecimals;
constexpr int kRatio = kFourDsgRatioDecimals;

Value pose_value(const Eigen::Isometry3d& T) {
  Value rows = array();
  for (int r = 0; r < 3; ++r) {
    Value row = array();
    for (int c = 0; c < 3; ++c) row.items.push_back(num(T.linear()(r, c), kRot));
    row.items.push_back(num(T.translation()[r], kPos));
    rows.items.push_back(std::move(row));
  }
  return rows;
}

Value view_value(const StepView& v) {
  Value o = object();
  o.add("camera", str(v.camera));
  o.add("image_size_px", floats(std::vector<int>{v.image_width_px, v.image_height_px}, 0));
  o.add("grid", floats(std::vector<int>{v.grid_rows, v.grid_cols}, 0));
  o.add("mask_bbox_px", floats(std::vector<int>{v.mask_bbox_px.x, v.mask_bbox_px.y,
                                                v.mask_bbox_px.width, v.mask_bbox_px.height},
                               0));
  o.add("mask_area_px", integer(v.mask_area_px));
  o.add("mask_score", num(v.mask_score, kRatio));
  Value cells = array();
  Value overlap = array();
  for (const auto& p : v.patches) {
    SNOW_CHECK(p.cell == p.row * v.grid_cols + p.col, "4DSG writer: patch cell disagrees with row/col");
    cells.items.push_back(integer(p.cell));
    overlap.items.push_back(num(p.overlap, kRatio));
  }
  o.add("cells", std::move(cells));
  o.add("overlap", std::move(overlap));
  return o;
}

Value observation_value(const StepToken& t) {
  Value o = object();
  o.add("frame", integer(t.frame_index));
  o.add("stamp_s", num(t.stamp_s, kTime));
  o.add("t_start_s", num(t.t_start_s, kTime));
  o.add("t_end_s", num(t.t_end_s, kTime));
  o.add("num_points", integer(t.num_points));
  o.add("centroid_world_m", vec3(t.centroid_world_m, kPos));
  Value s = object();
  s.add("mean_m", vec3(t.shape.mean_m, kPos));
  s.add("std_m", vec3(t.shape.std_m, kPos));
  s.add("min_m", vec3(t.shape.min_m, kPos));
  s.add("max_m", vec3(t.shape.max_m, kPos));
  o.add("shape", std::move(s));
  o.add("colour_histogram", floats(t.colour_histogram, kRatio));
  o.add("embedding", floats(t.embedding, kRatio));
  Value views = array();
  for (const auto& v : t.views) views.items.push_back(view_value(v));
  o.add("views", std::move(views));
  return o;
}

// ---- reader ------------------------------------------------------------------------------

using Json = nlohmann::json;

class Reader {
 public:
  explicit Reader(std::string_view origin) : origin_(origin) {}

  [[noreturn]] void fail(const std::string& path, const std::string& problem) const {
    throw IoError(origin_ + ": " + path + ": " + problem);
  }

  // An object node whose keys are checked: every key must be read, unknown keys are rejected.
  class Obj {
   public:
    Obj(const Reader& r, const Json& j, std::string path) : r_(r), j_(j), path_(std::move(path)) {
      if (!j_.is_object()) r_.fail(path_, "expected an object");
    }
    ~Obj() = default;
    Obj(const Obj&) = delete;
    Obj& operator=(const Obj&) = delete;

    [[nodiscard]] std::string at_path(const std::string& key) const { return path_ + "." + key; }
    const Json& at(const std::string& key) {
      used_.push_back(key);
      const auto it = j_.find(key);
      if (it == j_.end()) r_.fail(path_, "missing field \"" + key + "\"");
      return *it;
    }
    double number(const std::string& key) { return r_.number(at(key), at_path(key)); }
    std::int64_t integer(const std::string& key, std::int64_t lo, std::int64_t hi) {
      return r_.integer(at(key), at_path(key), lo, hi);
    }
    std::string string(const std::string& key) { return r_.string(at(key), at_path(key)); }
    bool boolean(const std::string& key) {
      const Json& v = at(key);
      if (!v.is_boolean()) r_.fail(at_path(key), "expected true or false");
      return v.get<bool>();
    }
    const Json& array(const std::string& key) {
      const Json& v = at(key);
      if (!v.is_array()) r_.fail(at_path(key), "expected an array");
      return v;
    }
    // Rejects keys that were not read.
    void finish() const {
      for (auto it = j_.begin(); it != j_.end(); ++it) {
        if (std::find(used_.begin(), used_.end(), it.key()) == used_.end()) {
          r_.fail(path_, "unknown field \"" + it.key() + "\"");
        }
      }
    }

   private:
    const Reader& r_;
    const Json& j_;
    std::string path_;
    std::vector<std::string> used_;
  };

  double number(const Json& v, const std::string& path) const {
    if (!v.is_number()) fail(path, "expected a number");
    return v.get<double>();
  }
  std::int64_t integer(const Json& v, const std::string& path, std::int64_t lo, std::int64_t hi) const {
    if (!v.is_number_integer()) fail(path, "expected an integer");
    if (v.is_number_unsigned() && v.get<std::uint64_t>() >
                                      static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) {
      fail(path, "integer out of range");
    }
    const auto i = v.get<std::int64_t>();
    if (i < lo || i > hi) {
      fail(path, "value " + std::to_string(i) + " outside [" + std::to_string(lo) + ", " +
                     std::to_string(hi) + "]");
    }
    return i;
  }
  std::string string(const Json& v, const std::string& path) const {
    if (!v.is_string()) fail(path, "expected a string");
    return v.get<std::string>();
  }
  Eigen::Vector3d vec3(const Json& v, const std::string& path) const {
    if (!v.is_array() || v.size() != 3) fail(path, "expected an array of 3 numbers");
    Eigen::Vector3d p;
    for (std::size_t k = 0; k < 3; ++k) p[static_cast<Eigen::Index>(k)] = number(v[k], path + "[" + std::to_string(k) + "]");
    return p;
  }
  std::vector<float> floats(const Json& v, const std::string& path) const {
    if (!v.is_array()) fail(path, "expected an array");
    std::vector<float> out;
    out.reserve(v.size());
    for (std::size_t k = 0; k < v.size(); ++k) {
      out.push_back(static_cast<float>(number(v[k], path + "[" + std::to_string(k) + "]")));
    }
    return out;
  }
  std::vector<std::int64_t> ints(const Json& v, const std::string& path, std::size_t count,
                                 std::int64_t lo, std::int64_t hi) const {
    if (!v.is_array() || v.size() != count) {
      fail(path, "expected an array of " + std::to_string(count) + " integers");
    }
    std::vector<std::int64_t> out;
    for (std::size_t k = 0; k < count; ++k) {
      out.push_back(integer(v[k], path + "[" + std::to_string(k) + "]", lo, hi));
    }
    return out;
  }

 private:
  std::string origin_;
};

constexpr std::int64_t kMaxInt = std::numeric_limits<std::int32_t>::max();
constexpr std::int64_t kMaxCount = std::numeric_limits<std::int64_t>::max();

void check_schema(const Reader& r, const Json& doc) {
  if (!doc.is_object()) r.fail("$", "expected an object");
  const auto it = doc.find("schema");
  if (it == doc.end()) r.fail("$", "missing field \"schema\" (expected \"libsnow.4dsg/1\")");
  if (!it->is_string()) r.fail("$.schema", "expected a string");
  const auto s = it->get<std::string>();
  if (s == kFourDsgSchema) return;
  const std::string prefix = "libsnow.4dsg/";
  if (s.rfind(prefix, 0) == 0) {
    int version = 0;
    const char* b = s.data() + prefix.size();
    const char* e = s.data() + s.size();
    const auto [ptr, ec] = std::from_chars(b, e, version);
    if (ec == std::errc() && ptr == e && version > kFourDsgSchemaVersion) {
      r.fail("$.schema", "schema \"" + s + "\" is newer than this reader, which supports \"" +
                             std::string(kFourDsgSchema) + "\"");
    }
  }
  r.fail("$.schema", "unsupported schema \"" + s + "\" (expected \"" + std::string(kFourDsgSchema) + "\")");
}

StepView read_view(const Reader& r, const Json& j, const std::string& path) {
  Reader::Obj o(r, j, path);
  StepView v;
  v.camera = o.string("camera");
  const auto size = r.ints(o.at("image_size_px"), o.at_path("image_size_px"), 2, 1, kMaxInt);
  v.image_width_px = static_cast<int>(size[0]);
  v.image_height_px = static_cast<int>(size[1]);
  const auto grid = r.ints(o.at("grid"), o.at_path("grid"), 2, 1, 4096);
  v.grid_rows = static_cast<int>(grid[0]);
  v.grid_cols = static_cast<int>(grid[1]);
  const auto bb = r.ints(o.at("mask_bbox_px"), o.at_path("mask_bbox_px"), 4, 0, kMaxInt);
  v.mask_bbox_px = cv::Rect(static_cast<int>(bb[0]), static_cast<int>(bb[1]),
                            static_cast<int>(bb[2]), static_cast<int>(bb[3]));
  v.mask_area_px = o.integer("mask_area_px", 0, kMaxCount);
  v.mask_score = static_cast<float>(o.number("mask_score"));
  const Json& cells = o.array("cells");
  const std::vector<float> overlap = r.floats(o.array("overlap"), o.at_path("overlap"));
  if (overlap.size() != cells.size()) {
    r.fail(o.at_path("overlap"), "expected " + std::to_string(cells.size()) +
                                     " numbers (one per cell), got " + std::to_string(overlap.size()));
  }
  const std::int64_t n_cells = static_cast<std::int64_t>(v.grid_rows) * v.grid_cols;
  for (std::size_t k = 0; k < cells.size(); ++k) {
    const std::string cp = o.at_path("cells") + "[" + std::to_string(k) + "]";
    const auto cell = static_cast<int>(r.integer(cells[k], cp, 0, n_cells - 1));
    if (!v.patches.empty() && cell <= v.patches.back().cell) r.fail(cp, "cells must be strictly ascending");
    PatchToken p;
    p.cell = cell;
    p.row = cell / v.grid_cols;
    p.col = cell % v.grid_cols;
    p.overlap = overlap[k];
    p.crop_px = grid_cell_rect(v.image_width_px, v.image_height_px, v.grid_rows, v.grid_cols, p.row, p.col);
    v.patches.push_back(p);
  }
  o.finish();
  return v;
}

StepToken read_observation(const Reader& r, const Json& j, const std::string& path) {
  Reader::Obj o(r, j, path);
  StepToken t;
  t.frame_index = static_cast<std::size_t>(o.integer("frame", 0, kMaxCount));
  t.stamp_s = o.number("stamp_s");
  t.t_start_s = o.number("t_start_s");
  t.t_end_s = o.number("t_end_s");
  t.num_points = o.integer("num_points", 0, kMaxCount);
  t.centroid_world_m = r.vec3(o.at("centroid_world_m"), o.at_path("centroid_world_m"));
  {
    Reader::Obj s(r, o.at("shape"), o.at_path("shape"));
    t.shape.mean_m = r.vec3(s.at("mean_m"), s.at_path("mean_m"));
    t.shape.std_m = r.vec3(s.at("std_m"), s.at_path("std_m"));
    t.shape.min_m = r.vec3(s.at("min_m"), s.at_path("min_m"));
    t.shape.max_m = r.vec3(s.at("max_m"), s.at_path("max_m"));
    s.finish();
  }
  t.colour_histogram = r.floats(o.array("colour_histogram"), o.at_path("colour_histogram"));
  t.embedding = r.floats(o.array("embedding"), o.at_path("embedding"));
  const Json& views = o.array("views");
  for (std::size_t k = 0; k < views.size(); ++k) {
    t.views.push_back(read_view(r, views[k], o.at_path("views") + "[" + std::to_string(k) + "]"));
  }
  o.finish();
  return t;
}

FourDsg parse(const Reader& r, const Json& doc) {
  check_schema(r, doc);
  Reader::Obj root(r, doc, "$");
  (void)root.at("schema");
  FourDsg g;
  {
    Reader::Obj p(r, root.at("precision"), "$.precision");
    const std::array<std::pair<const char*, int>, 4> want{{{"position_decimals", kPos},
                                                           {"time_decimals", kTime},
                                                           {"rotation_decimals", kRot},
                                                           {"ratio_decimals", kRatio}}};
    for (const auto& [key, value] : want) (void)p.integer(key, value, value);
    p.finish();
  }
  {
    Reader::Obj c(r, root.at("conventions"), "$.conventions");
    for (const char* key : {"world_frame", "ego_frame", "grid", "time"}) (void)c.string(key);
    c.finish();
  }
  {
    Reader::Obj s(r, root.at("source"), "$.source");
    g.source.sequence = s.string("sequence");
    g.source.dataloader = s.string("dataloader");
    g.source.poses = s.string("poses");
    if (std::find(kPoseSources.begin(), kPoseSources.end(), g.source.poses) == kPoseSources.end()) {
      std::string allowed;
      for (const std::string_view v : kPoseSources) allowed += (allowed.empty() ? "" : ", ") + std::string(v);
      r.fail("$.source.poses", "expected one of " + allowed + ", got \"" + g.source.poses + "\"");
    }
    g.source.segmenter = s.string("segmenter");
    const Json& cams = s.array("cameras");
    for (std::size_t k = 0; k < cams.size(); ++k) {
      g.source.cameras.push_back(r.string(cams[k], "$.source.cameras[" + std::to_string(k) + "]"));
    }
    g.source.libsnow_version = s.string("libsnow_version");
    s.finish();
  }
  {
    Reader::Obj p(r, root.at("params"), "$.params");
    g.params.grid_rows = static_cast<int>(p.integer("grid_rows", 1, 4096));
    g.params.grid_cols = static_cast<int>(p.integer("grid_cols", 1, 4096));
    const std::string rule = p.string("patch_rule");
    if (rule == "containment") {
      g.params.patch_rule = PatchOverlapRule::kContainment;
    } else if (rule == "iou") {
      g.params.patch_rule = PatchOverlapRule::kIou;
    } else {
      r.fail("$.params.patch_rule", "expected \"containment\" or \"iou\", got \"" + rule + "\"");
    }
    g.params.patch_threshold = p.number("patch_threshold");
    g.params.edge_k = static_cast<int>(p.integer("edge_k", 0, kMaxInt));
    g.params.edge_radius_m = p.number("edge_radius_m");
    g.params.near_m = p.number("near_m");
    g.params.reid_horizon_s = p.number("reid_horizon_s");
    p.finish();
  }
  {
    Reader::Obj w(r, root.at("window"), "$.window");
    g.window_size = static_cast<std::size_t>(w.integer("size", 1, kMaxInt));
    g.frame_period_s = w.number("frame_period_s");
    w.finish();
  }
  const Json& frames = root.array("frames");
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const std::string fp = "$.frames[" + std::to_string(f) + "]";
    Reader::Obj o(r, frames[f], fp);
    FrameGraph fg;
    fg.frame_index = static_cast<std::size_t>(o.integer("frame", 0, kMaxCount));
    if (!g.frames.empty() && fg.frame_index <= g.frames.back().frame_index) {
      r.fail(o.at_path("frame"), "frames must be in ascending frame order");
    }
    fg.stamp_s = o.number("stamp_s");
    const Json& T = o.at("T_world_ego");
    const std::string tp = o.at_path("T_world_ego");
    if (!T.is_array() || T.size() != 3) r.fail(tp, "expected 3 rows of 4 numbers");
    for (std::size_t row = 0; row < 3; ++row) {
      const std::string rp = tp + "[" + std::to_string(row) + "]";
      if (!T[row].is_array() || T[row].size() != 4) r.fail(rp, "expected 4 numbers");
      const auto ri = static_cast<Eigen::Index>(row);
      for (std::size_t col = 0; col < 3; ++col) {
        fg.T_world_ego.linear()(ri, static_cast<Eigen::Index>(col)) =
            r.number(T[row][col], rp + "[" + std::to_string(col) + "]");
      }
      fg.T_world_ego.translation()[ri] = r.number(T[row][3], rp + "[3]");
    }
    const Json& nodes = o.array("nodes");
    for (std::size_t k = 0; k < nodes.size(); ++k) {
      const std::string np = o.at_path("nodes") + "[" + std::to_string(k) + "]";
      const auto id = static_cast<ObjectId>(r.integer(nodes[k], np, 1, 65535));
      if (!fg.nodes.empty() && id <= fg.nodes.back()) r.fail(np, "node ids must be strictly ascending");
      fg.nodes.push_back(id);
    }
    const Json& edges = o.array("edges");
    for (std::size_t k = 0; k < edges.size(); ++k) {
      const std::string ep = o.at_path("edges") + "[" + std::to_string(k) + "]";
      Reader::Obj e(r, edges[k], ep);
      GraphEdge edge;
      edge.source = static_cast<ObjectId>(e.integer("source", 1, 65535));
      edge.target = static_cast<ObjectId>(e.integer("target", 1, 65535));
      edge.distance_m = e.number("distance_m");
      const Json& rels = e.array("relations");
      for (std::size_t q = 0; q < rels.size(); ++q) {
        const std::string rp = e.at_path("relations") + "[" + std::to_string(q) + "]";
        const std::string name = r.string(rels[q], rp);
        const auto rel = relation_from_name(name);
        if (!rel) r.fail(rp, "unknown relation \"" + name + "\"");
        edge.relations.push_back(*rel);
      }
      e.finish();
      fg.edges.push_back(std::move(edge));
    }
    o.finish();
    g.frames.push_back(std::move(fg));
  }
  const Json& objects = root.array("objects");
  for (std::size_t k = 0; k < objects.size(); ++k) {
    const std::string op = "$.objects[" + std::to_string(k) + "]";
    Reader::Obj o(r, objects[k], op);
    ObjectTrack t;
    t.id = static_cast<ObjectId>(o.integer("id", 1, 65535));
    if (!g.objects.empty() && t.id <= g.objects.back().id) r.fail(o.at_path("id"), "object ids must be strictly ascending");
    t.active = o.boolean("active");
    t.label = o.string("label");
    t.label_source = o.string("label_source");
    const Json& presence = o.array("presence");
    for (std::size_t q = 0; q < presence.size(); ++q) {
      Reader::Obj p(r, presence[q], o.at_path("presence") + "[" + std::to_string(q) + "]");
      PresenceInterval iv;
      iv.first_frame = static_cast<std::size_t>(p.integer("first_frame", 0, kMaxCount));
      iv.last_frame = static_cast<std::size_t>(p.integer("last_frame", static_cast<std::int64_t>(iv.first_frame), kMaxCount));
      iv.t_start_s = p.number("t_start_s");
      iv.t_end_s = p.number("t_end_s");
      p.finish();
      t.presence.push_back(iv);
    }
    const Json& obs = o.array("observations");
    for (std::size_t q = 0; q < obs.size(); ++q) {
      t.observations.push_back(
          read_observation(r, obs[q], o.at_path("observations") + "[" + std::to_string(q) + "]"));
    }
    o.finish();
    g.objects.push_back(std::move(t));
  }
  root.finish();
  return g;
}

}  // namespace

FourDsg quantized(const FourDsg& graph) {
  FourDsg g = graph;
  g.params.patch_threshold = round_to(g.params.patch_threshold, kRatio);
  g.params.edge_radius_m = round_to(g.params.edge_radius_m, kPos);
  g.params.near_m = round_to(g.params.near_m, kPos);
  g.params.reid_horizon_s = round_to(g.params.reid_horizon_s, kTime);
  g.frame_period_s = round_to(g.frame_period_s, kTime);
  for (auto& f : g.frames) {
    f.stamp_s = round_to(f.stamp_s, kTime);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) T.linear()(r, c) = round_to(f.T_world_ego.linear()(r, c), kRot);
      T.translation()[r] = round_to(f.T_world_ego.translation()[r], kPos);
    }
    f.T_world_ego = T;
    for (auto& e : f.edges) e.distance_m = round_to(e.distance_m, kPos);
  }
  const auto q3 = [](Eigen::Vector3d& v) {
    for (int k = 0; k < 3; ++k) v[k] = round_to(v[k], kPos);
  };
  for (auto& o : g.objects) {
    for (auto& iv : o.presence) {
      iv.t_start_s = round_to(iv.t_start_s, kTime);
      iv.t_end_s = round_to(iv.t_end_s, kTime);
    }
    for (auto& t : o.observations) {
      t.stamp_s = round_to(t.stamp_s, kTime);
      t.t_start_s = round_to(t.t_start_s, kTime);
      t.t_end_s = round_to(t.t_end_s, kTime);
      q3(t.centroid_world_m);
      q3(t.shape.mean_m);
      q3(t.shape.std_m);
      q3(t.shape.min_m);
      q3(t.shape.max_m);
      t.point_indices.clear();
      for (auto& h : t.colour_histogram) h = round_to(h, kRatio);
      for (auto& e : t.embedding) e = round_to(e, kRatio);
      for (auto& v : t.views) {
        v.mask_score = round_to(v.mask_score, kRatio);
        for (auto& p : v.patches) p.overlap = round_to(p.overlap, kRatio);
      }
    }
  }
  return g;
}

std::string to_json(const FourDsg& graph) {
  Value root = object();
  root.add("schema", str(kFourDsgSchema));
  Value prec = object();
  prec.add("position_decimals", integer(kPos));
  prec.add("time_decimals", integer(kTime));
  prec.add("rotation_decimals", integer(kRot));
  prec.add("ratio_decimals", integer(kRatio));
  root.add("precision", std::move(prec));
  Value conv = object();
  conv.add("world_frame", str("frame of the pose source (source.poses); metres; all centroids, "
                              "shapes and distances"));
  conv.add("ego_frame", str("vehicle frame: x forward, y left, z up, metres; "
                            "p_world = T_world_ego * p_ego; relations are decided in it"));
  conv.add("grid", str("row 0 = top, col 0 = left, cell = row * grid_cols + col"));
  conv.add("time", str("seconds since the sequence start"));
  root.add("conventions", std::move(conv));
  Value src = object();
  src.add("sequence", str(graph.source.sequence));
  src.add("dataloader", str(graph.source.dataloader));
  src.add("poses", str(graph.source.poses));
  src.add("segmenter", str(graph.source.segmenter));
  Value cams = array();
  for (const auto& c : graph.source.cameras) cams.items.push_back(str(c));
  src.add("cameras", std::move(cams));
  src.add("libsnow_version", str(graph.source.libsnow_version));
  root.add("source", std::move(src));
  Value par = object();
  par.add("grid_rows", integer(graph.params.grid_rows));
  par.add("grid_cols", integer(graph.params.grid_cols));
  par.add("patch_rule", str(rule_name(graph.params.patch_rule)));
  par.add("patch_threshold", num(graph.params.patch_threshold, kRatio));
  par.add("edge_k", integer(graph.params.edge_k));
  par.add("edge_radius_m", num(graph.params.edge_radius_m, kPos));
  par.add("near_m", num(graph.params.near_m, kPos));
  par.add("reid_horizon_s", num(graph.params.reid_horizon_s, kTime));
  root.add("params", std::move(par));
  Value win = object();
  win.add("size", integer(graph.window_size));
  win.add("frame_period_s", num(graph.frame_period_s, kTime));
  root.add("window", std::move(win));

  Value frames = array();
  for (const auto& f : graph.frames) {
    Value o = object();
    o.add("frame", integer(f.frame_index));
    o.add("stamp_s", num(f.stamp_s, kTime));
    o.add("T_world_ego", pose_value(f.T_world_ego));
    Value nodes = array();
    for (const ObjectId id : f.nodes) nodes.items.push_back(integer(id));
    o.add("nodes", std::move(nodes));
    Value edges = array();
    for (const auto& e : f.edges) {
      Value ev = object();
      ev.add("source", integer(e.source));
      ev.add("target", integer(e.target));
      ev.add("distance_m", num(e.distance_m, kPos));
      Value rels = array();
      for (const Relation rel : e.relations) rels.items.push_back(str(relation_name(rel)));
      ev.add("relations", std::move(rels));
      edges.items.push_back(std::move(ev));
    }
    o.add("edges", std::move(edges));
    frames.items.push_back(std::move(o));
  }
  root.add("frames", std::move(frames));

  Value objects = array();
  for (const auto& t : graph.objects) {
    Value o = object();
    o.add("id", integer(t.id));
    o.add("active", boolean(t.active));
    o.add("label", str(t.label));
    o.add("label_source", str(t.label_source));
    Value pres = array();
    for (const auto& iv : t.presence) {
      Value p = object();
      p.add("first_frame", integer(iv.first_frame));
      p.add("last_frame", integer(iv.last_frame));
      p.add("t_start_s", num(iv.t_start_s, kTime));
      p.add("t_end_s", num(iv.t_end_s, kTime));
      pres.items.push_back(std::move(p));
    }
    o.add("presence", std::move(pres));
    Value obs = array();
    for (const auto& tok : t.observations) obs.items.push_back(observation_value(tok));
    o.add("observations", std::move(obs));
    objects.items.push_back(std::move(o));
  }
  root.add("objects", std::move(objects));

  std::string out;
  emit(root, 0, out);
  out += '\n';
  return out;
}

FourDsg fourdsg_from_json(std::string_view text, std::string_view origin) {
  const Reader r(origin);
  Json doc;
  try {
    doc = Json::parse(text.begin(), text.end());
  } catch (const Json::exception& e) {  // parse_error, or out_of_range for a number like 1e999
    throw IoError(std::string(origin) + ": invalid JSON: " + e.what());
  }
  return parse(r, doc);
}

void write_fourdsg(const std::filesystem::path& path, const FourDsg& graph) {
  write_file_atomic(path, to_json(graph));
}

FourDsg read_fourdsg(const std::filesystem::path& path) {
  return fourdsg_from_json(read_file(path, static_cast<std::size_t>(kMaxJsonFileBytes)), path.string());
}

}  // namespace snow
