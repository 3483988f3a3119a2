# LibTorch networks: Seq2Seq, Speaker-Follower, EnvDrop's listener and the Causal Understanding
# Module.
vln_add_module(models
  SOURCES causal_module.cpp dot_attention.cpp dropout_in_place.cpp lstm_sequence.cpp running_rows.cpp seq2seq.cpp speaker_follower.cpp speaker.cpp envdrop.cpp
          envdrop_speaker.cpp
  PUBLIC_DEPS vln::core ${TORCH_LIBRARIES})
