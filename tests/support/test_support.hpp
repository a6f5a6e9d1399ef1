// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace snow::test {

/// Root of the shared real data: $SNOW_DATA_DIR, else <source>/../shared/data.
std::filesystem::path data_root();
/// Root of the shared reference files: $SNOW_REFERENCE_DIR, else <source>/../shared/reference.
std::filesystem::path reference_root();
/// Folder of built executables (build/bin).
std::filesystem::path bin_dir();
/// Project source folder.
std::filesystem::path source_dir();

/// A fresh empty folder under the system temp dir, removed on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  /// Writes a file below the folder and returns its path.
  std::filesystem::path write(const std::string& relative, const std::string& contents) const;

 private:
  std::filesystem::path path_;
};

/// Result of running a command.
struct CommandResult {
  int exit_code = -1;      ///< exit status, or 128+signal when killed by a signal
  bool signaled = false;   ///< terminated by a signal (a crash)
  bool timed_out = false;  ///< killed because it ran past the timeout (also sets signaled)
  std::string out;         ///< stdout
  std::string err;         ///< stderr
  long max_rss_kib = 0;    ///< peak resident set size of the process (getrusage), KiB
  double wall_s = 0;       ///< wall-clock run time, seconds
};

/// Resource bounds of a `run_tool` child.
struct RunLimits {
  int timeout_s = 300;                ///< SIGKILL after this many seconds (reported as timed_out)
  /// RLIMIT_AS of the child in MiB (0 = unlimited). Not applied in sanitizer builds (ASan and
  /// TSan reserve terabytes of shadow address space); check `max_rss_kib` there instead.
  std::size_t address_space_mib = 0;
  /// When the tests run as root, run the child without root's capabilities (SECBIT_NOROOT; or,
  /// where that cannot be set, as user/group 65534, nobody), so that file permissions apply to it
  /// (root reads a chmod 000 file). No effect for other users.
  bool drop_root = false;
};

/// True when this binary (and so the tools next to it) was built with a sanitizer.
bool sanitized_build();

/// Runs an executable from build/bin with arguments (no shell), capturing its output.
/// `timeout_s` kills it (and reports signaled) when exceeded.
CommandResult run_tool(const std::string& tool, const std::vector<std::string>& args,
                       int timeout_s = 300, const std::string& stdin_data = {});
/// As above, with resource bounds on the child (timeout, address-space limit).
CommandResult run_tool(const std::string& tool, const std::vector<std::string>& args,
                       const RunLimits& limits, const std::string& stdin_data = {});

}  // namespace snow::test

/// Skips the current test when a shared-data file is missing.
#define SNOW_REQUIRE_PATH(p)                                                             \
  do {                                                                                   \
    if (!std::filesystem::exists(p)) GTEST_SKIP() << "shared data not found: " << (p);    \
  } while (false)
