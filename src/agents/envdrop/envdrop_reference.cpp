// EnvDropAgent's reference weights: EnvDrop's EncoderLSTM, AttnDecoderLSTM and Critic, saved as
// one checkpoint {'encoder' | 'decoder' | 'critic': {'epoch', 'state_dict', 'optimizer'}}
// (agent.py save; reference digest 9).
#include "vln/agents/envdrop/envdrop_agent.hpp"
#include "vln/agents/eval_scope.hpp"

namespace vln::agents {

ReferenceLayout EnvDropAgent::reference_layout() const {
  ReferenceLayout out;
  out.source = "envdrop";
  out.parts = {"encoder", "decoder", "critic"};
  out.one_checkpoint = true;
  auto& m = out.names;
  m.push_back({"encoder.embedding.weight", "encoder.embedding.weight", true});
  add_lstm_names(m, "encoder.lstm_forward", "encoder.lstm", "_l0");
  add_lstm_names(m, "encoder.lstm_backward", "encoder.lstm", "_l0_reverse");
  add_linear_names(m, "encoder.encoder2decoder", "encoder.encoder2decoder");
  add_linear_names(m, "decoder.action_in", "decoder.embedding.0");  // Sequential(Linear, Tanh)
  add_linear_names(m, "decoder.view_attention.linear_in", "decoder.feat_att_layer.linear_in",
                   false);
  add_lstm_names(m, "decoder.lstm", "decoder.lstm", "");
  add_linear_names(m, "decoder.text_attention.linear_in", "decoder.attention_layer.linear_in",
                   false);
  add_linear_names(m, "decoder.text_attention.linear_out", "decoder.attention_layer.linear_out",
                   false);
  add_linear_names(m, "decoder.candidate_scoring.linear_in",
                   "decoder.candidate_att_layer.linear_in", false);
  add_linear_names(m, "critic.hidden_layer", "critic.state2value.0");  // Linear, ReLU, Dropout
  add_linear_names(m, "critic.value_layer", "critic.state2value.3");
  // The view and candidate attentions return the weighted rows / the scores: their output
  // layers are saved and never used.
  out.unused = {"decoder.feat_att_layer.linear_out.weight",
                "decoder.candidate_att_layer.linear_out.weight"};
  return out;
}

torch::nn::Module& EnvDropAgent::reference_module() {
  return *model_;
}

// The instruction encoded ([BOS] words [EOS]), then the first decoder step for "angle_input"
// [B, 128], "views" [B, 36, R], "candidates" [B, K, R]: logits [B, K].
nlohmann::json EnvDropAgent::probe(const nlohmann::json& inputs) {
  EvalScope eval_mode(*model_);
  auto [tokens, lengths] =
      probe_instructions(inputs, [this](const std::string& text) { return encode(text); });
  auto encoded = model_->encoder->forward(tokens.to(device_), lengths);
  auto candidates = probe_tensor(inputs, "candidates", torch::kFloat).to(device_);
  auto padding = torch::zeros({candidates.size(0), candidates.size(1)},
                              torch::TensorOptions().dtype(torch::kBool).device(device_));
  return probe_logits(model_->decoder
                          ->forward(probe_tensor(inputs, "angle_input", torch::kFloat).to(device_),
                                    probe_tensor(inputs, "views", torch::kFloat).to(device_),
                                    candidates, padding, encoded.h0, encoded.c0, encoded)
                          .logits);
}

}  // namespace vln::agents
