// EnvDropSpeakerAgent's reference weights: EnvDrop's SpeakerEncoder and SpeakerDecoder, saved
// as one checkpoint {'encoder': {'epoch', 'state_dict', 'optimizer'}, 'decoder': {...}}
// (speaker.py save; reference digest 9).
#include "vln/agents/envdrop/envdrop_speaker_agent.hpp"
#include "vln/agents/eval_scope.hpp"

namespace vln::agents {

ReferenceLayout EnvDropSpeakerAgent::reference_layout() const {
  ReferenceLayout out;
  out.source = "envdrop";
  out.parts = {"encoder", "decoder"};
  out.one_checkpoint = true;
  auto& m = out.names;
  add_lstm_layer_names(m, "encoder.lstm_forward", "encoder.lstm", "");
  add_lstm_layer_names(m, "encoder.lstm_backward", "encoder.lstm", "_reverse");
  add_linear_names(m, "encoder.view_attention.linear_in", "encoder.attention_layer.linear_in",
                   false);
  add_linear_names(m, "encoder.view_attention.linear_out", "encoder.attention_layer.linear_out",
                   false);
  add_lstm_layer_names(m, "encoder.post_lstm_forward", "encoder.post_lstm", "");
  add_lstm_layer_names(m, "encoder.post_lstm_backward", "encoder.post_lstm", "_reverse");
  m.push_back({"decoder.embedding.weight", "decoder.embedding.weight", true});
  add_lstm_layer_names(m, "decoder.lstm", "decoder.lstm", "");
  add_linear_names(m, "decoder.attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear_names(m, "decoder.attention.linear_out", "decoder.attention_layer.linear_out", false);
  m.push_back({"decoder.projection.weight", "decoder.projection.weight", true});
  m.push_back({"decoder.projection.bias", "decoder.projection.bias", true});
  // baseline_projection (Linear, ReLU, Dropout, Linear): saved, never called by forward.
  out.unused = {"decoder.baseline_projection.0.weight", "decoder.baseline_projection.0.bias",
                "decoder.baseline_projection.3.weight", "decoder.baseline_projection.3.bias"};
  return out;
}

torch::nn::Module& EnvDropSpeakerAgent::reference_module() {
  return *model_;
}

nlohmann::json EnvDropSpeakerAgent::probe(const nlohmann::json& inputs) {
  EvalScope eval_mode(*model_);
  models::SpeakerRoute route;
  route.candidates = probe_tensor(inputs, "candidates", torch::kFloat).to(device_);
  route.views = probe_tensor(inputs, "views", torch::kFloat).to(device_);
  route.lengths = probe_tensor(inputs, "lengths", torch::kLong);
  const auto encoded = model_->encoder->forward(route);
  if (inputs.value("decode", false)) {
    nlohmann::json tokens = nlohmann::json::array();
    for (const auto& row : greedy(encoded)) tokens.push_back(instruction_tokens(row));
    return {{"tokens", tokens}};
  }
  return probe_logits(
      model_->decoder->forward(probe_tensor(inputs, "words", torch::kLong).to(device_), encoded)
          .logits);
}

}  // namespace vln::agents
