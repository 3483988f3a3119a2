// SpeakerAgent's reference weights: Speaker-Follower's SpeakerEncoderLSTM and
// SpeakerDecoderLSTM, saved as two state dicts (_enc, _dec snapshots; reference digest 9).
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/speaker_follower/speaker_agent.hpp"

namespace vln::agents {

ReferenceLayout SpeakerAgent::reference_layout() const {
  ReferenceLayout out;
  out.source = "speaker_follower";
  out.parts = {"encoder", "decoder"};
  auto& m = out.names;
  add_linear_names(m, "encoder.visual_attention.linear_in_h",
                   "encoder.visual_attention_layer.linear_in_h");
  add_linear_names(m, "encoder.visual_attention.linear_in_v",
                   "encoder.visual_attention_layer.linear_in_v");
  add_lstm_names(m, "encoder.lstm", "encoder.lstm", "");
  add_linear_names(m, "encoder.encoder2decoder", "encoder.encoder2decoder");
  m.push_back({"decoder.embedding.weight", "decoder.embedding.weight", true});
  add_lstm_names(m, "decoder.lstm", "decoder.lstm", "");
  add_linear_names(m, "decoder.attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear_names(m, "decoder.attention.linear_out", "decoder.attention_layer.linear_out", false);
  m.push_back({"decoder.projection.weight", "decoder.decoder2action.weight", true});
  m.push_back({"decoder.projection.bias", "decoder.decoder2action.bias", true});
  return out;
}

torch::nn::Module& SpeakerAgent::reference_module() {
  return *model_;
}

// The route {"panorama" [B,T,36,E], "actions" [B,T,E], "mask" [B,T]} encoded; then the words
// {"words" [B,L]} read teacher-forced (logits [B,L,vocab]), or with "decode": true the greedy
// instructions from the start token.
nlohmann::json SpeakerAgent::probe(const nlohmann::json& inputs) {
  EvalScope eval_mode(*model_);
  models::RouteInputs route;
  route.panorama = probe_tensor(inputs, "panorama", torch::kFloat).to(device_);
  route.actions = probe_tensor(inputs, "actions", torch::kFloat).to(device_);
  route.mask = probe_tensor(inputs, "mask", torch::kLong).to(torch::kBool).to(device_);
  const auto encoded = model_->encoder->forward(route);
  if (inputs.value("decode", false)) {
    nlohmann::json tokens = nlohmann::json::array();
    for (const auto& ids : greedy(encoded, route.actions.size(0)))
      tokens.push_back(workspace_.tokenizer->tokens(std::vector<int>(ids.begin(), ids.end())));
    return {{"tokens", tokens}};
  }
  return probe_logits(model_->decoder->teacher_forced(
      probe_tensor(inputs, "words", torch::kLong).to(device_), encoded));
}

}  // namespace vln::agents
