#!/usr/bin/python3
# make_soft_keyframes.py SRC DST [sharp]: the soft-keyframe emulation of issue 19 (docs/localize.md#adaptive-features).
# Soft keyframes (issue 19): every 4th associated pair of the TUM dev frames as a TUM folder
# of its own; each colour image contrast x0.15 around mid-grey, Gaussian blur sigma 2.5, JPEG q95.
import os, shutil, sys
import cv2
src, dst = sys.argv[1], sys.argv[2]
soft = len(sys.argv) < 4 or sys.argv[3] != "sharp"
os.makedirs(dst + "/rgb", exist_ok=True); os.makedirs(dst + "/depth", exist_ok=True)
lines = [l for l in open(src + "/associations.txt") if l.strip() and not l.startswith("#")]
keep = lines[::4]
with open(dst + "/associations.txt", "w") as a, open(dst + "/rgb.txt", "w") as r, open(dst + "/depth.txt", "w") as d:
    for l in keep:
        t_rgb, f_rgb, t_d, f_d = l.split()
        a.write(l if l.endswith("\n") else l + "\n")
        r.write(f"{t_rgb} {f_rgb}\n"); d.write(f"{t_d} {f_d}\n")
        img = cv2.imread(src + "/" + f_rgb, cv2.IMREAD_COLOR)
        if soft:
            f = img.astype("float32") * 0.15 + 128 * 0.85  # convertTo(f, CV_32F, 0.15, 128*0.85)
            f = cv2.GaussianBlur(f, (0, 0), 2.5)
            img = f.round().clip(0, 255).astype("uint8")
        cv2.imwrite(dst + "/" + f_rgb, img, [cv2.IMWRITE_JPEG_QUALITY, 95])
        shutil.copy(src + "/" + f_d, dst + "/" + f_d)
for f in ("groundtruth.txt", "camera.txt"):
    shutil.copy(src + "/" + f, dst + "/" + f)
print(len(keep), "frames ->", dst)
