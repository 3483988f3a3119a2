// The translation unit that compiles the precompiled <torch/torch.h> (VLN_PRECOMPILE_TORCH) that
// every target linking LibTorch reuses; as an executable (the PIE variant) it does nothing.
int main() {
  return 0;
}
