// vln_features_load TSV [--no-cache]: one feature-store load as a user's process does it (first
// load = parse + cache write; then the memory-mapped cache), timed, for
// bench/features_real_size.sh. Prints {"seconds", "rows", "dim", "memory_mapped", "sum"}: the
// sum of one value per row, so that every row is touched without reading all of it.
#include <chrono>
#include <cstring>
#include <iostream>

#include "vln/core/error.hpp"
#include "vln/data/features.hpp"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: vln_features_load TSV [--no-cache]\n";
    return 2;
  }
  const bool use_cache = !(argc > 2 && std::strcmp(argv[2], "--no-cache") == 0);
  try {
    const auto start = std::chrono::steady_clock::now();
    auto store = vln::data::FeatureStore::read_tsv(argv[1], use_cache);
    double sum = 0;
    for (std::size_t r = 0; r < store.size(); ++r) sum += store.row(r)[r % 36];
    const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
    std::cout << "{\"seconds\": " << took.count() << ", \"rows\": " << store.size()
              << ", \"dim\": " << store.dim()
              << ", \"memory_mapped\": " << (store.memory_mapped() ? "true" : "false")
              << ", \"sum\": " << sum << "}\n";
  } catch (const vln::DataError& e) {
    std::cerr << "vln_features_load: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
