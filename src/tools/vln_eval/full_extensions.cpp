#include "extensions.hpp"

namespace vln::tools {

EvalExtensions full_eval_extensions() {
  EvalExtensions full;
  full.draw = draw_episodes;
#ifdef VLN_HAVE_TRAIN
  full.run_dataset = trained_run_dataset;
  full.decode = decode_trained_run;
  full.describe = describe_trained_run;
#endif
  return full;
}

}  // namespace vln::tools
