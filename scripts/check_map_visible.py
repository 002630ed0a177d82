#!/usr/bin/env python3
"""Renders a recording in the real viewer, headless, and checks that the map
view shows the map: the share of map-coloured pixels in the middle of the
map view must reach --min-share.

  scripts/check_map_visible.py REC.rrd [--rerun rerun] [--min-share 0.9]
                               [--keep shot.png]

The blueprint puts the map view on top, full width, 2.2 of 3.65 row shares
(below the 24-point tab bar). Measured is the box x in [5 %, 75 %] of the
window (left of the viewer's notification toasts at the top right), y in
[15 %, 50 %] (inside the map view's rows, clear of its tab bar), where every
built-in map and a 5000 x 1200 one fill the view: a pixel counts as map when
its brightest channel is at least 60 (the land, the water, the level set;
the empty view is black, the viewer's UI dark gray). A viewer that rejects a
texture leaves the box black but for the arrows and the plans (share < 0.2).

Needs no Python packages: the screenshot (8-bit RGB or RGBA, as the viewer
writes it) is decoded here with zlib.
"""

import argparse
import os
import struct
import subprocess
import sys
import tempfile
import zlib


def read_png(path):
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG")
    pos, idat, w = 8, [], None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 8 or ctype not in (2, 6) or interlace:
                raise ValueError(f"{path}: only 8-bit RGB/RGBA, not interlaced")
            ch = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat.append(body)
    raw = zlib.decompress(b"".join(idat))
    stride = w * ch
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1 : (y + 1) * (stride + 1)])
        if f == 1:
            for i in range(ch, stride):
                line[i] = (line[i] + line[i - ch]) & 255
        elif f == 2:
            for i in range(stride):
                line[i] = (line[i] + prev[i]) & 255
        elif f == 3:
            for i in range(stride):
                left = line[i - ch] if i >= ch else 0
                line[i] = (line[i] + ((left + prev[i]) >> 1)) & 255
        elif f == 4:
            for i in range(stride):
                a = line[i - ch] if i >= ch else 0
                b = prev[i]
                c = prev[i - ch] if i >= ch else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pr = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pr) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, ch, rows


def map_share(path):
    w, h, ch, rows = read_png(path)
    x0, x1 = int(0.05 * w), int(0.75 * w)
    y0, y1 = int(0.15 * h), int(0.50 * h)
    hit = total = 0
    for y in range(y0, y1, 2):
        row = rows[y]
        for x in range(x0, x1, 2):
            p = row[x * ch : x * ch + 3]
            total += 1
            hit += max(p) >= 60
    return hit / total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("--rerun", default="rerun")
    ap.add_argument("--min-share", type=float, default=0.9)
    ap.add_argument("--keep", help="keep the screenshot here")
    a = ap.parse_args()
    shot = a.keep or tempfile.mktemp(suffix=".png")
    try:
        subprocess.run(
            [a.rerun, "--headless", "--port", "0", "--window-size", "1600x900",
             "--screenshot-to", shot, a.rrd],
            check=True, capture_output=True, timeout=180,
        )
        share = map_share(shot)
    finally:
        if not a.keep and os.path.exists(shot):
            os.remove(shot)
    ok = share >= a.min_share
    verdict = "shows the map" if ok else "does NOT show the map"
    print(f"{a.rrd}: {verdict}: {share:.1%} map-coloured pixels in the map view (need {a.min_share:.0%})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
