// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "common/staged_outputs.hpp"

#include <random>
#include <string>

#include "snow/error.hpp"

namespace snow::app {
namespace fs = std::filesystem;

StagedOutputs::~StagedOutputs() {
  std::error_code ec;
  if (!committed_) {
    for (const auto& [staged, target] : files_) fs::remove(staged, ec);
  }
  // Only folders that are empty now: fs::remove leaves others (and those a commit filled).
  for (auto it = created_dirs_.rbegin(); it != created_dirs_.rend(); ++it) fs::remove(*it, ec);
}

fs::path StagedOutputs::stage(const fs::path& target) {
  std::error_code ec;
  if (fs::is_directory(target, ec)) throw IoError(target.string() + ": is a directory, expected a file");
  const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::vector<fs::path> missing;
  for (fs::path p = parent; !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
    missing.push_back(p);
    if (p == p.parent_path()) break;
  }
  fs::create_directories(parent, ec);
  if (ec || !fs::is_directory(parent)) {
    throw IoError(target.string() + ": cannot create the folder " + parent.string() +
                  (ec ? ": " + ec.message() : ": a file is in the way"));
  }
  created_dirs_.insert(created_dirs_.end(), missing.rbegin(), missing.rend());
  std::random_device rd;
  std::string name = ".";
  name.append(target.filename().string()).append(".staged-").append(std::to_string(rd()));
  const fs::path staged = parent / name;
  files_.emplace_back(staged, target);
  return staged;
}

void StagedOutputs::commit() {
  for (std::size_t k = 0; k < files_.size(); ++k) {
    std::error_code ec;
    fs::rename(files_[k].first, files_[k].second, ec);
    if (ec) {
      // All or nothing: the outputs already moved are removed again (the rest by the destructor).
      std::error_code ignored;
      for (std::size_t j = 0; j < k; ++j) fs::remove(files_[j].second, ignored);
      throw IoError(files_[k].second.string() + ": cannot move the output into place: " + ec.message());
    }
  }
  committed_ = true;
}

}  // namespace snow::app
