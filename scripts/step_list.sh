#!/usr/bin/env bash
# The step order is written twice: in ARCHITECTURE.md (section "## The step…") and in the
# module doc of src/engine/simulation/mod.rs. This check compares the two numbered lists
# item by item and fails with a diff when they differ.
#
# A list item is a line starting with `N. ` (N a number) and the indented lines that
# follow it; a blank or unindented line ends it. ARCHITECTURE.md is read from the heading
# that starts with `## The step` to the next heading; the module doc is the file's leading
# `//!` lines, with the `//!` prefix removed. Whitespace is collapsed before comparing.
#   bash scripts/step_list.sh [ARCHITECTURE.md [src/engine/simulation/mod.rs]]
set -euo pipefail
cd "$(dirname "$0")/.."
arch=${1:-ARCHITECTURE.md}
module=${2:-src/engine/simulation/mod.rs}

# Numbered items of the text on stdin, one per line: "N. text".
items() {
  awk '
    function flush() { if (item != "") print item; item = "" }
    /^[0-9]+\. / { flush(); item = $0; next }
    item != "" && /^[ \t]+[^ \t]/ { item = item " " $0; next }
    { flush() }
    END { flush() }' | sed -E 's/[[:space:]]+/ /g; s/ $//'
}

from_arch=$(awk '
  /^## The step/ { on = 1; next }
  on && /^#/ { exit }
  on { print }' "$arch" | items)
from_module=$(awk '
  /^\/\/!/ { sub(/^\/\/! ?/, ""); print; next }
  { exit }' "$module" | items)

if [ -z "$from_arch" ]; then
  echo "step_list: no numbered list under a heading \"## The step\" in $arch"
  exit 1
fi
if [ -z "$from_module" ]; then
  echo "step_list: no numbered list in the //! module doc of $module"
  exit 1
fi
if [ "$from_arch" != "$from_module" ]; then
  echo "step_list: the step lists differ (- $arch, + $module; one item a line):"
  diff -u --label "$arch" --label "$module" <(echo "$from_arch") <(echo "$from_module") || true
  exit 1
fi
echo "step_list: ok ($(wc -l <<< "$from_arch") items agree)"
