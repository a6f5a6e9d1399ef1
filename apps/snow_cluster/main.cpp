// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_cluster: exact, tie-aware HDBSCAN* of every point of one cloud file; writes one label per
// line (input order, -1 = noise) and prints the cluster count and the time on stderr.
#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>

#include <CLI/CLI.hpp>

#include "common/cli.hpp"
#include "common/staged_outputs.hpp"
#include "snow/atomic_file.hpp"
#include "snow/cluster.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"

int main(int argc, char** argv) {
  return snow::app::run_main("snow_cluster", [&]() -> int {
    CLI::App app{"Cluster all points of a cloud (.bin, .pcd.bin, .pcd, .ply, .txt, .xyz) with exact "
                 "tie-aware HDBSCAN*. Writes one integer per line in input order (-1 = noise)."};
    std::string input;
    std::string output;
    std::string selection = "eom";
    snow::HdbscanConfig cfg;
    cfg.compute_probabilities = false;
    std::string probabilities_path;
    app.add_option("INPUT", input, "point cloud file")->required();
    app.add_option("--output", output, "labels file to write (one integer per line)")->required();
    app.add_option("--min-cluster-size", cfg.min_cluster_size, "smallest cluster, points (>= 2)")
        ->required();
    app.add_option("--min-samples", cfg.min_samples,
                   "neighbours defining the core distance, the point itself not counted "
                   "(hdbscan-library convention; sklearn's K is K-1 here)")
        ->required();
    app.add_option("--selection", selection, "cluster selection: eom or leaf")
        ->check(CLI::IsMember({"eom", "leaf"}))
        ->capture_default_str();
    app.add_option("--epsilon", cfg.cluster_selection_epsilon_m,
                   "cluster_selection_epsilon, metres (0 = off)")
        ->capture_default_str();
    app.add_flag("--allow-single-cluster", cfg.allow_single_cluster,
                 "let EOM return all points as one cluster");
    app.add_option("--max-cluster-size", cfg.max_cluster_size,
                   "EOM never selects larger clusters (0 = unlimited)")
        ->capture_default_str();
    app.add_option("--threads", cfg.threads, "worker threads (0 = all cores)")->capture_default_str();
    app.add_option("--probabilities", probabilities_path,
                   "also write the membership probability of each point, one per line");
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }
    cfg.selection = selection == "leaf" ? snow::ClusterSelection::kLeaf : snow::ClusterSelection::kEom;
    cfg.compute_probabilities = !probabilities_path.empty();
    snow::validate(cfg);  // ConfigError names the field

    const snow::CloudReadResult cloud = snow::read_cloud(input);
    if (cloud.dropped_nonfinite != 0) {
      std::cerr << "snow_cluster: warning: " << cloud.dropped_nonfinite
                << " non-finite points were dropped by the reader; the labels cover the "
                << cloud.cloud.size() << " finite points in file order\n";
    }
    const auto t0 = std::chrono::steady_clock::now();
    const snow::HdbscanResult result = snow::cluster_hdbscan(cloud.cloud.xyz, cfg);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    std::string text;
    text.reserve(result.labels.size() * 4);
    for (int label : result.labels) {
      text += std::to_string(label);
      text += '\n';
    }
    std::string probs;
    if (!probabilities_path.empty()) {
      char buf[32];
      for (double p : result.probabilities) {
        std::snprintf(buf, sizeof(buf), "%.6g\n", p);
        probs += buf;
      }
    }
    snow::app::StagedOutputs staged;  // labels and probabilities appear together or not at all
    snow::write_file_atomic(staged.stage(output), text);
    if (!probabilities_path.empty()) snow::write_file_atomic(staged.stage(probabilities_path), probs);
    staged.commit();

    std::size_t noise = 0;
    for (int label : result.labels) noise += label < 0 ? 1U : 0U;
    char line[256];
    std::snprintf(line, sizeof(line),
                  "snow_cluster: %zu points, %zu clusters, %zu noise, %.3f s (tree %.3f, knn %.3f, "
                  "mst %.3f, extract %.3f)\n",
                  result.labels.size(), result.num_clusters, noise, seconds,
                  result.timings.tree_s, result.timings.knn_s, result.timings.mst_s,
                  result.timings.extract_s);
    std::cerr << line;
    return snow::app::kExitOk;
  });
}
