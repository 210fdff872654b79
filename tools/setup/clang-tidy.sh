#!/usr/bin/env bash
# clang-tidy (.clang-tidy) over the firmware's tracked sources (firmware/src/**/*.cc) with the
# build's compile_commands.json, for `make lint`. All 28 files take about 3 min on the loaded
# 2-core development machine (Eigen's headers in every one), so a file is checked again only when
# its result can change: its stamp in BUILD_DIR/clang-tidy/ is named by a hash of the file, every
# tracked header of firmware/src, .clang-tidy, compile_commands.json and the clang-tidy version.
# Usage: tools/setup/clang-tidy.sh [BUILD_DIR]   (default build/firmware; run from the checkout)
set -euo pipefail
build_dir=${1:-build/firmware}
db=$build_dir/compile_commands.json
[[ -f $db ]] || { echo "clang-tidy.sh: no $db: run make build first" >&2; exit 2; }
command -v clang-tidy >/dev/null || { echo "clang-tidy.sh: clang-tidy missing: make setup installs it (tools/setup/debian-packages.txt)" >&2; exit 2; }
stamps=$build_dir/clang-tidy
mkdir -p "$stamps"
common=$( { clang-tidy --version; cat .clang-tidy "$db"; git ls-files -z 'firmware/src/*.h' | xargs -0 cat; } | sha256sum | cut -c1-32)
todo=()
for f in $(git ls-files 'firmware/src/*.cc'); do
  key=$( { echo "$common"; cat "$f"; } | sha256sum | cut -c1-32)
  [[ -e $stamps/$key ]] || todo+=("$f" "$key")
done
(( ${#todo[@]} )) || exit 0
echo "clang-tidy: $(( ${#todo[@]} / 2 )) file(s) of firmware/src changed since their last check"
# one clang-tidy per file, as many at once as there are CPUs; a file's stamp only when it is clean
printf '%s\n' "${todo[@]}" | xargs -n2 -P "$(nproc)" bash -c '
  if out=$(clang-tidy -p "$0" --quiet "$1" 2>&1); then touch "$0/clang-tidy/$2"
  else printf "%s\n" "$out" | grep -v " warnings\? generated\.$" >&2; exit 1; fi' "$build_dir"
