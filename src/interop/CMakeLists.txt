# Other code bases' files: torch.save checkpoints read as torch.load(weights_only=True) would,
# and the reference code bases' trained weights imported into a vln run (vln_import).
vln_add_module(interop
  SOURCES torch_pickle.cpp reference_import.cpp
  PUBLIC_DEPS vln::core vln::agents vln::train ${TORCH_LIBRARIES})
