#!/usr/bin/env bash
# Renders DIR/report.html (default: a fresh `reproduce --quick`) in headless Chromium
# (Debian's `chromium` package: apt-get install chromium) and fails on any console error,
# a missing table or figure, or a render that does not finish.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-}
if [ -z "$dir" ]; then
  dir=$(mktemp -d)
  cargo run --release --quiet -- reproduce --quick --sensor-seeds 0 --out "$dir" >/dev/null
fi
profile=$(mktemp -d)
flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run
       --disable-background-networking --disable-component-update --disable-sync
       --user-data-dir="$profile" --enable-logging=stderr --v=0)
timeout 120 chromium "${flags[@]}" --dump-dom "file://$(realpath "$dir")/report.html" >"$dir/dom.html" 2>"$dir/chromium.log"
timeout 120 chromium "${flags[@]}" --window-size=1200,2400 --screenshot="$dir/report.png" "file://$(realpath "$dir")/report.html" 2>>"$dir/chromium.log"
if grep -E "CONSOLE|Uncaught|SyntaxError" "$dir/chromium.log"; then
  echo "console errors while rendering $dir/report.html" >&2
  exit 1
fi
for id in table1 table2 overtaking closed-loop fig4a_trajectories fig6a_destinations_learned fig7_irregular_cases fig8_overtaking_learned_snapshots; do
  grep -q "id=\"$id\"" "$dir/dom.html" || { echo "rendered DOM lacks #$id" >&2; exit 1; }
done
svgs=$(grep -o "<svg" "$dir/dom.html" | wc -l)
echo "report rendered: $svgs inline SVG figures, screenshot $dir/report.png"
