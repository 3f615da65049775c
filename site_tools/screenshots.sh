#!/usr/bin/env bash
# Screenshots of the built site (docs/figures/screenshots/): the home page, a concept page with a
# figure and an API page, by headless Chromium at 1280x1600, quantised to 128 colours (octree, which keeps the figures' reds).
# Needs chromium (apt-get install chromium), the docs extra and Pillow (the plot extra).
set -euo pipefail
cd "$(dirname "$0")/.."
site="$(mktemp -d)"
NO_MKDOCS_2_WARNING=1 mkdocs build --strict --quiet -d "$site"
for page in "index.html:home" "concepts/ifem/index.html:concept-ifem" \
            "reference/api/forward/index.html:api-forward"; do
  chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1280,1600 \
    --screenshot="$site/${page#*:}.png" "file://$site/${page%%:*}" 2>/dev/null
  python - "$site/${page#*:}.png" "docs/figures/screenshots/${page#*:}.png" <<'PY'
import sys
from PIL import Image
Image.open(sys.argv[1]).convert("RGB").quantize(colors=128, method=Image.Quantize.FASTOCTREE).save(sys.argv[2], optimize=True)
PY
done
rm -rf "$site"
