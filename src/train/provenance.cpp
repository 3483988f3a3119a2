#include "vln/train/provenance.hpp"

#include <ATen/Version.h>
#include <dlfcn.h>
#include <torch/torch.h>
#include <torch/version.h>

#include <cstdlib>
#include <sstream>

#include "vln/core/revision.hpp"

namespace vln::train {

using nlohmann::json;

std::string git_revision() {
  return source_revision();
}

namespace {

// The vector unit LibTorch's CPU kernels dispatch to (DEFAULT, AVX2, AVX512): results depend on
// it in the last digits, so a rerun elsewhere is compared knowing it. LibTorch 1.13 exports no
// getter, but its configuration report names it.
std::string torch_cpu_capability() {
  std::istringstream config(at::show_config());
  const std::string key = "CPU capability usage:";
  for (std::string line; std::getline(config, line);) {
    auto at = line.find(key);
    if (at == std::string::npos) continue;
    auto value = line.substr(at + key.size());
    value.erase(0, value.find_first_not_of(' '));
    return value;
  }
  return "unknown";
}

// The BLAS LibTorch calls: OpenBLAS names its version, build and kernel core; another library
// (the reference BLAS, MKL) is recorded as unidentified.
json blas_info() {
  using GetText = char* (*)();
  auto config = reinterpret_cast<GetText>(dlsym(RTLD_DEFAULT, "openblas_get_config"));
  auto core = reinterpret_cast<GetText>(dlsym(RTLD_DEFAULT, "openblas_get_corename"));
  if (!config) return {{"library", "not OpenBLAS (openblas_get_config not found)"}};
  return {{"library", "OpenBLAS"},
          {"config", std::string(config())},
          {"core", core ? std::string(core()) : std::string("unknown")}};
}

}  // namespace

json build_info(const recipe::Recipe& recipe) {
  json info;
#if defined(__clang__)
  info["compiler"] = std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  info["compiler"] = std::string("gcc ") + __VERSION__;
#else
  info["compiler"] = "unknown";
#endif
#ifdef VLN_BUILD_TYPE
  info["build_type"] = VLN_BUILD_TYPE;
#else
  info["build_type"] = "unknown";
#endif
  info["torch_version"] = TORCH_VERSION;
  info["torch_cpu_capability"] = torch_cpu_capability();
  const char* requested = std::getenv("ATEN_CPU_CAPABILITY");
  info["aten_cpu_capability_env"] = requested ? json(requested) : json(nullptr);
  info["blas"] = blas_info();
  info["torch_threads"] = torch::get_num_threads();
  info["recipe_threads"] = recipe.threads;
  info["device"] = recipe.device;
  return info;
}

nlohmann::json run_origin(const agents::Workspace& ws, agents::Agent& agent,
                          const std::string& command_line) {
  const recipe::Recipe& recipe = ws.recipe;
  std::int64_t parameters = 0;
  for (const auto& p : agent.parameters()) parameters += p.numel();
  return {{"seed", recipe.seed},
          {"git_revision", git_revision()},
          {"build", build_info(recipe)},
          {"command_line", command_line},
          {"recipe_source", recipe.source},
          {"agent", agent.kind()},
          {"data_dir", ws.data_dir},
          {"connectivity_dir", ws.connectivity_dir},
          {"feature_file", ws.feature_file},
          {"signature", agent.signature()},
          {"parameters", parameters}};
}

}  // namespace vln::train
