// Writes the seeds that cannot be checked in as text because our own writers make them: a
// feature cache of tests/fixtures/data/features_tiny.tsv and (with LibTorch) a checkpoint of a
// tiny model, in both of fuzz_checkpoint's input forms.
//   vln_fuzz_make_seeds <features.tsv> <out_dir>
// writes <out_dir>/feature_cache/tiny.cache and <out_dir>/checkpoint/{archive,meta}.bin
#include <filesystem>
#include <iostream>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/data/features.hpp"
#ifdef VLN_FUZZ_WITH_TORCH
#include "vln/train/checkpoint.hpp"
#endif

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: vln_fuzz_make_seeds <features.tsv> <out_dir>\n";
    return 2;
  }
  const fs::path out = argv[2];
  try {
    fs::create_directories(out / "feature_cache");
    auto store = vln::data::FeatureStore::read_tsv(argv[1], /*use_cache=*/false);
    store.write_cache((out / "feature_cache" / "tiny.cache").string());
#ifdef VLN_FUZZ_WITH_TORCH
    fs::create_directories(out / "checkpoint");
    torch::manual_seed(1);  // the same seed bytes on every run (a fixed fuzzing start)
    torch::nn::Linear model(2, 2);
    vln::train::CheckpointState state;
    state.iteration = 3;
    state.trainer = {{"best_sr", 0.25}};
    state.recipe = {{"name", "seed"}};
    const std::string ckpt = (out / "checkpoint" / "model.pt").string();
    vln::train::save_checkpoint(ckpt, {{"model", model.get()}}, {}, state);
    vln::io::write_file_atomic((out / "checkpoint" / "archive.bin").string(),
                               std::string(1, '\0') + vln::io::read_file(ckpt));
    fs::remove(ckpt);
    nlohmann::json meta = {{"format", "vln-checkpoint-2"},
                           {"iteration", state.iteration},
                           {"signature", nlohmann::json::object()},
                           {"trainer", state.trainer},
                           {"recipe", state.recipe}};
    vln::io::write_file_atomic((out / "checkpoint" / "meta.bin").string(),
                               std::string(1, '\1') + meta.dump());
#endif
  } catch (const std::exception& e) {
    std::cerr << "vln_fuzz_make_seeds: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
