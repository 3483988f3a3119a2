// Seq2SeqAgent's reference weights: MatterSim's tasks/R2R EncoderLSTM and AttnDecoderLSTM, saved
// as two state dicts (train.py's _enc_iter_N, _dec_iter_N; reference digest 9).
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/seq2seq/seq2seq_agent.hpp"

namespace vln::agents {

ReferenceLayout Seq2SeqAgent::reference_layout() const {
  ReferenceLayout out;
  out.source = "seq2seq";
  out.parts = {"encoder", "decoder"};
  auto& m = out.names;
  add_mattersim_encoder_names(m);
  m.push_back({"decoder.action_embedding.weight", "decoder.embedding.weight"});
  add_lstm_names(m, "decoder.lstm", "decoder.lstm", "");
  add_linear_names(m, "decoder.attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear_names(m, "decoder.attention.linear_out", "decoder.attention_layer.linear_out", false);
  add_linear_names(m, "decoder.decoder2action", "decoder.decoder2action");
  return out;
}

torch::nn::Module& Seq2SeqAgent::reference_module() {
  return *model_;
}

// One encoder pass and the first decoder step for {"tokens", "lengths"} or {"instruction"},
// "prev_action" [B], "feature" [B, F].
nlohmann::json Seq2SeqAgent::probe(const nlohmann::json& inputs) {
  EvalScope eval_mode(*model_);
  auto [tokens, lengths] =
      probe_instructions(inputs, [this](const std::string& text) { return encode(text); });
  auto encoded = model_->encoder->forward(tokens.to(device_), lengths);
  return probe_logits(model_->decoder
                          ->forward(probe_tensor(inputs, "prev_action", torch::kLong).to(device_),
                                    probe_tensor(inputs, "feature", torch::kFloat).to(device_),
                                    encoded.h0, encoded.c0, encoded)
                          .logits);
}

}  // namespace vln::agents
