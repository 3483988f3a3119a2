// FollowerAgent's reference weights: Speaker-Follower's EncoderLSTM and panoramic
// AttnDecoderLSTM, saved as two state dicts (_enc, _dec snapshots; reference digest 9: the
// decoder's attentions are text_attention_layer and visual_attention_layer).
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/speaker_follower/follower_agent.hpp"

namespace vln::agents {

ReferenceLayout FollowerAgent::reference_layout() const {
  ReferenceLayout out;
  out.source = "speaker_follower";
  out.parts = {"encoder", "decoder"};
  auto& m = out.names;
  add_mattersim_encoder_names(m);
  add_linear_names(m, "decoder.visual_attention.linear_in_h",
                   "decoder.visual_attention_layer.linear_in_h");
  add_linear_names(m, "decoder.visual_attention.linear_in_v",
                   "decoder.visual_attention_layer.linear_in_v");
  add_lstm_names(m, "decoder.lstm", "decoder.lstm", "");
  add_linear_names(m, "decoder.text_attention.linear_in", "decoder.text_attention_layer.linear_in",
                   false);
  add_linear_names(m, "decoder.text_attention.linear_out",
                   "decoder.text_attention_layer.linear_out", false);
  for (const char* layer : {"linear_in_h", "linear_in_a", "linear_out"})  // EltwiseProdScoring
    add_linear_names(m, std::string("decoder.scoring.") + layer,
                     std::string("decoder.decoder2action.") + layer);
  return out;
}

torch::nn::Module& FollowerAgent::reference_module() {
  return *model_;
}

// The instruction encoded, then the first decoder step for "prev_action" [B, E], "panorama"
// [B, 36, E], "actions" [B, K, E]: logits [B, K].
nlohmann::json FollowerAgent::probe(const nlohmann::json& inputs) {
  EvalScope eval_mode(*model_);
  auto [tokens, lengths] =
      probe_instructions(inputs, [this](const std::string& text) { return encode(text); });
  auto encoded = model_->encoder->forward(tokens.to(device_), lengths);
  auto actions = probe_tensor(inputs, "actions", torch::kFloat).to(device_);
  auto padding = torch::zeros({actions.size(0), actions.size(1)},
                              torch::TensorOptions().dtype(torch::kBool).device(device_));
  return probe_logits(model_->decoder
                          ->forward(probe_tensor(inputs, "prev_action", torch::kFloat).to(device_),
                                    probe_tensor(inputs, "panorama", torch::kFloat).to(device_),
                                    actions, padding, encoded.h0, encoded.c0, encoded)
                          .logits);
}

}  // namespace vln::agents
