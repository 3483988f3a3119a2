# Training: recipes (torch-free), checkpoints, environment batches, the Seq2Seq trainer.
vln_add_module(train
  SOURCES recipe.cpp checkpoint.cpp
  PUBLIC_DEPS vln::core vln::models nlohmann_json::nlohmann_json ${TORCH_LIBRARIES})
