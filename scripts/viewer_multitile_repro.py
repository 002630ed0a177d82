#!/usr/bin/env python3
"""Reproduces, without rhplan, why a map of more than one picture tile shows
a uniform teal rectangle in the Rerun 0.36.3 viewer (issue 15, item 3).

It writes a recording shaped like rhplan's map view: a W x H colour picture
cut into T-pixel PNG tiles (`world/imagery/tile_R_C`, each placed by a
Transform3D translation, the north-west one untransformed) over 512 px
viridis depth images at draw order -1 (the value layers, `world/values`),
the picture at draw order 0, then screenshots it in a headless viewer after
waiting for it to load, and prints the centre pixel of the left part.

Measured on 2026-12-15 (llvmpipe, headless), centre pixel at 30 %, 45 %:
- W, H, T = 1700, 600, 2048 (one tile): the picture is drawn;
- 3400, 1200, 1024 or 2048 (several tiles): teal (40, 120, 142), the depth
  images cover the picture whatever their draw order (-1, -50);
- the same without the depth images: the picture is drawn;
- the same with `world/values` hidden in the blueprint
  (`EntityBehavior(visible=False)`): the picture is drawn.
(Measured outputs: (40, 120, 142) with the values shown, (120, 136, 0)
hidden, (120, 95, 0) for one tile.)

Measured again the same day: it depends on the number of image entities,
not on the map's size or the tiles' kind. 1700 x 600 in 512 px picture
tiles (8 + 8 value tiles) draws; the same with 256 px value tiles (8 + 21)
is teal; so is 3400 x 1200 with raw `Image` picture tiles instead of PNGs,
and with the values as opaque single-channel `Image`s (grey). With the
values as single-channel `Image`s of opacity 0 (`--transparent-values`),
the picture is drawn here, (120, 136, 0), and an overview image under the
tiles stays covered by them; but on rhplan's 50 M-cell map such
transparent value tiles still blanked the level set's tiles where they
had been logged again. rhplan shows the value layers in a view of their
own since ("Values"), and its map view holds none.

Usage: python3 scripts/viewer_multitile_repro.py W H T [--hide-values] [--transparent-values]
(with rerun-sdk==0.36.3; it starts `rerun --headless` on port 9990).
"""
import io
import os
import signal
import subprocess
import sys
import time

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from PIL import Image
from rerun.experimental import ViewerClient


def png(a):
    b = io.BytesIO()
    Image.fromarray(a).save(b, format="PNG")
    return b.getvalue()


def main():
    w, h, t = (int(x) for x in sys.argv[1:4])
    hide = "--hide-values" in sys.argv
    out, shot = "/tmp/multitile_repro.rrd", "/tmp/multitile_repro.png"
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = 120
    img[..., 1] = np.linspace(50, 250, w, dtype=np.uint8)[None, :]
    overrides = {"world/values": rrb.EntityBehavior(visible=False)} if hide else {}
    rr.init("multitile_repro", spawn=False)
    rr.save(out, default_blueprint=rrb.Spatial2DView(
        origin="/", contents=["+ /world/**"], overrides=overrides))
    for ty in range(0, h, t):
        for tx in range(0, w, t):
            p = f"world/imagery/tile_{ty // t}_{tx // t}"
            if (tx, ty) != (0, 0):
                rr.log(p, rr.Transform3D(translation=[tx, ty, 0]), static=True)
            rr.log(p, rr.EncodedImage(contents=png(img[ty:ty + t, tx:tx + t].copy()),
                                      media_type="image/png", draw_order=0.0, opacity=1.0),
                   static=True)
    d = np.full((512, 512), 0.4, np.float32)
    for ty in range(0, h, 512):
        for tx in range(0, w, 512):
            p = f"world/values/u/tile_{ty // 512}_{tx // 512}"
            rr.log(p, rr.Transform3D(translation=[tx, ty, 0]), static=True)
            v = d[:min(512, h - ty), :min(512, w - tx)].copy()
            if "--transparent-values" in sys.argv:
                rr.log(p, rr.Image(v, color_model="L", opacity=0.0, draw_order=-1.0), static=True)
            else:
                rr.log(p, rr.DepthImage(v, meter=1.0, colormap="viridis", depth_range=[0, 1],
                                        draw_order=-1.0), static=True)
    rr.disconnect()
    if os.path.exists(shot):
        os.remove(shot)
    viewer = subprocess.Popen(["rerun", "--headless", "--port", "9990", "--window-size",
                               "1200x600", out], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        time.sleep(15)
        ViewerClient.connect("rerun+http://127.0.0.1:9990/proxy").save_screenshot(shot)
        # The file is written after the call returns.
        for _ in range(60):
            time.sleep(0.5)
            if os.path.exists(shot) and os.path.getsize(shot) > 0:
                time.sleep(1)
                break
    finally:
        # The viewer runs in a child of `rerun`: end the whole group.
        os.killpg(viewer.pid, signal.SIGTERM)
        viewer.wait()
    im = Image.open(shot).convert("RGB")
    print(shot, im.getpixel((int(im.width * 0.3), int(im.height * 0.45))))


if __name__ == "__main__":
    main()
