#!/usr/bin/env bash
# vln set-up: install every Debian package the project needs, configure, build, then run one job.
#
#   bash scripts/setup.sh --quickstart   install, build, build the synthetic world, run the quick
#                                        with/without study (vln_study: the quick recipes without
#                                        and with the Causal Understanding Module), print its
#                                        val_unseen tables and write its HTML report
#   bash scripts/setup.sh --test         install, build, run the whole test suite (unit, integration,
#                                        r2r), then one clang ASan+UBSan build for the sanitizer job
#                                        (the modules without LibTorch and their unit tests) and the
#                                        fuzz step (libFuzzer, every parser: its seeds, every
#                                        regression input, a fixed number of mutations from a fixed
#                                        seed - the same verdict on every run)
#   bash scripts/setup.sh                install and build only
#
# Non-interactive and idempotent; run as root (or with sudo) on Debian 12. Environment:
#   VLN_BUILD_DIR (default build), VLN_JOBS (default nproc), VLN_SKIP_INSTALL=1 to skip apt,
#   VLN_FUZZ_RUNS (default 1: scales each fuzz target's mutation count in --test; open-ended
#   fuzzing is bash fuzz/explore.sh <build>-sanitize), VLN_PYTHON_SITE (where the
#   vln.pth that makes `import MatterSim, vln` work goes; default: Debian's site directory for local
#   additions, /usr/local/lib/python3.X/dist-packages, as root, else the user's site directory).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
mode="${1:-build}"
build_dir="${VLN_BUILD_DIR:-build}"
jobs="${VLN_JOBS:-$(nproc)}"

packages=(
  build-essential cmake ninja-build pkg-config git
  clang lld                                # the builds: clang + lld with a precompiled LibTorch header
  libtorch-dev libgloo-dev libopenblas-dev            # OpenBLAS: without it LibTorch uses the reference BLAS (~20x slower)
  libembree-dev libopencv-dev nlohmann-json3-dev
  libsentencepiece-dev libboost-graph-dev libcli11-dev libxxhash-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libfuzzer-14-dev libclang-rt-14-dev      # the fuzz step of --test (libFuzzer, ASan, UBSan)
  python3-nltk                            # test_eval_bleu_r2r: our BLEU against NLTK's corpus_bleu
  pybind11-dev python3-dev python3-numpy  # src/python: the MatterSim and vln Python modules
  python3-torch                           # python_reference_import: torch.save'd reference state dicts (same version as LibTorch)
  chromium                                # test_study_cli: the study report opened in a headless browser
)

install_packages() {
  if [ "${VLN_SKIP_INSTALL:-0}" = 1 ]; then return; fi
  local missing=()
  for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -eq 0 ]; then
    echo "[setup] all ${#packages[@]} packages already installed"
    return
  fi
  local sudo=""
  if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
  echo "[setup] installing: ${missing[*]}"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

# configure <dir> <build type> [cmake options...]: clang and lld. With one precompiled
# <torch/torch.h> (VLN_PRECOMPILE_TORCH) clang builds the tree 2.5x faster than g++ on this
# project's 2-core machine; both compilers give byte-identical worlds and training logs.
configure() {
  local dir="$1" type="$2"
  shift 2
  # CMake cannot switch the compiler of a configured directory: one of another compiler
  # starts afresh.
  if [ -f "$dir/CMakeCache.txt" ] && ! grep -q '^CMAKE_CXX_COMPILER:[A-Z]*=.*clang++' "$dir/CMakeCache.txt"; then
    rm -rf "$dir/CMakeCache.txt" "$dir/CMakeFiles"
  fi
  CC=clang CXX=clang++ cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE="$type" \
    -DCMAKE_EXE_LINKER_FLAGS=-fuse-ld=lld -DCMAKE_SHARED_LINKER_FLAGS=-fuse-ld=lld \
    -DCMAKE_MODULE_LINKER_FLAGS=-fuse-ld=lld "$@"
}

build() {
  configure "$build_dir" Release
  cmake --build "$build_dir" -j "$jobs"
  install_python_path
}

# `import MatterSim` / `import vln` for Debian's python3: a vln.pth naming <build>/python (a
# rebuild is picked up at once; delete the file to undo; `cmake --install` copies instead).
install_python_path() {
  local python=/usr/bin/python3 modules
  modules="$(cd "$build_dir" && pwd)/python"
  if [ ! -x "$python" ] || [ ! -d "$modules" ]; then return; fi
  local site="${VLN_PYTHON_SITE:-}"
  if [ -z "$site" ]; then
    if [ "$(id -u)" = 0 ]; then
      site="$("$python" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')"
    else
      site="$("$python" -m site --user-site)"
    fi
  fi
  mkdir -p "$site"
  echo "$modules" > "$site/vln.pth"
  echo "[setup] python: $site/vln.pth -> $modules (import MatterSim, vln)"
}

run_tests() {
  # Unit, integration and r2r tests (r2r skip visibly when ../shared/data is absent).
  (cd "$build_dir" && ctest --output-on-failure -j "$jobs" --timeout 900)
  sanitized_tests_and_fuzzing
}

# One clang build with AddressSanitizer + UBSan serves both the sanitizer job - every module
# that does not link LibTorch, the world builder and its Embree ray caster included, with their
# unit tests - and the fuzz step: every parser's libFuzzer target (those of LibTorch formats built
# from their parser's own source) replays its seeds and regression inputs, then mutates a fixed
# number of inputs from a fixed seed; any crash, leak, UB, timeout or out-of-memory fails.
sanitized_tests_and_fuzzing() {
  local dir="${build_dir}-sanitize"
  configure "$dir" RelWithDebInfo -DVLN_WITH_TORCH=OFF -DVLN_WITH_EMBREE=ON \
    -DVLN_BUILD_BENCH=OFF -DVLN_BUILD_TOOLS=OFF -DVLN_SANITIZE=address,undefined -DVLN_FUZZ=ON
  cmake --build "$dir" -j "$jobs"
  (cd "$dir" && ASAN_OPTIONS=detect_leaks=0 UBSAN_OPTIONS=print_stacktrace=1 \
    ctest --output-on-failure -j "$jobs" -L unit --timeout 900)
  bash fuzz/run.sh "$dir" "$jobs"
}

quickstart() {
  local bin="$build_dir/bin"
  local world="data/synthetic_small"
  "$bin/vln_world" build --preset small --seed 1 --out "$world" --force
  # The with/without comparison is a study (docs/study.md): the quick recipes without and with
  # the module, trained two at a time, decoded greedily and (followers) with pragmatic inference
  # by the speaker trained the same way; a rerun reuses every run of the same commit and world.
  # The Seq2Seq pair differs only by the causal loss: both decode through the same learned
  # projection g_t (causal.attach visual_projection); seq2seq is the reference architecture.
  local study="studies/quickstart"
  "$bin/vln_study" run eval/study/plans/quickstart.json --study "$study"
  "$bin/vln_study" report "$study" --resamples 1000
  local agents="runs/quickstart_agents"
  mkdir -p "$agents"
  for agent in shortest random stop teacher; do
    "$bin/vln_eval" --agent "$agent" --seed 1 --split val_unseen --data "$world" \
      --out "$agents/agent_${agent}_val_unseen.json" > /dev/null
  done
  "$bin/vln_eval" --agent teacher --action-space panoramic --split val_unseen --data "$world" \
    --out "$agents/agent_teacher_panoramic_val_unseen.json" > /dev/null
  echo
  "$bin/vln_compare" --data "$world" --splits val_unseen --metrics ne,osr,sr,spl,tl,ndtw \
    --title "Reference agents, val_unseen, synthetic small world" \
    --row "Shortest=$agents/agent_shortest_{split}.json" \
    --row "Random=$agents/agent_random_{split}.json" \
    --row "Stop=$agents/agent_stop_{split}.json" \
    --row "Teacher (low-level, 20 actions)=$agents/agent_teacher_{split}.json" \
    --row "Teacher (panoramic, EnvDrop candidates)=$agents/agent_teacher_panoramic_{split}.json"
  echo
  cat "$study/report/tables.md"
  echo "pragmatic vs greedy at these budgets: eval/quickstart_pragmatic/README.md measured pragmatic"
  echo "        below greedy (23.7 vs 28.3 SR, 4cfe135): the quick follower's beam ranks short routes"
  echo "        first and the quick speaker only matches greedy"
  echo "report: $study/report/index.html (tables, per-seed values, training curves with and"
  echo "        without, episodes side by side); each run's curves.png in $study/runs/<arm>/s1/"
}

# Sourced (tests/python/test_setup_pth.py), it only defines the functions above.
if (return 0 2>/dev/null); then return 0; fi
install_packages
build
case "$mode" in
  --test) run_tests ;;
  --quickstart) quickstart ;;
  build) ;;
  *) echo "usage: bash scripts/setup.sh [--test|--quickstart]" >&2; exit 2 ;;
esac
