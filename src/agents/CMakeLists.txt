# Agents: the workspace, environment batches, the Agent interface and its
# implementations (one folder each: rollouts, losses, decoding).
vln_add_module(agents
  SOURCES workspace.cpp agent.cpp causal_stats.cpp speaker_decoding.cpp
          reference_weights.cpp registry.cpp capabilities.cpp decoding.cpp
          seq2seq/seq2seq_agent.cpp seq2seq/seq2seq_reference.cpp
          speaker_follower/follower_agent.cpp speaker_follower/follower_search.cpp
          speaker_follower/speaker_agent.cpp speaker_follower/shared.cpp
          speaker_follower/follower_reference.cpp speaker_follower/speaker_reference.cpp
          envdrop/a2c.cpp envdrop/envdrop_agent.cpp envdrop/envdrop_speaker_agent.cpp
          envdrop/env_dropout.cpp envdrop/envdrop_beam.cpp
          envdrop/envdrop_reference.cpp envdrop/envdrop_speaker_reference.cpp
  PUBLIC_DEPS vln::core vln::data vln::recipe vln::sim vln::eval vln::models nlohmann_json::nlohmann_json
              ${TORCH_LIBRARIES})
