// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "support/test_support.hpp"

#include <fcntl.h>
#include <grp.h>
#include <linux/securebits.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <random>
#include <stdexcept>

namespace snow::test {
namespace fs = std::filesystem;

fs::path source_dir() { return SNOW_SOURCE_DIR; }

fs::path data_root() {
  if (const char* env = std::getenv("SNOW_DATA_DIR"); env && *env) return env;
  return source_dir() / ".." / "shared" / "data";
}

fs::path reference_root() {
  if (const char* env = std::getenv("SNOW_REFERENCE_DIR"); env && *env) return env;
  return source_dir() / ".." / "shared" / "reference";
}

fs::path bin_dir() { return SNOW_BIN_DIR; }

TempDir::TempDir() {
  std::random_device rd;
  for (int attempt = 0; attempt < 100; ++attempt) {
    fs::path p = fs::temp_directory_path() / ("snow_test_" + std::to_string(rd()));
    if (fs::create_directory(p)) {
      path_ = p;
      return;
    }
  }
  throw std::runtime_error("cannot create a temporary folder");
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::permissions(path_, fs::perms::owner_all, fs::perm_options::add, ec);
  fs::remove_all(path_, ec);
}

fs::path TempDir::write(const std::string& relative, const std::string& contents) const {
  const fs::path p = path_ / relative;
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary);
  out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
  return p;
}

bool sanitized_build() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  return true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
  return true;
#else
  return false;
#endif
#else
  return false;
#endif
}

CommandResult run_tool(const std::string& tool, const std::vector<std::string>& args, int timeout_s,
                       const std::string& stdin_data) {
  RunLimits limits;
  limits.timeout_s = timeout_s;
  return run_tool(tool, args, limits, stdin_data);
}

CommandResult run_tool(const std::string& tool, const std::vector<std::string>& args,
                       const RunLimits& limits, const std::string& stdin_data) {
  const int timeout_s = limits.timeout_s;
  const bool limit_as = limits.address_space_mib > 0 && !sanitized_build();
  const rlim_t as_bytes = static_cast<rlim_t>(limits.address_space_mib) << 20U;
  const auto started = std::chrono::steady_clock::now();
  const std::string exe = (bin_dir() / tool).string();
  int out_pipe[2];
  int err_pipe[2];
  int in_pipe[2];
  if (pipe(out_pipe) != 0 || pipe(err_pipe) != 0 || pipe(in_pipe) != 0) {
    throw std::runtime_error("pipe failed");
  }
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(in_pipe[0], 0);
    dup2(out_pipe[1], 1);
    dup2(err_pipe[1], 2);
    close(in_pipe[1]);
    close(out_pipe[0]);
    close(err_pipe[0]);
    if (limits.drop_root && geteuid() == 0) {
      // Root without capabilities: SECBIT_NOROOT makes execv grant uid 0 none, so file modes
      // apply (a chmod 000 file is unreadable) while root's own 0700 folders stay reachable (a
      // private ONNX Runtime). Without CAP_SETPCAP to set it, run as nobody instead.
      if (prctl(PR_SET_SECUREBITS, SECBIT_NOROOT | SECBIT_NOROOT_LOCKED, 0, 0, 0) != 0) {
        constexpr uid_t kNobody = 65534;
        if (setgroups(0, nullptr) != 0 || setgid(kNobody) != 0 || setuid(kNobody) != 0) _exit(125);
      }
    }
    if (limit_as) {
      const rlimit rl{as_bytes, as_bytes};
      if (setrlimit(RLIMIT_AS, &rl) != 0) _exit(126);
    }
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(exe.c_str()));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(exe.c_str(), argv.data());
    _exit(127);
  }
  close(in_pipe[0]);
  close(out_pipe[1]);
  close(err_pipe[1]);
  if (!stdin_data.empty()) {
    std::size_t done = 0;
    while (done < stdin_data.size()) {
      const ssize_t n = write(in_pipe[1], stdin_data.data() + done, stdin_data.size() - done);
      if (n <= 0) break;
      done += static_cast<std::size_t>(n);
    }
  }
  close(in_pipe[1]);

  CommandResult r;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  int open_fds = 2;
  bool killed = false;
  char buf[65536];
  while (open_fds > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now())
                          .count();
    if (left <= 0) {
      kill(pid, SIGKILL);
      killed = true;
      break;
    }
    if (poll(fds, 2, static_cast<int>(std::min<long>(left, 1000))) < 0) break;
    for (auto& f : fds) {
      if (f.fd >= 0 && (f.revents & (POLLIN | POLLHUP))) {
        const ssize_t n = read(f.fd, buf, sizeof buf);
        if (n <= 0) {
          close(f.fd);
          f.fd = -1;
          --open_fds;
        } else {
          (&f == &fds[0] ? r.out : r.err).append(buf, static_cast<std::size_t>(n));
        }
      }
    }
  }
  for (auto& f : fds) {
    if (f.fd >= 0) close(f.fd);
  }
  int status = 0;
  rusage usage{};
  wait4(pid, &status, 0, &usage);
  r.max_rss_kib = usage.ru_maxrss;  // Linux: KiB
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  if (WIFEXITED(status)) {
    r.exit_code = WEXITSTATUS(status);
  } else if (WIFSIGNALED(status)) {
    r.signaled = true;
    r.exit_code = 128 + WTERMSIG(status);
  }
  if (killed) {
    r.signaled = true;
    r.timed_out = true;
  }
  return r;
}

}  // namespace snow::test
