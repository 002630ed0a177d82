#!/usr/bin/env python3
"""Opens an rhplan recording in a headless Rerun viewer, waits for it to
load, screenshots it and checks that the map view shows the map (issue 15,
item 3): the shares of the map view's pixels that are the imagery's land
(green), the level set's water (cream) and the teal that the value layers'
colormap covered a multi-tile map with. The criterion is the one of the
test `viewer::a_map_of_many_tiles_shows_its_imagery_and_level_set_in_the_viewer`
(which renders a small map through `rhplan snapshot`); this script is for
large recordings, which `rerun --screenshot-to` shoots before they have
loaded: it screenshots through `rerun.experimental.ViewerClient` after
`--wait` seconds.

Usage: viewer_map_check.py REC.rrd [--rerun PATH] [--port P] [--wait S]
       [--out PNG]
Exit 0 if the map shows, 1 if not, 2 on bad input. Needs rerun-sdk==0.36.3
(which brings numpy and Pillow) and, headless, Mesa's Vulkan.
"""
import argparse
import os
import signal
import subprocess
import sys
import time

import numpy as np
from PIL import Image
from rerun.experimental import ViewerClient

# The map view spans the window's width from below the tab bar to about
# 55 % of its height (rhplan's blueprint).
VIEW_ROWS = (0.07, 0.55)
MIN_GREEN, MIN_CREAM, MAX_TEAL = 0.25, 0.10, 0.05


def shares(png):
    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h = a.shape[0]
    v = a[int(h * VIEW_ROWS[0]):int(h * VIEW_ROWS[1])]
    r, g, b = v[..., 0], v[..., 1], v[..., 2]
    green = ((g > r + 10) & (g > b + 10)).mean()
    cream = ((r > 200) & (g > 200) & (b > 180)).mean()
    teal = ((b > r + 40) & (g > r + 40)).mean()
    return green, cream, teal


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("--rerun", default="rerun")
    ap.add_argument("--port", type=int, default=9871)
    ap.add_argument("--wait", type=float, default=60.0)
    ap.add_argument("--out", default="map_check.png")
    a = ap.parse_args()
    if not os.path.isfile(a.rrd):
        print(f"viewer_map_check: {a.rrd}: no such file", file=sys.stderr)
        return 2
    if os.path.exists(a.out):
        os.remove(a.out)
    viewer = subprocess.Popen(
        [a.rerun, "--headless", "--port", str(a.port), "--window-size", "1600x900", a.rrd],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        time.sleep(a.wait)
        ViewerClient.connect(f"rerun+http://127.0.0.1:{a.port}/proxy").save_screenshot(a.out)
        # The file is written after the call returns.
        for _ in range(120):
            time.sleep(0.5)
            if os.path.exists(a.out) and os.path.getsize(a.out) > 0:
                time.sleep(1)
                break
    finally:
        # The viewer runs in a child of `rerun`: end the whole group.
        os.killpg(viewer.pid, signal.SIGTERM)
        viewer.wait()
    green, cream, teal = shares(a.out)
    ok = green >= MIN_GREEN and cream >= MIN_CREAM and teal <= MAX_TEAL
    print(f"{a.out}: map view green {green:.3f} (>= {MIN_GREEN}), cream {cream:.3f} "
          f"(>= {MIN_CREAM}), teal {teal:.3f} (<= {MAX_TEAL}): "
          + ("the map shows" if ok else "THE MAP DOES NOT SHOW"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
