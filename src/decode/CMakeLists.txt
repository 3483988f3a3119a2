# Decoding trained runs: routes (greedy, beam, state-factored, through the agent) scored with
# vln::eval, a speaker's instructions scored with BLEU and augmentation files, and pragmatic
# inference (a listener's candidate routes reranked by a speaker).
vln_add_module(decode
  SOURCES decode.cpp speaker_run.cpp pragmatic.cpp
  PUBLIC_DEPS vln::core vln::data vln::eval vln::agents vln::train ${TORCH_LIBRARIES})
