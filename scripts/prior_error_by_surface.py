#!/usr/bin/python3
# Where a depth prior's error comes from (docs/mapping.md, "MVS accuracy and completeness"):
# per pixel category (near a GT depth edge, > 5 % behind / in front of the truth, within 5 %)
# and per true surface of scene.json, for the prior `dnd depth --method prior` wrote at the
# GT query poses of a dnd synth dataset. Usage: prior_error_by_surface.py DS PRED
import sys, json, glob, os
import numpy as np, cv2
ds, pred = sys.argv[1], sys.argv[2]
W, H = 320, 240
sc = json.load(open(f'{ds}/scene.json'))
rects = [(p['name'], np.array(p['min']), np.array(p['max'])) for p in sc['planes']]
boxes = [(b['name'], np.array(b['min']), np.array(b['max'])) for b in sc['boxes']]
names = [r[0] for r in rects] + [b[0] for b in boxes]
def nearest(P):
    best = np.full(len(P), np.inf); idx = np.full(len(P), -1)
    for k, (n, lo, hi) in enumerate(rects):
        d = np.linalg.norm(np.maximum(np.maximum(lo - P, P - hi), 0), axis=1)
        m = d < best; best[m] = d[m]; idx[m] = k
    for k, (n, lo, hi) in enumerate(boxes):
        out = np.linalg.norm(np.maximum(np.maximum(lo - P, P - hi), 0), axis=1)
        ins = np.minimum((P - lo).min(1), (hi - P).min(1))
        d = np.where(out > 0, out, ins)
        m = d < best; best[m] = d[m]; idx[m] = len(rects) + k
    return idx, best
cam = [l for l in open(f'{ds}/query_gt/sensors/sensors.txt') if l.startswith('cam0,')][0].split(',')
fx, fy, cx, cy = map(float, cam[6:10])
traj = {}
for l in open(f'{ds}/query_gt/sensors/trajectories.txt'):
    if l.startswith('#'): continue
    t = [x.strip() for x in l.split(',')]
    traj[t[0]] = np.array(list(map(float, t[2:9])))
recs = [[x.strip() for x in l.split(',')] for l in open(f'{ds}/query_gt/sensors/records_depth.txt') if not l.startswith('#')]
def quat(q):
    w, x, y, z = q
    return np.array([[1-2*(y*y+z*z), 2*(x*y-z*w), 2*(x*z+y*w)], [2*(x*y+z*w), 1-2*(x*x+z*z), 2*(y*z-x*w)], [2*(x*z-y*w), 2*(y*z+x*w), 1-2*(x*x+y*y)]])
tot = dict(n=0, s=0.0, npx=0)
cat = {}
surf = {}
for ts, dev, path in recs:
    g = np.fromfile(f'{ds}/query_gt/sensors/records_data/{path}', np.float32).reshape(H, W)
    pf = f'{pred}/sensors/records_data/{path}'
    if not os.path.exists(pf): continue
    p = np.fromfile(pf, np.float32).reshape(H, W)
    mp = f'{ds}/query_gt/masks/{path.replace(".depth", ".png.png")}'
    mask = cv2.imread(mp, -1) if os.path.exists(mp) else np.zeros((H, W), np.uint16)
    v = (g > 0) & (p > 0)
    tot['npx'] += (g > 0).sum()
    rel = np.where(v, np.abs(p - g) / np.maximum(g, 1e-6), 0)
    # depth edges of the GT: a 4-neighbour differs by > 5 %
    lg = np.log(np.maximum(g, 1e-3))
    e = np.zeros_like(g, bool)
    e[:, 1:] |= np.abs(lg[:, 1:] - lg[:, :-1]) > 0.05; e[1:, :] |= np.abs(lg[1:] - lg[:-1]) > 0.05
    e = cv2.dilate(e.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    far = p > g * 1.05; nearer = p < g * 0.95
    person = mask > 0
    for name, m in [('person', person), ('edge', e & ~person), ('behind(>5% far)', far & ~person & ~e), ('floating(>5% near)', nearer & ~person & ~e), ('ok(<=5%)', ~far & ~nearer & ~person & ~e)]:
        mm = v & m
        c = cat.setdefault(name, [0, 0.0]); c[0] += mm.sum(); c[1] += rel[mm].sum()
    tot['n'] += v.sum(); tot['s'] += rel[v].sum()
    # surface of the GT pixel (static only)
    q = traj[ts]; R = quat(q[:4]); t = q[4:]
    ys, xs = np.nonzero(v & ~person)
    Pc = np.stack([(xs - cx) / fx * g[ys, xs], (ys - cy) / fy * g[ys, xs], g[ys, xs]], 1)
    Pw = (Pc - t) @ R  # R^T (Pc - t)
    idx, dist = nearest(Pw)
    for k in np.unique(idx):
        mm = idx == k
        s = surf.setdefault(names[k], [0, 0.0, 0]); s[0] += mm.sum(); s[1] += rel[ys[mm], xs[mm]].sum(); s[2] += (far[ys[mm], xs[mm]]).sum()
print(f"pixels {tot['n']} coverage {tot['n']/tot['npx']:.3f} AbsRel {tot['s']/tot['n']:.4f}")
for k, (n, s) in cat.items():
    print(f"  {k:20s} share {n/tot['n']:.3f}  mean rel {s/max(n,1):.4f}  AbsRel contribution {s/tot['n']:.4f}")
print("  by true surface (top AbsRel contributions):")
for k, (n, s, f) in sorted(surf.items(), key=lambda kv: -kv[1][1])[:10]:
    print(f"  {k:28s} share {n/tot['n']:.3f} mean rel {s/n:.4f} contribution {s/tot['n']:.4f} far>5% {f/n:.2f}")
