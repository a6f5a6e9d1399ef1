// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// OpenAI-compatible chat-completions transport on libcurl (easy interface, one handle per
// attempt, so no connection state survives between calls).
#include <curl/curl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>

#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "snow/error.hpp"
#include "snow/log.hpp"
#include "snow/vlm.hpp"

namespace snow {
namespace {

void curl_global_once() {
  // curl_global_init is not guaranteed thread-safe on every build; run it exactly once.
  static std::once_flag once;
  std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
}

struct Sink {
  std::string body;
  std::size_t limit = 0;
  bool overflow = false;
};

extern "C" std::size_t snow_vlm_write(char* data, std::size_t size, std::size_t count,
                                      void* user) {
  auto* sink = static_cast<Sink*>(user);
  const std::size_t n = size * count;
  if (sink->body.size() + n > sink->limit) {
    sink->overflow = true;
    return 0;  // makes curl fail with CURLE_WRITE_ERROR
  }
  sink->body.append(data, n);
  return n;
}

struct Attempt {
  CURLcode code = CURLE_OK;
  long http_status = 0;
  std::string body;
  std::string curl_error;
  bool overflow = false;
};

long to_ms(double s) { return static_cast<long>(std::llround(s * 1000.0)); }

Attempt post_once(const std::string& url, const std::string& body,
                  const OpenAiClientConfig& cfg) {
  curl_global_once();
  Attempt a;
  const std::unique_ptr<CURL, decltype(&curl_easy_cleanup)> h(curl_easy_init(),
                                                              &curl_easy_cleanup);
  if (!h) {
    a.code = CURLE_FAILED_INIT;
    a.curl_error = "curl_easy_init failed";
    return a;
  }
  curl_slist* raw_headers = nullptr;
  raw_headers = curl_slist_append(raw_headers, "Content-Type: application/json");
  raw_headers = curl_slist_append(raw_headers, "Accept: application/json");
  raw_headers = curl_slist_append(raw_headers, "Expect:");  // no 100-continue round trip
  const std::string auth = "Authorization: Bearer " + cfg.api_key;
  if (!cfg.api_key.empty()) raw_headers = curl_slist_append(raw_headers, auth.c_str());
  const std::unique_ptr<curl_slist, decltype(&curl_slist_free_all)> headers(raw_headers,
                                                                            &curl_slist_free_all);
  Sink sink;
  sink.limit = cfg.max_response_bytes;
  char errbuf[CURL_ERROR_SIZE] = {};
  CURL* c = h.get();
  curl_easy_setopt(c, CURLOPT_URL, url.c_str());
  curl_easy_setopt(c, CURLOPT_PROTOCOLS_STR, "http,https");
  curl_easy_setopt(c, CURLOPT_HTTPHEADER, headers.get());
  curl_easy_setopt(c, CURLOPT_POST, 1L);
  curl_easy_setopt(c, CURLOPT_POSTFIELDS, body.data());
  curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, static_cast<curl_off_t>(body.size()));
  curl_easy_setopt(c, CURLOPT_TIMEOUT_MS, to_ms(cfg.timeout_s));
  curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT_MS, to_ms(cfg.connect_timeout_s));
  curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);  // thread-safe timeouts
  curl_easy_setopt(c, CURLOPT_FOLLOWLOCATION, 0L);
  curl_easy_setopt(c, CURLOPT_USERAGENT, "libsnow/" SNOW_VERSION);
  curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, &snow_vlm_write);
  curl_easy_setopt(c, CURLOPT_WRITEDATA, &sink);
  curl_easy_setopt(c, CURLOPT_ERRORBUFFER, errbuf);
  a.code = curl_easy_perform(c);
  curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &a.http_status);
  a.body = std::move(sink.body);
  a.overflow = sink.overflow;
  a.curl_error = errbuf[0] != '\0' ? std::string(errbuf) : std::string(curl_easy_strerror(a.code));
  return a;
}

std::string server_message(const std::string& body) {
  const auto j = nlohmann::json::parse(body, nullptr, false);
  std::string msg;
  if (!j.is_discarded() && j.is_object() && j.contains("error")) {
    const auto& e = j["error"];
    if (e.is_string()) {
      msg = e.get<std::string>();
    } else if (e.is_object() && e.contains("message") && e["message"].is_string()) {
      msg = e["message"].get<std::string>();
    }
  }
  if (msg.empty()) msg = body;
  std::string out;
  for (char ch : msg.substr(0, 300)) out.push_back(ch == '\n' || ch == '\r' ? ' ' : ch);
  if (msg.size() > 300) out += "...";
  return out;
}

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  return out;
}

bool ends_with(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

}  // namespace

std::string chat_completions_url(std::string_view endpoint) {
  const std::string low = lower(endpoint);
  std::size_t scheme_end = 0;
  if (low.rfind("http://", 0) == 0) {
    scheme_end = 7;
  } else if (low.rfind("https://", 0) == 0) {
    scheme_end = 8;
  } else {
    throw ConfigError("vlm endpoint must start with http:// or https://, got '" +
                      std::string(endpoint) + "'");
  }
  std::string url(endpoint);
  while (url.size() > scheme_end && url.back() == '/') url.pop_back();
  if (url.size() == scheme_end) {
    throw ConfigError("vlm endpoint has no host: '" + std::string(endpoint) + "'");
  }
  if (url.find_first_of(" \t\r\n") != std::string::npos) {
    throw ConfigError("vlm endpoint contains whitespace: '" + std::string(endpoint) + "'");
  }
  if (ends_with(url, "/chat/completions")) return url;
  const bool bare_origin = url.find('/', scheme_end) == std::string::npos;
  return url + (bare_origin ? "/v1/chat/completions" : "/chat/completions");
}

void validate(const OpenAiClientConfig& config) {
  (void)chat_completions_url(config.endpoint);
  const auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(config.timeout_s)) {
    throw ConfigError("vlm.timeout_s must be > 0, got " + std::to_string(config.timeout_s));
  }
  if (!positive(config.connect_timeout_s)) {
    throw ConfigError("vlm.connect_timeout_s must be > 0, got " +
                      std::to_string(config.connect_timeout_s));
  }
  if (config.max_retries < 0 || config.max_retries > 20) {
    throw ConfigError("vlm.max_retries must be in [0, 20], got " +
                      std::to_string(config.max_retries));
  }
  if (!std::isfinite(config.backoff_initial_s) || config.backoff_initial_s < 0) {
    throw ConfigError("vlm.backoff_initial_s must be >= 0, got " +
                      std::to_string(config.backoff_initial_s));
  }
  if (!std::isfinite(config.backoff_max_s) || config.backoff_max_s < config.backoff_initial_s) {
    throw ConfigError("vlm.backoff_max_s must be >= backoff_initial_s, got " +
                      std::to_string(config.backoff_max_s));
  }
  if (config.max_response_bytes == 0) throw ConfigError("vlm.max_response_bytes must be > 0");
  if (config.api_key.find_first_of("\r\n") != std::string::npos) {
    throw ConfigError("vlm.api_key contains a line break");
  }
}

OpenAiClient::OpenAiClient(OpenAiClientConfig config) : config_(std::move(config)) {
  validate(config_);
  url_ = chat_completions_url(config_.endpoint);
}

VlmReply OpenAiClient::complete(std::string_view request_json) {
  auto j = nlohmann::ordered_json::parse(request_json, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw IoError("request body: not valid JSON");
  if (!j.is_object()) throw IoError("request body: not a JSON object");
  if (!config_.model.empty()) j["model"] = config_.model;
  const std::string body = detail::dump_json(j);

  VlmReply reply;
  double backoff_s = config_.backoff_initial_s;
  const int max_attempts = 1 + config_.max_retries;
  for (int attempt = 1; attempt <= max_attempts; ++attempt) {
    const Attempt a = post_once(url_, body, config_);
    bool retryable = false;
    if (a.code == CURLE_OK) {
      if (a.http_status == 200) {
        reply = parse_chat_completion(a.body);
      } else {
        reply = VlmReply{};
        reply.status = VlmStatus::kHttpError;
        reply.body = a.body;
        reply.error = "HTTP " + std::to_string(a.http_status) + " from " + url_;
        if (!a.body.empty()) reply.error += ": " + server_message(a.body);
        retryable = a.http_status >= 500;
      }
      reply.http_status = static_cast<int>(a.http_status);
    } else {
      reply = VlmReply{};
      reply.http_status = static_cast<int>(a.http_status);
      if (a.overflow) {
        reply.status = VlmStatus::kMalformedResponse;
        reply.error = "malformed response: body larger than " +
                      std::to_string(config_.max_response_bytes) + " bytes from " + url_;
      } else if (a.code == CURLE_OPERATION_TIMEDOUT) {
        reply.status = VlmStatus::kTimeout;
        reply.error = "timeout after " + std::to_string(config_.timeout_s) + " s waiting for " +
                      url_ + " (" + a.curl_error + ")";
        retryable = true;
      } else {
        reply.status = VlmStatus::kConnectionError;
        reply.error = "cannot reach " + url_ + ": " + a.curl_error;
        retryable = true;
      }
    }
    reply.attempts = attempt;
    if (reply.ok() || !retryable || attempt == max_attempts) break;
    if (log_enabled()) {
      log(LogLevel::kInfo, "vlm attempt " + std::to_string(attempt) + "/" +
                               std::to_string(max_attempts) + " failed (" + reply.error +
                               "), retrying in " + std::to_string(backoff_s) + " s");
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(backoff_s));
    backoff_s = std::min(config_.backoff_max_s, backoff_s * 2.0);
  }
  if (!reply.ok() && reply.attempts > 1) {
    reply.error += " (after " + std::to_string(reply.attempts) + " attempts)";
  }
  return reply;
}

}  // namespace snow
