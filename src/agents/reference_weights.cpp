#include "vln/agents/reference_weights.hpp"

#include "vln/core/error.hpp"
#include "vln/models/seq2seq.hpp"

namespace vln::agents {

using nlohmann::json;

void add_lstm_names(std::vector<ReferenceName>& out, const std::string& ours,
                    const std::string& reference, const std::string& suffix) {
  for (const char* w : {"weight_ih", "weight_hh", "bias_ih", "bias_hh"})
    out.push_back({ours + "." + w, reference + "." + w + suffix});
}

void add_lstm_layer_names(std::vector<ReferenceName>& out, const std::string& ours,
                          const std::string& reference, const std::string& suffix) {
  for (const char* w : {"weight_ih", "weight_hh", "bias_ih", "bias_hh"})
    out.push_back({ours + "." + w + "_l0", reference + "." + w + "_l0" + suffix});
}

void add_linear_names(std::vector<ReferenceName>& out, const std::string& ours,
                      const std::string& reference, bool bias) {
  out.push_back({ours + ".weight", reference + ".weight"});
  if (bias) out.push_back({ours + ".bias", reference + ".bias"});
}

void add_mattersim_encoder_names(std::vector<ReferenceName>& out) {
  out.push_back({"encoder.embedding.weight", "encoder.embedding.weight", true});
  add_lstm_names(out, "encoder.lstm", "encoder.lstm", "_l0");
  add_linear_names(out, "encoder.encoder2decoder", "encoder.encoder2decoder");
}

namespace {
void flatten(const json& value, const char* key, std::vector<double>& out) {
  if (value.is_array()) {
    for (const auto& v : value) flatten(v, key, out);
    return;
  }
  if (!value.is_number())
    throw DataError("--probe-step", "", key,
                    std::string("expected numbers, got ") + value.type_name());
  out.push_back(value.get<double>());
}
}  // namespace

torch::Tensor probe_tensor(const json& inputs, const char* key, torch::ScalarType type) {
  if (!inputs.contains(key)) throw DataError("--probe-step", "", key, "missing");
  const auto& values = inputs[key];
  std::vector<std::int64_t> sizes;
  for (const json* at = &values; at->is_array(); at = &(*at)[0]) {
    sizes.push_back(static_cast<std::int64_t>(at->size()));
    if (at->empty()) break;
  }
  std::vector<double> flat;
  flatten(values, key, flat);
  std::int64_t expected = 1;
  for (auto s : sizes) expected *= s;
  if (static_cast<std::int64_t>(flat.size()) != expected)
    throw DataError("--probe-step", "", key, "expected a rectangular array");
  return torch::tensor(flat, torch::kDouble).reshape(sizes).to(type);
}

namespace {
json nested(const torch::Tensor& t) {
  if (t.dim() == 0) return t.item<double>();
  json out = json::array();
  for (std::int64_t i = 0; i < t.size(0); ++i) out.push_back(nested(t[i]));
  return out;
}
}  // namespace

json probe_logits(const torch::Tensor& logits) {
  return {{"logits", nested(logits.to(torch::kCPU, torch::kDouble).contiguous())}};
}

std::pair<torch::Tensor, torch::Tensor> probe_instructions(
    const json& inputs,
    const std::function<std::vector<std::int64_t>(const std::string&)>& encode) {
  if (!inputs.contains("instruction"))
    return {probe_tensor(inputs, "tokens", torch::kLong),
            probe_tensor(inputs, "lengths", torch::kLong)};
  const auto& texts = inputs["instruction"];
  if (!texts.is_array() || texts.empty())
    throw DataError("--probe-step", "", "instruction", "expected a non-empty list of texts");
  std::vector<std::vector<std::int64_t>> rows;
  for (const auto& text : texts) {
    if (!text.is_string())
      throw DataError("--probe-step", "", "instruction", "expected a list of texts");
    rows.push_back(encode(text.get<std::string>()));
  }
  return models::pad_tokens(rows);
}

}  // namespace vln::agents
