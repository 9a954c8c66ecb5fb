#!/usr/bin/env bash
# Run the loaders' fuzz targets (fuzz/fuzz_targets) for SECONDS each, one after another:
#   scripts/fuzz.sh [SECONDS] [TARGET...]       (default: 60 s, every target)
# libFuzzer without a sanitizer (the code is safe Rust: a finding is a panic, an abort, a
# timeout or a memory blow-up), debug assertions on (integer overflow is a finding). The
# committed seeds (fuzz/corpus/TARGET) are read; what the fuzzer adds goes to fuzz/work/TARGET
# and a crashing input to fuzz/artifacts/TARGET (both ignored by git). Builds with the stable
# toolchain (RUSTC_BOOTSTRAP lets it take libFuzzer's coverage flags) and installs cargo-fuzz
# when missing. IPSO_FUZZ_TARGET_DIR picks the build folder (default fuzz/target).
# Prints one line per target: inputs run, and the corpus size; exits non-zero on a finding.
set -euo pipefail
secs="${1:-60}"
shift || true
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root/fuzz"
all=(policy_dir safetensors zarr_meta maze_layout train_toml methods_toml)
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=("${all[@]}")
if ! command -v cargo-fuzz >/dev/null; then
  echo "installing cargo-fuzz (crates.io)"
  cargo install cargo-fuzz --locked --quiet
fi
export RUSTC_BOOTSTRAP=1
tdir="${IPSO_FUZZ_TARGET_DIR:-$root/fuzz/target}"
build=(--sanitizer none --debug-assertions --target-dir "$tdir")
cargo fuzz build "${build[@]}"
for t in "${targets[@]}"; do
  mkdir -p "work/$t" "artifacts/$t"
  log="work/$t.log"
  if ! cargo fuzz run "${build[@]}" "$t" "work/$t" "corpus/$t" -- \
      -max_total_time="$secs" -timeout=20 -rss_limit_mb=4096 -malloc_limit_mb=4096 \
      -max_len=262144 -print_final_stats=1 >"$log" 2>&1; then
    echo "FINDING in $t (log: fuzz/$log, input under fuzz/artifacts/$t):"
    grep -E "panicked|ERROR|SUMMARY|Test unit written" "$log" | head -20
    exit 1
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  corp=$(ls "work/$t" | wc -l)
  echo "$t: ${runs:-?} inputs in ${secs} s without a finding; corpus $corp files (+$(ls "corpus/$t" | wc -l) seeds)"
done
