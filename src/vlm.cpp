// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Request building, response and answer parsing, and the mock client. The HTTP transport is in
// vlm_client.cpp.
#include "snow/vlm.hpp"

#include <algorithm>
#include <cctype>
#include <utility>

#include <nlohmann/json.hpp>

#include "detail/answer_text.hpp"
#include "detail/base64.hpp"
#include "detail/json_text.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

using ojson = nlohmann::ordered_json;

// Answer schema of reference §5: a free-text answer plus the ids of the objects it is about.
ojson answer_schema() {
  ojson props = ojson::object();
  props["answer"] = {{"type", "string"}};
  props["object_ids"] = {{"type", "array"}, {"items", {{"type", "integer"}}}};
  ojson schema = ojson::object();
  schema["type"] = "object";
  schema["additionalProperties"] = false;
  schema["required"] = ojson::array({"answer", "object_ids"});
  schema["properties"] = std::move(props);
  return schema;
}

std::string trim(std::string_view s) {
  std::size_t b = 0;
  std::size_t e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b])) != 0) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1])) != 0) --e;
  return std::string(s.substr(b, e - b));
}

// Text between the first ``` fence (after its info string, e.g. "json") and the next one.
std::string strip_code_fences(std::string_view s) {
  const std::size_t open = s.find("```");
  if (open == std::string_view::npos) return trim(s);
  std::size_t start = s.find('\n', open + 3);
  if (start == std::string_view::npos) {
    // "```{...}```" on one line: skip an info word made of letters only.
    start = open + 3;
    while (start < s.size() && std::isalpha(static_cast<unsigned char>(s[start])) != 0) ++start;
  } else {
    ++start;
  }
  const std::size_t close = s.find("```", start);
  return trim(s.substr(start, close == std::string_view::npos ? std::string_view::npos
                                                                 : close - start));
}

std::optional<nlohmann::json> parse_json_object(const std::string& text) {
  auto j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_discarded() && j.is_object()) return j;
  const std::size_t b = text.find('{');
  const std::size_t e = text.rfind('}');
  if (b == std::string::npos || e == std::string::npos || e <= b) return std::nullopt;
  j = nlohmann::json::parse(text.substr(b, e - b + 1), nullptr, false);
  if (!j.is_discarded() && j.is_object()) return j;
  return std::nullopt;
}

// Hand-written scanners instead of std::regex: no recursion per character, and GCC 12's
// sanitizer builds warn (-Wmaybe-uninitialized) inside libstdc++'s regex compiler.
constexpr std::size_t kScanMaxChars = 2000;

bool is_word(char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_'; }
bool is_digit(char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; }
bool is_space(char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; }
char upper(char c) { return static_cast<char>(std::toupper(static_cast<unsigned char>(c))); }
bool is_choice(char c) { return c >= 'A' && c <= 'E'; }

// Case-insensitive `word` at `i`, starting at a word boundary.
bool word_at(const std::string& s, std::size_t i, std::string_view word) {
  if (i + word.size() > s.size() || (i > 0 && is_word(s[i - 1]))) return false;
  for (std::size_t k = 0; k < word.size(); ++k) {
    if (std::tolower(static_cast<unsigned char>(s[i + k])) != word[k]) return false;
  }
  return true;
}

std::size_t skip_spaces(const std::string& s, std::size_t i) {
  while (i < s.size() && is_space(s[i])) ++i;
  return i;
}

// Reads 1-9 digits at `i`; returns the end, or `i` when there is no number there.
std::size_t read_id(const std::string& s, std::size_t i, std::int64_t& value) {
  std::size_t j = i;
  value = 0;
  while (j < s.size() && is_digit(s[j]) && j - i < 9) value = value * 10 + (s[j++] - '0');
  if (j < s.size() && is_digit(s[j])) return i;  // 10+ digits: not an id
  return j;
}

}  // namespace

namespace detail {
std::vector<std::int64_t> object_ids_in_text(const std::string& text) {
  // Markers: "id", "ids", "#", "obj", "objs", "object", "objects"; then [:=#]? and a list
  // "3, 7 and #12".
  const std::string s = text.substr(0, kScanMaxChars);
  std::vector<std::int64_t> ids;
  const auto add = [&](std::int64_t id) {
    if (std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
  };
  std::size_t i = 0;
  while (i < s.size()) {
    std::size_t after = std::string::npos;
    if (s[i] == '#') {
      after = i + 1;
    } else {
      for (const std::string_view m : {"objects", "object", "objs", "obj", "ids", "id"}) {
        if (word_at(s, i, m)) {
          after = i + m.size();
          break;
        }
      }
    }
    if (after == std::string::npos) {
      ++i;
      continue;
    }
    std::size_t j = skip_spaces(s, after);
    if (j < s.size() && (s[j] == ':' || s[j] == '=' || s[j] == '#')) j = skip_spaces(s, j + 1);
    std::int64_t id = 0;
    std::size_t end = read_id(s, j, id);
    if (end == j) {
      i = after;
      continue;
    }
    add(id);
    // Further list items.
    while (true) {
      std::size_t k = skip_spaces(s, end);
      if (k < s.size() && (s[k] == ',' || s[k] == '&')) {
        ++k;
      } else if (word_at(s, k, "and")) {
        k += 3;
      } else {
        break;
      }
      k = skip_spaces(s, k);
      if (k < s.size() && s[k] == '#') ++k;
      const std::size_t e = read_id(s, k, id);
      if (e == k) break;
      add(id);
      end = e;
    }
    i = end;
  }
  return ids;
}
}  // namespace detail

namespace {
using detail::object_ids_in_text;

std::optional<char> choice_in_text(const std::string& text) {
  const std::string s = text.substr(0, kScanMaxChars);
  // 1. The whole answer is a letter: "B", "(c)", "D.", "A)".
  {
    std::size_t i = 0;
    if (i < s.size() && s[i] == '(') ++i;
    if (i < s.size() && is_choice(upper(s[i]))) {
      const char c = upper(s[i++]);
      if (i < s.size() && s[i] == ')') ++i;
      if (i < s.size() && (s[i] == '.' || s[i] == ')' || s[i] == ':')) ++i;
      if (i == s.size()) return c;
    }
  }
  // 2. The answer starts with "B)", "(B)", "B." or "B:" followed by a space.
  {
    std::size_t i = 0;
    if (i < s.size() && s[i] == '(') ++i;
    if (i + 1 < s.size() && is_choice(s[i]) && (s[i + 1] == ')' || s[i + 1] == '.' || s[i + 1] == ':') &&
        (i + 2 == s.size() || is_space(s[i + 2]))) {
      return s[i];
    }
  }
  // 3. "answer is (C)", "Option: D", "choice = A".
  for (std::size_t i = 0; i < s.size(); ++i) {
    std::size_t j = std::string::npos;
    for (const std::string_view w : {"answer", "option", "choice"}) {
      if (word_at(s, i, w)) j = i + w.size();
    }
    if (j == std::string::npos) continue;
    j = skip_spaces(s, j);
    if (word_at(s, j, "is")) j = skip_spaces(s, j + 2);
    if (j < s.size() && (s[j] == ':' || s[j] == '=')) j = skip_spaces(s, j + 1);
    if (j < s.size() && s[j] == '(') ++j;
    if (j < s.size() && is_choice(s[j]) && (j + 1 == s.size() || !is_word(s[j + 1]))) return s[j];
  }
  // 4. "(B)" anywhere.
  for (std::size_t i = 0; i + 2 < s.size(); ++i) {
    if (s[i] == '(' && is_choice(s[i + 1]) && s[i + 2] == ')') return s[i + 1];
  }
  return std::nullopt;
}

std::optional<double> number_in_text(const std::string& text) {
  const std::string s = text.substr(0, kScanMaxChars);
  std::size_t i = 0;
  while (i < s.size() && !is_digit(s[i])) ++i;
  if (i == s.size()) return std::nullopt;
  std::size_t b = i;
  if (b > 0 && (s[b - 1] == '-' || s[b - 1] == '+')) --b;
  while (i < s.size() && is_digit(s[i])) ++i;
  if (i + 1 < s.size() && s[i] == '.' && is_digit(s[i + 1])) {
    ++i;
    while (i < s.size() && is_digit(s[i])) ++i;
  }
  try {
    return std::stod(s.substr(b, i - b));
  } catch (const std::out_of_range&) {
    return std::nullopt;
  }
}

std::optional<bool> yes_no(const std::string& text) {
  std::string lower;
  for (char c : text.substr(0, 8)) lower.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  const auto starts_word = [&](std::string_view w) {
    return lower.rfind(w, 0) == 0 &&
           (lower.size() == w.size() || std::isalpha(static_cast<unsigned char>(lower[w.size()])) == 0);
  };
  if (starts_word("yes")) return true;
  if (starts_word("no")) return false;
  return std::nullopt;
}

std::string one_line(std::string_view s, std::size_t max_chars) {
  std::string out;
  for (char c : s.substr(0, max_chars)) out.push_back(c == '\n' || c == '\r' || c == '\t' ? ' ' : c);
  if (s.size() > max_chars) out += "...";
  return out;
}

std::optional<std::int64_t> usage_field(const nlohmann::json& usage, const char* key) {
  const auto it = usage.find(key);
  if (it == usage.end() || !it->is_number_integer()) return std::nullopt;
  return it->get<std::int64_t>();
}

}  // namespace

ContentPart ContentPart::make_text(std::string text) {
  ContentPart p;
  p.kind = Kind::kText;
  p.text = std::move(text);
  return p;
}

ContentPart ContentPart::make_image(EncodedImage image) {
  ContentPart p;
  p.kind = Kind::kImage;
  p.image = std::move(image);
  return p;
}

std::string to_openai_request_json(const ChatRequest& request, int indent) {
  SNOW_CHECK(!request.content.empty(), "ChatRequest.content must not be empty");
  SNOW_CHECK(request.max_tokens > 0, "ChatRequest.max_tokens must be > 0");
  ojson parts = ojson::array();
  for (const auto& part : request.content) {
    ojson p = ojson::object();
    if (part.kind == ContentPart::Kind::kText) {
      p["type"] = "text";
      p["text"] = part.text;
    } else {
      SNOW_CHECK(!part.image.bytes.empty(), "image content part has no bytes");
      p["type"] = "image_url";
      p["image_url"] = {{"url", detail::data_uri(part.image.mime_type, part.image.bytes)}};
    }
    parts.push_back(std::move(p));
  }
  ojson body = ojson::object();
  body["model"] = request.model;
  body["messages"] = ojson::array({ojson{{"role", "user"}, {"content", std::move(parts)}}});
  body["temperature"] = request.temperature;
  body["seed"] = request.seed;
  body["max_tokens"] = request.max_tokens;
  body["stream"] = false;
  switch (request.response_format) {
    case ResponseFormat::kJsonSchema:
      body["response_format"] = {
          {"type", "json_schema"},
          {"json_schema", {{"name", "answer"}, {"strict", true}, {"schema", answer_schema()}}}};
      break;
    case ResponseFormat::kJsonObject:
      body["response_format"] = {{"type", "json_object"}};
      break;
    case ResponseFormat::kNone:
      break;
  }
  return detail::dump_json(body, indent) + "\n";
}

const char* to_string(VlmStatus status) {
  switch (status) {
    case VlmStatus::kOk: return "ok";
    case VlmStatus::kHttpError: return "http_error";
    case VlmStatus::kTimeout: return "timeout";
    case VlmStatus::kConnectionError: return "connection_error";
    case VlmStatus::kMalformedResponse: return "malformed_response";
  }
  return "unknown";
}

VlmReply parse_chat_completion(std::string_view body) {
  VlmReply r;
  r.http_status = 200;
  r.body = std::string(body);
  const auto malformed = [&](const std::string& why) {
    r.status = VlmStatus::kMalformedResponse;
    r.error = "malformed response: " + why;
    return r;
  };
  const auto j = nlohmann::json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return malformed("body is not JSON: '" + one_line(body, 80) + "'");
  if (!j.is_object()) return malformed("body is not a JSON object");
  if (const auto e = j.find("error"); e != j.end() && !e->is_null()) {
    const auto msg = e->is_object() && e->contains("message") && (*e)["message"].is_string()
                         ? (*e)["message"].get<std::string>()
                         : e->dump();
    return malformed("server reported an error: " + one_line(msg, 200));
  }
  const auto choices = j.find("choices");
  if (choices == j.end() || !choices->is_array() || choices->empty()) {
    return malformed("no choices[] in the body");
  }
  const auto& c0 = (*choices)[0];
  if (!c0.is_object() || !c0.contains("message") || !c0["message"].is_object()) {
    return malformed("choices[0].message is missing");
  }
  const auto& msg = c0["message"];
  const auto content = msg.find("content");
  if (content == msg.end() || content->is_null()) {
    return malformed("choices[0].message.content is missing or null");
  }
  if (content->is_string()) {
    r.content = content->get<std::string>();
  } else if (content->is_array()) {
    // Some servers return content parts; join the text ones.
    for (const auto& part : *content) {
      if (part.is_object() && part.value("type", "") == "text" && part.contains("text") &&
          part["text"].is_string()) {
        r.content += part["text"].get<std::string>();
      }
    }
  } else {
    return malformed("choices[0].message.content is not a string");
  }
  if (const auto fr = c0.find("finish_reason"); fr != c0.end() && fr->is_string()) {
    r.finish_reason = fr->get<std::string>();
  }
  if (const auto u = j.find("usage"); u != j.end() && u->is_object()) {
    r.prompt_tokens = usage_field(*u, "prompt_tokens");
    r.completion_tokens = usage_field(*u, "completion_tokens");
    r.total_tokens = usage_field(*u, "total_tokens");
  }
  r.status = VlmStatus::kOk;
  return r;
}

ParsedAnswer parse_answer(std::string_view content) {
  ParsedAnswer a;
  const std::string text = strip_code_fences(content);
  if (const auto j = parse_json_object(text); j && j->contains("answer")) {
    a.from_json = true;
    const auto& ans = (*j)["answer"];
    if (ans.is_string()) {
      a.answer = trim(ans.get<std::string>());
    } else if (ans.is_boolean()) {
      a.answer = ans.get<bool>() ? "yes" : "no";
    } else if (!ans.is_null()) {
      a.answer = ans.dump();
    }
    if (const auto ids = j->find("object_ids"); ids != j->end()) {
      const auto add = [&](const nlohmann::json& v) {
        std::optional<std::int64_t> id;
        if (v.is_number_integer()) {
          id = v.get<std::int64_t>();
        } else if (v.is_number_float()) {
          id = static_cast<std::int64_t>(v.get<double>());
        } else if (v.is_string()) {
          const auto s = v.get<std::string>();
          const auto found = object_ids_in_text("id " + s);
          if (!found.empty()) id = found.front();
        }
        if (id && std::find(a.object_ids.begin(), a.object_ids.end(), *id) == a.object_ids.end()) {
          a.object_ids.push_back(*id);
        }
      };
      if (ids->is_array()) {
        for (const auto& v : *ids) add(v);
      } else {
        add(*ids);
      }
    }
  } else {
    a.answer = text;
    a.object_ids = object_ids_in_text(text);
  }
  a.choice = choice_in_text(a.answer);
  a.number = number_in_text(a.answer);
  a.yes = yes_no(a.answer);
  return a;
}

std::string to_json(const ParsedAnswer& answer) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  j["answer"] = answer.answer;
  j["object_ids"] = answer.object_ids;
  j["choice"] = answer.choice ? nlohmann::ordered_json(std::string(1, *answer.choice)) : nullptr;
  j["number"] = answer.number ? nlohmann::ordered_json(*answer.number) : nullptr;
  j["yes"] = answer.yes ? nlohmann::ordered_json(*answer.yes) : nullptr;
  j["from_json"] = answer.from_json;
  return detail::dump_json(j);
}

MockVlmClient::MockVlmClient(std::vector<VlmReply> replies) : replies_(std::move(replies)) {
  SNOW_CHECK(!replies_.empty(), "MockVlmClient needs at least one reply");
}

VlmReply MockVlmClient::complete(std::string_view request_json) {
  const auto j = nlohmann::json::parse(request_json, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw IoError("request body: not a JSON object");
  requests_.emplace_back(request_json);
  const std::size_t i = std::min(requests_.size() - 1, replies_.size() - 1);
  VlmReply r = replies_[i];
  r.attempts = 1;
  return r;
}

}  // namespace snow
