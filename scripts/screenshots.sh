#!/usr/bin/env bash
# Renders each figure recording in the real viewer, headless, into
# docs/figures/fig2.png … fig6.png (and docs/rhplan.png from the main run).
# Installs what it needs when missing: rerun-sdk==0.36.3 (+ Pillow, to
# shrink the PNGs) in a venv, and Debian's mesa-vulkan-drivers (software
# Vulkan for the headless viewer).
#
#   scripts/screenshots.sh [FIGURES_DIR]     default: recordings/figures
set -euo pipefail
cd "$(dirname "$0")/.."
FIGS="${1:-recordings/figures}"
VENV="${RHPLAN_VENV:-/tmp/rhplan-ci-venv}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/tmp/rhplan-target}"

if ! "$VENV/bin/rerun" --version 2>/dev/null | grep -q "rerun-cli 0.36.3"; then
    rm -rf "$VENV"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check rerun-sdk==0.36.3
fi
"$VENV/bin/python" -c "import PIL" 2>/dev/null || "$VENV/bin/pip" install --quiet pillow
if ! dpkg -s mesa-vulkan-drivers >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers
fi

cargo build --release --quiet
BIN="$CARGO_TARGET_DIR/release/rhplan"
listing="$("$BIN" figures --out "$FIGS")"
echo "$listing"
mkdir -p docs/figures

shot() { # shot RECORDING OUT.png
    local raw
    raw="$(mktemp --suffix=.png)"
    timeout 120 "$VENV/bin/rerun" --headless --window-size 1600x900 --screenshot-to "$raw" "$1" >/dev/null 2>&1
    # The viewer renders at 2x; 1400 px wide keeps each PNG well under 1 MB.
    "$VENV/bin/python" - "$raw" "$2" <<'PY'
import sys
from PIL import Image
im = Image.open(sys.argv[1]).convert("RGB")
im.resize((1400, round(1400 * im.height / im.width)), Image.LANCZOS).save(sys.argv[2], optimize=True)
PY
    rm -f "$raw"
    echo "$2 ($(du -k "$2" | cut -f1) KB)"
}

for f in fig2 fig3 fig4 fig5 fig6; do
    shot "$FIGS/$f.rrd" "docs/figures/$f.png"
done
# The README's picture: the main run (default policy), stopped just after
# its first level-set update.
step="$("$BIN" run --save "$FIGS/main-full.rrd" | sed -n 's/.*FAIL.* step=\([0-9]*\) attempt=0.*/\1/p' | head -1)"
# --max-steps ends as "interrupted": exit code 130 is expected.
"$BIN" run --max-steps "$((step + 1))" --save "$FIGS/main.rrd" >/dev/null || [ $? -eq 130 ]
shot "$FIGS/main.rrd" docs/rhplan.png
