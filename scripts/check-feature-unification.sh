#!/usr/bin/env bash
# The deploy build of trainer (`--no-default-features`, no burn) must resolve every shared
# dependency with the features the full workspace build gives it, or CI compiles about 130
# crates twice (once per resolution). workspace-hack/Cargo.toml enables those features; this
# compares the two resolutions and fails naming each crate whose features differ, with the
# full build's features to copy into workspace-hack. Takes about a second (cargo tree only).
set -euo pipefail
cd "$(dirname "$0")/.."
tree() { cargo tree "$@" -e normal,build,dev -f '{p} {f}' --prefix none | sed 's/ (\*)$//; s/ (proc-macro)//' | sort -u; }
full=$(tree --workspace)
deploy=$(tree -p trainer --no-default-features)
# trainer itself differs by design (its `train` feature); everything else must appear alike.
missing=$(comm -13 <(echo "$full") <(echo "$deploy") | grep -v '^trainer v' || true)
if [ -n "$missing" ]; then
  echo "check-feature-unification: the deploy build resolves these with other features than the full build:" >&2
  echo "$missing" | sed 's/^/  deploy: /' >&2
  echo "$missing" | awk '{print $1" "$2}' | while read -r name ver; do
    echo "$full" | grep "^$name $ver" | sed 's/^/  full:   /' >&2
  done
  echo "add the full build's features of these to workspace-hack/Cargo.toml" >&2
  exit 1
fi
echo "check-feature-unification: the deploy build shares every dependency's features with the full build"
