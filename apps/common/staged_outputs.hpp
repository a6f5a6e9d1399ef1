// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <filesystem>
#include <utility>
#include <vector>

namespace snow::app {

/// The output files of one CLI run, which appear together or not at all: each file is first
/// written to a staging path next to its target (`.NAME.staged-RANDOM`); `commit()` renames them
/// onto their targets once everything was computed and written. Without a commit (an exception
/// unwinds the run) the staged files and the folders `stage` created are removed again, so a
/// failed run leaves nothing behind (docs/robustness.md).
class StagedOutputs {
 public:
  StagedOutputs() = default;
  ~StagedOutputs();
  StagedOutputs(const StagedOutputs&) = delete;
  StagedOutputs& operator=(const StagedOutputs&) = delete;

  /// Returns the path to write `target`'s content to. Throws IoError naming `target` when it is a
  /// folder, or when its folder cannot be created (missing folders are created and remembered).
  std::filesystem::path stage(const std::filesystem::path& target);

  /// Renames every staged file onto its target, in staging order (stage the file that marks a
  /// complete output last). Throws IoError naming the target when a rename fails; the outputs
  /// moved before it are removed again.
  void commit();

 private:
  std::vector<std::pair<std::filesystem::path, std::filesystem::path>> files_;  // staged, target
  std::vector<std::filesystem::path> created_dirs_;                              // parents first
  bool committed_ = false;
};

}  // namespace snow::app
