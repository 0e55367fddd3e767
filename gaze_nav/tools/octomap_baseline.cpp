// OctoMap baseline of gaze-nav-bench: times OcTree::insertPointCloud on recorded stereo clouds.
//
// Built and run by gaze_nav/tools/octomap_baseline.py (g++, linked against the cmeel-octomap wheel).
//
// Usage: octomap_baseline SCANS_FILE RESOLUTION_M MAX_RANGE_M WARMUP, then commands on stdin.
//
// SCANS_FILE (little endian):
//   char[4] "GNPC", uint32 version (1), uint32 n_scans, then per scan:
//   float64[7] sensor pose in the world (tx, ty, tz, qx, qy, qz, qw),
//   uint64 n_points, float32[n_points * 3] points x, y, z [m] in the sensor frame.
//
// One tree (resolution RESOLUTION_M, hit 0.7 / miss 0.4 = the paper's inverse sensor model) receives
// WARMUP untimed insertions, then prints "ready" and serves commands, so the bench can interleave its
// own timings with OctoMap's on one growing tree. Insertions cycle through the scans in order; each
// is insertPointCloud(scan, origin (0,0,0), frame_origin = sensor pose, MAX_RANGE_M, lazy_eval =
// false, discretize = true): the scan is transformed to the world, discretized, ray cast and applied
// (occupied wins), inner nodes updated -- all inside the timed call.
//
// Commands (one per line; each answer ends with a line "ok"):
//   insert N   N timed insertions, one line "insert_ms <ms>" each
//   stats      "points <mean points per timed scan>", "leaf_nodes <n>", "memory_bytes <n>"
//   quit       exit (so does end of input)

#include <octomap/octomap.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <string>
#include <utility>
#include <vector>

namespace {

struct Scan {
  octomap::pose6d pose;
  octomap::Pointcloud cloud;
};

template <typename T>
bool read_value(std::ifstream& in, T* value) {
  in.read(reinterpret_cast<char*>(value), sizeof(T));
  return static_cast<bool>(in);
}

bool read_scans(const std::string& path, std::vector<Scan>* scans, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = "cannot open " + path;
    return false;
  }
  char magic[4];
  std::uint32_t version = 0;
  std::uint32_t n_scans = 0;
  in.read(magic, 4);
  if (!in || std::memcmp(magic, "GNPC", 4) != 0) {
    *error = "not a GNPC scan file: " + path;
    return false;
  }
  if (!read_value(in, &version) || version != 1 || !read_value(in, &n_scans) || n_scans == 0) {
    *error = "unsupported version or no scans in " + path;
    return false;
  }
  for (std::uint32_t s = 0; s < n_scans; ++s) {
    double pose[7];
    std::uint64_t n_points = 0;
    in.read(reinterpret_cast<char*>(pose), sizeof(pose));
    if (!in || !read_value(in, &n_points)) {
      *error = "truncated header of scan " + std::to_string(s);
      return false;
    }
    std::vector<float> xyz(static_cast<std::size_t>(n_points) * 3);
    in.read(reinterpret_cast<char*>(xyz.data()), static_cast<std::streamsize>(xyz.size() * sizeof(float)));
    if (!in) {
      *error = "truncated points of scan " + std::to_string(s);
      return false;
    }
    Scan scan;
    // octomath::Quaternion takes (w, x, y, z).
    scan.pose = octomap::pose6d(octomath::Vector3(pose[0], pose[1], pose[2]),
                                octomath::Quaternion(pose[6], pose[3], pose[4], pose[5]));
    scan.cloud.reserve(n_points);
    for (std::size_t i = 0; i < n_points; ++i) {
      scan.cloud.push_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
    }
    scans->push_back(std::move(scan));
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s SCANS_FILE RESOLUTION_M MAX_RANGE_M WARMUP  (commands on stdin)\n", argv[0]);
    return 2;
  }
  const double resolution = std::atof(argv[2]);
  const double max_range = std::atof(argv[3]);
  const int warmup = std::atoi(argv[4]);
  if (!(resolution > 0.0) || warmup < 0) {
    std::fprintf(stderr, "bad arguments: resolution %g, warmup %d\n", resolution, warmup);
    return 2;
  }
  std::vector<Scan> scans;
  std::string error;
  if (!read_scans(argv[1], &scans, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 3;
  }

  octomap::OcTree tree(resolution);
  tree.setProbHit(0.7);
  tree.setProbMiss(0.4);
  const octomap::point3d origin(0.0f, 0.0f, 0.0f);
  const bool lazy_eval = false;
  const bool discretize = true;
  std::size_t next = 0;  // index of the next insertion (cycles through the scans)
  std::size_t timed = 0;
  std::size_t timed_points = 0;
  auto insert = [&]() {
    const Scan& scan = scans[next % scans.size()];
    ++next;
    const auto start = std::chrono::steady_clock::now();
    tree.insertPointCloud(scan.cloud, origin, scan.pose, max_range, lazy_eval, discretize);
    const auto stop = std::chrono::steady_clock::now();
    return std::make_pair(std::chrono::duration<double, std::milli>(stop - start).count(), scan.cloud.size());
  };
  for (int i = 0; i < warmup; ++i) {
    insert();
  }
  std::printf("ready\n");
  std::fflush(stdout);
  std::string command;
  while (std::cin >> command) {
    if (command == "insert") {
      long count = 0;
      std::cin >> count;
      for (long i = 0; i < count; ++i) {
        const auto [ms, points] = insert();
        ++timed;
        timed_points += points;
        std::printf("insert_ms %.6f\n", ms);
      }
    } else if (command == "stats") {
      std::printf("points %.1f\n", timed ? static_cast<double>(timed_points) / timed : 0.0);
      std::printf("leaf_nodes %zu\n", tree.getNumLeafNodes());
      std::printf("memory_bytes %zu\n", tree.memoryUsage());
    } else if (command == "quit") {
      break;
    } else {
      std::printf("error unknown command %s\n", command.c_str());
    }
    std::printf("ok\n");
    std::fflush(stdout);
  }
  return 0;
}
