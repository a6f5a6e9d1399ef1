// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Prompt builder: ego-relative facts, quantized rendering and the budget policy of
// reference 4dsg-and-prompting.md §4 (recommendations 2-4, 9, 10). Images: prompt_images.cpp.
#include "snow/prompt.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <utility>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "detail/answer_text.hpp"
#include "detail/json_text.hpp"
#include "detail/prompt_detail.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr int kTokensPerImage = 256;  // Gemma 3: every image is resized to 896x896 = 256 tokens

// ------------------------------------------------------------------------------ formatting

int decimals_of(double step) {
  int d = 0;
  double s = step;
  while (d < 6 && std::abs(s - std::round(s)) > 1e-9) {
    s *= 10.0;
    ++d;
  }
  return d;
}

// Rounds to the step and prints the shortest text: no trailing zeros, no "-0" (reference §4.2:
// never print raw floats).
std::string num(double x, double step) {
  const double q = std::round(x / step) * step;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals_of(step), q);
  std::string s = buf;
  if (s.find('.') != std::string::npos) {
    while (!s.empty() && s.back() == '0') s.pop_back();
    if (!s.empty() && s.back() == '.') s.pop_back();
  }
  if (s == "-0") s = "0";
  return s;
}

std::string signed_num(double x, double step) {
  std::string s = num(x, step);
  if (s != "0" && s.front() != '-') s.insert(0, 1, '+');
  return s;
}

std::string json_string(const std::string& s) { return detail::dump_json(nlohmann::json(s)); }

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// ------------------------------------------------------------------------------ geometry

double yaw_of(const Eigen::Matrix3d& R) { return std::atan2(R(1, 0), R(0, 0)); }

std::string sector_of(double bearing_deg) {
  const double a = std::abs(bearing_deg);
  const bool left = bearing_deg > 0;
  // Narrow straight sectors (±15°), as in the reference's "front-right 18°" example.
  if (a <= 15.0) return "front";
  if (a < 75.0) return left ? "front-left" : "front-right";
  if (a <= 105.0) return left ? "left" : "right";
  if (a < 165.0) return left ? "behind-left" : "behind-right";
  return "behind";
}

// Patch tokens of the newest observation as a grid bbox plus count (reference §3: 14 tokens for
// a 12-cell mask, the cheapest text form).
std::string tau_of(const StepToken& obs, bool with_camera) {
  const StepView* best = nullptr;
  for (const auto& v : obs.views) {
    if (v.patches.empty()) continue;
    if (best == nullptr || v.patches.size() > best->patches.size()) best = &v;
  }
  if (best == nullptr) return "";
  int r0 = best->patches.front().row;
  int r1 = r0;
  int c0 = best->patches.front().col;
  int c1 = c0;
  for (const auto& p : best->patches) {
    r0 = std::min(r0, p.row);
    r1 = std::max(r1, p.row);
    c0 = std::min(c0, p.col);
    c1 = std::max(c1, p.col);
  }
  std::string s = with_camera ? best->camera + ":" : "";
  s += "rows" + std::to_string(r0) + (r1 != r0 ? "-" + std::to_string(r1) : "");
  s += ",cols" + std::to_string(c0) + (c1 != c0 ? "-" + std::to_string(c1) : "");
  s += ",n=" + std::to_string(best->patches.size());
  return s;
}

std::string relation_list(const std::vector<Relation>& rels) {
  std::string s;
  for (const auto r : rels) {
    if (!s.empty()) s += '+';
    s += relation_name(r);
  }
  return s;
}

// ------------------------------------------------------------------------------ rendering

struct RenderLevel {
  bool tau = true;         // step 1 drops it
  bool per_frame = true;   // step 2 replaces the per-frame track with first -> latest
  double pos_step_m = 0.1; // step 3 coarsens it
};

struct SceneContext {
  const FourDsg* graph = nullptr;
  const PromptConfig* config = nullptr;
  const EgoFacts* ego = nullptr;
  std::size_t objects_total = 0;
  double t_first_s = 0;
  /// Objects, but no camera view of any (LiDAR-only objects, e.g. a sequence without images).
  bool no_views = false;
};

/// The line that says so (table) and its JSON field.
constexpr const char* kNoViewsLine =
    "views: none, every object is a LiDAR cluster that no camera saw (no tau, no images)\n";

std::vector<const RelationFact*> shown_relations(const ObjectFacts& f,
                                                 const std::set<ObjectId>& shown, int k) {
  std::vector<const RelationFact*> out;
  for (const auto& r : f.relations) {
    if (static_cast<int>(out.size()) >= k) break;
    if (shown.count(r.target) != 0) out.push_back(&r);
  }
  return out;
}

std::string motion_text(const ObjectFacts& f, const PromptConfig& cfg) {
  if (!f.speed_mps) return "seen once";
  std::string s;
  if (f.moving) {
    s = "moving " + num(*f.speed_mps, cfg.speed_step_mps) + " m/s hdg " +
        num(f.heading_deg.value_or(0), 1.0) + "°";
  } else {
    s = "stationary";
  }
  if (f.range_rate_mps) {
    const double rr = *f.range_rate_mps;
    if (rr <= -cfg.steady_range_rate_mps) {
      s += ", approaching " + num(-rr, cfg.speed_step_mps) + " m/s";
    } else if (rr >= cfg.steady_range_rate_mps) {
      s += ", receding " + num(rr, cfg.speed_step_mps) + " m/s";
    } else {
      s += ", range steady";
    }
  }
  return s;
}

std::string header_line(const SceneContext& ctx, std::size_t shown) {
  const FourDsg& g = *ctx.graph;
  std::ostringstream os;
  os << "4DSG v" << kFourDsgSchemaVersion << " | t=" << num(ctx.t_first_s, ctx.config->time_step_s)
     << "..0 s, dt=" << num(g.frame_period_s, ctx.config->time_step_s / 10.0) << " s, "
     << g.frames.size() << (g.frames.size() == 1 ? " frame" : " frames")
     << " | ego frame at t=0: x fwd, y left, z up, m | grid " << g.params.grid_rows << "x"
     << g.params.grid_cols << " | " << ctx.objects_total << " objects";
  if (shown != ctx.objects_total) os << ", " << shown << " shown (most relevant)";
  os << "\n";
  return os.str();
}

std::string ego_line(const EgoFacts& ego, const PromptConfig& cfg) {
  std::string s = "ego: ";
  s += ego.speed_mps ? num(*ego.speed_mps, cfg.speed_step_mps) + " m/s" : std::string("speed ?");
  s += ", yaw rate " +
       (ego.yaw_rate_radps ? signed_num(*ego.yaw_rate_radps, 0.01) + " rad/s" : std::string("?"));
  s += ", travelled " + num(ego.distance_m, cfg.position_step_m) + " m\n";
  return s;
}

std::string presence_text(const ObjectFacts& f, const PromptConfig& cfg) {
  std::string s;
  for (const auto& [a, b] : f.presence_s) {
    if (!s.empty()) s += ',';
    s += num(a, cfg.time_step_s) + ".." + num(b, cfg.time_step_s);
  }
  return s.empty() ? "-" : s;
}

std::string xy(const Eigen::Vector3d& p, double step) { return num(p.x(), step) + "," + num(p.y(), step); }
std::string xyz(const Eigen::Vector3d& p, double step) {
  return xy(p, step) + "," + num(p.z(), step);
}

std::string render_table(const SceneContext& ctx, const std::vector<const ObjectFacts*>& shown,
                         const RenderLevel& lv) {
  const PromptConfig& cfg = *ctx.config;
  std::set<ObjectId> shown_ids;
  for (const auto* f : shown) shown_ids.insert(f->id);
  std::string out = header_line(ctx, shown.size());
  out += ego_line(*ctx.ego, cfg);
  if (ctx.no_views) out += kNoViewsLine;
  out += "id|seen|LxWxH|pos@0|range,bearing|motion last " + num(cfg.motion_window_s, 0.1) +
         " s|disp";
  if (lv.tau) out += "|tau";
  out += lv.per_frame ? "|track t:x,y" : "|track first->latest t:x,y";
  out += "|near\n";
  const double ps = lv.pos_step_m;
  for (const auto* f : shown) {
    std::string line = std::to_string(f->id);
    if (!f->label.empty()) line += " " + f->label;
    line += "|" + presence_text(*f, cfg);
    line += "|" + num(f->extent_m.x(), ps) + "x" + num(f->extent_m.y(), ps) + "x" +
            num(f->extent_m.z(), ps);
    line += "|" + xyz(f->position_m, ps);
    line += "|" + num(f->range_m, ps) + "," + f->bearing_sector + " " +
            num(std::abs(f->bearing_deg), 1.0) + "°";
    line += "|" + motion_text(*f, cfg);
    line += "|" + num(f->displacement_m, ps);
    if (lv.tau) line += "|" + (f->tau.empty() ? std::string("-") : f->tau);
    line += "|";
    if (f->track.empty()) {
      line += "-";
    } else if (lv.per_frame) {
      for (std::size_t i = 0; i < f->track.size(); ++i) {
        if (i) line += ' ';
        line += num(f->track[i].first, cfg.time_step_s) + ":" + xy(f->track[i].second, ps);
      }
    } else {
      const auto& a = f->track.front();
      const auto& b = f->track.back();
      line += num(a.first, cfg.time_step_s) + ":" + xy(a.second, ps);
      if (f->track.size() > 1) line += "->" + num(b.first, cfg.time_step_s) + ":" + xy(b.second, ps);
    }
    line += "|";
    const auto rels = shown_relations(*f, shown_ids, cfg.relations_k);
    if (rels.empty()) line += "-";
    for (std::size_t i = 0; i < rels.size(); ++i) {
      if (i) line += ", ";
      line += std::to_string(rels[i]->target) + ":" +
              (rels[i]->relations.empty() ? std::string("-") : relation_list(rels[i]->relations)) +
              " " + num(rels[i]->distance_m, ps);
    }
    out += line + "\n";
  }
  return out;
}

std::string json_vec(std::initializer_list<std::string> items) {
  std::string s = "[";
  bool first = true;
  for (const auto& i : items) {
    if (!first) s += ',';
    s += i;
    first = false;
  }
  return s + "]";
}

std::string render_json(const SceneContext& ctx, const std::vector<const ObjectFacts*>& shown,
                        const RenderLevel& lv) {
  const PromptConfig& cfg = *ctx.config;
  const FourDsg& g = *ctx.graph;
  std::set<ObjectId> shown_ids;
  for (const auto* f : shown) shown_ids.insert(f->id);
  const double ps = lv.pos_step_m;
  const double ts = cfg.time_step_s;
  std::string s = "{\"4dsg\":" + std::to_string(kFourDsgSchemaVersion);
  s += ",\"t\":" + json_vec({num(ctx.t_first_s, ts), "0"});
  s += ",\"dt\":" + num(g.frame_period_s, ts / 10.0);
  s += ",\"frames\":" + std::to_string(g.frames.size());
  s += ",\"frame\":\"ego at t=0: x fwd, y left, z up, m\"";
  s += ",\"grid\":" + json_vec({std::to_string(g.params.grid_rows), std::to_string(g.params.grid_cols)});
  s += ",\"objects_total\":" + std::to_string(ctx.objects_total);
  if (ctx.no_views) s += ",\"camera_views\":false";
  const EgoFacts& ego = *ctx.ego;
  s += ",\"ego\":{\"speed\":" + (ego.speed_mps ? num(*ego.speed_mps, cfg.speed_step_mps) : "null");
  s += ",\"yaw_rate\":" + (ego.yaw_rate_radps ? num(*ego.yaw_rate_radps, 0.01) : "null");
  s += ",\"travelled\":" + num(ego.distance_m, cfg.position_step_m) + "}";
  s += ",\"objects\":[";
  for (std::size_t i = 0; i < shown.size(); ++i) {
    const ObjectFacts& f = *shown[i];
    if (i) s += ',';
    s += "{\"id\":" + std::to_string(f.id);
    if (!f.label.empty()) s += ",\"label\":" + json_string(f.label);
    s += ",\"seen\":[";
    for (std::size_t k = 0; k < f.presence_s.size(); ++k) {
      if (k) s += ',';
      s += json_vec({num(f.presence_s[k].first, ts), num(f.presence_s[k].second, ts)});
    }
    s += "]";
    s += ",\"lwh\":" + json_vec({num(f.extent_m.x(), ps), num(f.extent_m.y(), ps), num(f.extent_m.z(), ps)});
    s += ",\"pos\":" + json_vec({num(f.position_m.x(), ps), num(f.position_m.y(), ps), num(f.position_m.z(), ps)});
    s += ",\"range\":" + num(f.range_m, ps);
    s += ",\"bearing\":\"" + f.bearing_sector + "\",\"bearing_deg\":" + num(f.bearing_deg, 1.0);
    s += ",\"motion\":\"" + std::string(!f.speed_mps ? "seen_once" : f.moving ? "moving" : "stationary") + "\"";
    if (f.speed_mps) s += ",\"speed\":" + num(*f.speed_mps, cfg.speed_step_mps);
    if (f.moving && f.heading_deg) s += ",\"hdg\":" + num(*f.heading_deg, 1.0);
    if (f.range_rate_mps) s += ",\"range_rate\":" + num(*f.range_rate_mps, cfg.speed_step_mps);
    s += ",\"disp\":" + num(f.displacement_m, ps);
    if (lv.tau && !f.tau.empty()) s += ",\"tau\":" + json_string(f.tau);
    const auto point = [&](const std::pair<double, Eigen::Vector3d>& p) {
      return json_vec({num(p.first, ts), num(p.second.x(), ps), num(p.second.y(), ps)});
    };
    if (!f.track.empty()) {
      if (lv.per_frame) {
        s += ",\"track\":[";
        for (std::size_t k = 0; k < f.track.size(); ++k) s += (k ? "," : "") + point(f.track[k]);
        s += "]";
      } else {
        s += ",\"first\":" + point(f.track.front()) + ",\"latest\":" + point(f.track.back());
      }
    }
    s += ",\"near\":[";
    const auto rels = shown_relations(f, shown_ids, cfg.relations_k);
    for (std::size_t k = 0; k < rels.size(); ++k) {
      if (k) s += ',';
      s += json_vec({std::to_string(rels[k]->target), json_string(relation_list(rels[k]->relations)),
                     num(rels[k]->distance_m, ps)});
    }
    s += "]}";
  }
  s += "]}\n";
  return s;
}

const std::string& instructions_text() {
  static const std::string kText =
      "You are given a 4D scene graph (4DSG) of a driving scene, made by SNOW from LiDAR and "
      "cameras without class labels, then camera images, then a question.\n"
      "Conventions:\n"
      "- Positions are in the ego frame at t=0 (the newest frame): x forward, y left, z up, "
      "metres.\n"
      "- t is in seconds relative to the newest frame: t=0 is now, negative is the past.\n"
      "- seen: presence intervals t_start..t_end (several when an object left view and came "
      "back).\n"
      "- LxWxH: object size in metres, L the longer horizontal side.\n"
      "- pos@0: x,y,z of the latest observation. range,bearing: horizontal distance from the ego "
      "and direction (front, front-left, left, behind-left, behind, behind-right, right, "
      "front-right) with degrees from straight ahead.\n"
      "- motion: ground speed and heading over the last seconds (hdg 0 = ego forward, +90 = "
      "towards ego left); approaching/receding: how fast the distance to the ego changes.\n"
      "- disp: distance in metres between the first and the latest observed position.\n"
      "- tau: patch tokens, the image-grid cells covered by the object in its latest camera view "
      "(rows from the top, columns from the left).\n"
      "- track: t:x,y per observation, or first->latest.\n"
      "- near: nearest objects as id:relations distance_m; read \"<this object> <relation> "
      "<that object>\" in the ego frame; relations: left_of, right_of, in_front_of, behind, "
      "above, below, near, on, inside.\n"
      "- Objects have ids but no class labels: the images mark each object with its id; use them "
      "to tell what an object is.\n"
      "- The derived facts are exact; prefer them to your own arithmetic.\n";
  return kText;
}

std::string question_text(std::string_view question) {
  std::string s = "Question: " + std::string(question) + "\n";
  s +=
      "Answer with one JSON object and nothing else, matching this JSON schema: "
      "{\"type\":\"object\",\"additionalProperties\":false,\"required\":[\"answer\",\"object_ids\"],"
      "\"properties\":{\"answer\":{\"type\":\"string\"},\"object_ids\":{\"type\":\"array\","
      "\"items\":{\"type\":\"integer\"}}}}\n"
      "\"answer\": a short answer (a word, a number, yes or no, or the letter of the chosen "
      "option); \"object_ids\": the ids of the objects the answer is about, [] when none.\n";
  return s;
}

}  // namespace

// ------------------------------------------------------------------------------ config

void validate(const PromptConfig& c) {
  const auto fail = [](const std::string& field, const std::string& rule, const std::string& got) {
    throw ConfigError("prompt." + field + " must be " + rule + ", got " + got);
  };
  const auto pos = [&](double v, const char* field) {
    if (!std::isfinite(v) || v <= 0) fail(field, "> 0", std::to_string(v));
  };
  if (c.budget_tokens <= 0) fail("budget_tokens", "> 0", std::to_string(c.budget_tokens));
  if (c.max_images < 0 || c.max_images > 16) fail("max_images", "in [0, 16]", std::to_string(c.max_images));
  if (c.relations_k < 0) fail("relations_k", ">= 0", std::to_string(c.relations_k));
  pos(c.position_step_m, "position_step_m");
  pos(c.coarse_position_step_m, "coarse_position_step_m");
  pos(c.time_step_s, "time_step_s");
  pos(c.speed_step_mps, "speed_step_mps");
  pos(c.motion_window_s, "motion_window_s");
  if (!std::isfinite(c.stationary_speed_mps) || c.stationary_speed_mps < 0) {
    fail("stationary_speed_mps", ">= 0", std::to_string(c.stationary_speed_mps));
  }
  if (!std::isfinite(c.steady_range_rate_mps) || c.steady_range_rate_mps < 0) {
    fail("steady_range_rate_mps", ">= 0", std::to_string(c.steady_range_rate_mps));
  }
  if (c.image_side_px < 64 || c.image_side_px > 4096) {
    fail("image_side_px", "in [64, 4096]", std::to_string(c.image_side_px));
  }
  if (c.mosaic_tiles_per_side < 1 || c.mosaic_tiles_per_side > 8) {
    fail("mosaic_tiles_per_side", "in [1, 8]", std::to_string(c.mosaic_tiles_per_side));
  }
  if (c.image_mime != "image/jpeg" && c.image_mime != "image/png") {
    fail("image_mime", "\"image/jpeg\" or \"image/png\"", "\"" + c.image_mime + "\"");
  }
  if (c.jpeg_quality < 1 || c.jpeg_quality > 100) fail("jpeg_quality", "in [1, 100]", std::to_string(c.jpeg_quality));
  if (c.model.empty()) fail("model", "non-empty", "\"\"");
  if (c.max_tokens <= 0) fail("max_tokens", "> 0", std::to_string(c.max_tokens));
}

// ------------------------------------------------------------------------------ facts

EgoFacts compute_ego_facts(const FourDsg& graph, const PromptConfig& config) {
  EgoFacts e;
  e.dt_s = graph.frame_period_s;
  if (graph.frames.empty()) return e;
  const FrameGraph& now = graph.frames.back();
  e.t_first_s = graph.frames.front().stamp_s - now.stamp_s;
  for (std::size_t i = 1; i < graph.frames.size(); ++i) {
    e.distance_m += (graph.frames[i].T_world_ego.translation() -
                     graph.frames[i - 1].T_world_ego.translation())
                        .norm();
  }
  // Oldest frame inside the motion window.
  const FrameGraph* first = &now;
  for (const auto& f : graph.frames) {
    if (f.stamp_s >= now.stamp_s - config.motion_window_s - 1e-9) {
      first = &f;
      break;
    }
  }
  if (first == &now && graph.frames.size() >= 2) first = &graph.frames[graph.frames.size() - 2];
  const double dt = now.stamp_s - first->stamp_s;
  if (first != &now && dt > 0) {
    e.speed_mps = (now.T_world_ego.translation() - first->T_world_ego.translation()).norm() / dt;
    const Eigen::Matrix3d R_rel = first->T_world_ego.rotation().transpose() * now.T_world_ego.rotation();
    e.yaw_rate_radps = yaw_of(R_rel) / dt;
  }
  return e;
}

std::vector<ObjectFacts> compute_object_facts(const FourDsg& graph, std::string_view question,
                                              const PromptConfig& config) {
  std::vector<ObjectFacts> out;
  if (graph.frames.empty()) return out;
  const FrameGraph& now = graph.frames.back();
  const Eigen::Isometry3d T_ego0_world = now.T_world_ego.inverse();
  const double t_now = now.stamp_s;

  std::set<std::string> cameras;
  for (const auto& o : graph.objects) {
    for (const auto& obs : o.observations) {
      for (const auto& v : obs.views) cameras.insert(v.camera);
    }
  }
  const bool multi_camera = cameras.size() > 1;

  const std::string q = std::string(question);
  const auto mentioned_ids = detail::object_ids_in_text(q);
  const std::string q_lower = lower(q);

  for (const auto& track : graph.objects) {
    if (track.observations.empty()) continue;
    ObjectFacts f;
    f.id = track.id;
    f.label = track.label;
    for (const auto& p : track.presence) {
      f.presence_s.emplace_back(p.t_start_s - t_now, p.t_end_s - t_now);
    }
    const StepToken& last = track.observations.back();
    const StepToken& first = track.observations.front();
    f.last_seen_s = last.stamp_s - t_now;
    f.position_m = T_ego0_world * last.centroid_world_m;
    f.range_m = std::hypot(f.position_m.x(), f.position_m.y());
    f.bearing_deg = std::atan2(f.position_m.y(), f.position_m.x()) * kRadToDeg;
    f.bearing_sector = sector_of(f.bearing_deg);
    f.displacement_m = (last.centroid_world_m - first.centroid_world_m).norm();

    // Size from the most complete observation (most points; the latest on ties).
    const StepToken* fullest = &last;
    for (const auto& obs : track.observations) {
      if (obs.num_points > fullest->num_points) fullest = &obs;
    }
    const Eigen::Vector3d ext = fullest->shape.extent_m();
    f.extent_m = {std::max(ext.x(), ext.y()), std::min(ext.x(), ext.y()), ext.z()};
    f.tau = tau_of(last, multi_camera);
    for (const auto& obs : track.observations) {
      f.track.emplace_back(obs.stamp_s - t_now, T_ego0_world * obs.centroid_world_m);
    }

    // Motion over the window ending at the latest observation (reference §4.3).
    const StepToken* start = nullptr;
    for (const auto& obs : track.observations) {
      if (&obs != &last && obs.stamp_s >= last.stamp_s - config.motion_window_s - 1e-9) {
        start = &obs;
        break;
      }
    }
    if (start == nullptr && track.observations.size() >= 2) {
      start = &track.observations[track.observations.size() - 2];
    }
    if (start != nullptr && last.stamp_s > start->stamp_s) {
      const double dt = last.stamp_s - start->stamp_s;
      const Eigen::Vector3d v_world = (last.centroid_world_m - start->centroid_world_m) / dt;
      f.speed_mps = v_world.norm();
      f.moving = *f.speed_mps >= config.stationary_speed_mps;
      const Eigen::Vector3d v_ego0 = T_ego0_world.linear() * v_world;
      f.heading_deg = std::atan2(v_ego0.y(), v_ego0.x()) * kRadToDeg;
      const FrameGraph* fa = graph.find_frame(start->frame_index);
      const FrameGraph* fb = graph.find_frame(last.frame_index);
      if (fa != nullptr && fb != nullptr) {
        const Eigen::Vector3d pa = fa->T_world_ego.inverse() * start->centroid_world_m;
        const Eigen::Vector3d pb = fb->T_world_ego.inverse() * last.centroid_world_m;
        f.range_rate_mps = (std::hypot(pb.x(), pb.y()) - std::hypot(pa.x(), pa.y())) / dt;
      }
    }

    // Relations of the latest frame the object was seen in, nearest first.
    if (const FrameGraph* fg = graph.find_frame(last.frame_index)) {
      for (const auto& e : fg->edges) {
        if (e.source == track.id) f.relations.push_back({e.target, e.relations, e.distance_m});
      }
      std::stable_sort(f.relations.begin(), f.relations.end(),
                       [](const RelationFact& a, const RelationFact& b) {
                         return a.distance_m < b.distance_m ||
                                (a.distance_m == b.distance_m && a.target < b.target);
                       });
    }

    // Relevance for the top-N step: named in the question, label named, then proximity,
    // motion and recency (reference §4.10: ego distance, motion, question keywords).
    f.mentioned = std::find(mentioned_ids.begin(), mentioned_ids.end(),
                            static_cast<std::int64_t>(track.id)) != mentioned_ids.end();
    const bool label_hit = !f.label.empty() && q_lower.find(lower(f.label)) != std::string::npos;
    f.relevance = (f.mentioned ? 100.0 : 0.0) + (label_hit ? 10.0 : 0.0) +
                  1.0 / (1.0 + f.range_m / 10.0) +
                  (f.moving ? 0.5 * std::min(1.0, f.speed_mps.value_or(0) / 5.0) : 0.0) +
                  (f.last_seen_s > -1e-9 ? 0.25 : 0.0);
    out.push_back(std::move(f));
  }
  std::sort(out.begin(), out.end(), [](const ObjectFacts& a, const ObjectFacts& b) { return a.id < b.id; });
  return out;
}

// ------------------------------------------------------------------------------ prompt

std::string PromptReport::brief() const {
  std::ostringstream os;
  os << "~" << estimated_text_tokens << " text tokens (budget " << budget_tokens
     << ", tokens ~ bytes), " << (estimated_image_tokens / kTokensPerImage) << " images (~"
     << estimated_image_tokens << " tokens), " << objects_shown << "/" << objects_total
     << " objects";
  if (!shrink_steps.empty()) {
    os << ", shrunk:";
    for (std::size_t i = 0; i < shrink_steps.size(); ++i) os << (i ? "," : " ") << shrink_steps[i];
  }
  if (over_budget) os << ", OVER BUDGET";
  return os.str();
}

Prompt build_prompt(const FourDsg& graph, std::string_view question, const PromptConfig& config,
                    const CameraImageLookup& images) {
  validate(config);
  SNOW_CHECK(!question.empty(), "build_prompt: the question must not be empty");
  Prompt p;
  p.instructions = instructions_text();
  p.question = question_text(question);

  const std::vector<ObjectFacts> facts = compute_object_facts(graph, question, config);
  const EgoFacts ego = compute_ego_facts(graph, config);
  SceneContext ctx;
  ctx.graph = &graph;
  ctx.config = &config;
  ctx.ego = &ego;
  ctx.objects_total = facts.size();
  ctx.t_first_s = ego.t_first_s;
  const auto has_view = [](const ObjectTrack& o) {
    return std::any_of(o.observations.begin(), o.observations.end(),
                       [](const StepToken& t) { return !t.views.empty(); });
  };
  ctx.no_views = !graph.objects.empty() && std::none_of(graph.objects.begin(), graph.objects.end(), has_view);

  // Relevance order for the top-N step (ties: smaller id first).
  std::vector<const ObjectFacts*> ranked;
  for (const auto& f : facts) ranked.push_back(&f);
  std::stable_sort(ranked.begin(), ranked.end(), [](const ObjectFacts* a, const ObjectFacts* b) {
    return a->relevance > b->relevance;
  });

  detail::ImagePlanner planner(graph, config, images);

  const auto render = [&](const RenderLevel& lv, std::size_t n) {
    std::vector<const ObjectFacts*> shown(ranked.begin(), ranked.begin() + static_cast<std::ptrdiff_t>(n));
    std::sort(shown.begin(), shown.end(), [](const ObjectFacts* a, const ObjectFacts* b) { return a->id < b->id; });
    std::string scene;
    if (graph.frames.empty()) {
      scene = "4DSG v" + std::to_string(kFourDsgSchemaVersion) + " | empty window: no frames\n";
    } else {
      scene = config.format == PromptFormat::kTable ? render_table(ctx, shown, lv)
                                                    : render_json(ctx, shown, lv);
    }
    std::vector<ObjectId> shown_ranked;
    for (std::size_t i = 0; i < n; ++i) shown_ranked.push_back(ranked[i]->id);
    return std::make_pair(std::move(scene), planner.plan(shown_ranked));
  };
  const auto cost = [&](const std::string& scene, const detail::ImagePlan& plan) {
    // Exactly the text bytes of the chat request: instructions "\n" scene captions | question.
    return p.instructions.size() + 1 + scene.size() + plan.captions_text().size() + p.question.size();
  };
  const auto budget = static_cast<std::size_t>(config.budget_tokens);

  RenderLevel lv;
  lv.pos_step_m = config.position_step_m;
  std::size_t n = ranked.size();
  auto [scene, plan] = render(lv, n);
  // Shrink in the documented order (reference §4.10) until the estimate fits.
  const std::string coarse = "round_" + num(config.coarse_position_step_m, 0.01) + "m";
  for (int step = 1; step <= 3 && cost(scene, plan) > budget; ++step) {
    if (step == 1) {
      lv.tau = false;
      p.report.shrink_steps.emplace_back("drop_tau");
    } else if (step == 2) {
      lv.per_frame = false;
      p.report.shrink_steps.emplace_back("start_end");
    } else {
      lv.pos_step_m = std::max(config.position_step_m, config.coarse_position_step_m);
      p.report.shrink_steps.push_back(coarse);
    }
    std::tie(scene, plan) = render(lv, n);
  }
  if (cost(scene, plan) > budget && n > 0) {
    // Largest N that fits; the cost grows with N, so a binary search finds it.
    std::size_t lo = 0;
    std::size_t hi = n - 1;
    while (lo < hi) {
      const std::size_t mid = (lo + hi + 1) / 2;
      const auto [s_mid, p_mid] = render(lv, mid);
      if (cost(s_mid, p_mid) <= budget) {
        lo = mid;
      } else {
        hi = mid - 1;
      }
    }
    n = lo;
    std::tie(scene, plan) = render(lv, n);
    p.report.shrink_steps.push_back("top_n=" + std::to_string(n));
  }
  p.scene = std::move(scene);
  p.images = planner.encode(plan);
  p.report.notes = plan.notes;

  p.report.budget_tokens = config.budget_tokens;
  p.report.text_bytes = cost(p.scene, plan);
  p.report.estimated_text_tokens = static_cast<int>(p.report.text_bytes);
  p.report.estimated_image_tokens = kTokensPerImage * static_cast<int>(p.images.size());
  p.report.estimated_tokens = p.report.estimated_text_tokens + p.report.estimated_image_tokens;
  p.report.objects_total = facts.size();
  p.report.objects_shown = n;
  p.report.over_budget = cost(p.scene, plan) > budget;
  return p;
}

namespace {
std::string image_list(const Prompt& prompt) {
  std::vector<std::string> captions;
  for (const auto& im : prompt.images) captions.push_back(im.caption);
  return detail::captions_text(captions);
}
}  // namespace

std::string prompt_text(const Prompt& prompt) {
  std::string s = prompt.instructions + "\n" + prompt.scene + image_list(prompt) + "\n";
  for (std::size_t i = 0; i < prompt.images.size(); ++i) {
    s += "[image " + std::to_string(i + 1) + "]\n";
  }
  if (!prompt.images.empty()) s += "\n";
  return s + prompt.question;
}

ChatRequest to_chat_request(const Prompt& prompt, const PromptConfig& config) {
  ChatRequest r;
  r.model = config.model;
  r.max_tokens = config.max_tokens;
  r.response_format = config.response_format;
  r.temperature = 0.0;
  r.seed = 0;
  r.content.push_back(ContentPart::make_text(prompt.instructions + "\n" + prompt.scene + image_list(prompt)));
  for (const auto& im : prompt.images) r.content.push_back(ContentPart::make_image(im.image));
  r.content.push_back(ContentPart::make_text(prompt.question));
  return r;
}

}  // namespace snow
