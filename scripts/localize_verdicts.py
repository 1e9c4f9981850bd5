#!/usr/bin/env python3
"""localize_verdicts.py MINCONF RUN_PREFIX... : per run (PREFIX.csv from dnd eval pose, PREFIX.jsonl from dnd localize --log),
registered / recall(0.1m,1deg) / wrong(>0.5 m or 5 deg) at confidence MINCONF, and every wrong or refused pose."""
import csv, json, sys
minc = float(sys.argv[1]); tot = [0, 0, 0, 0]; verbose = '-v' in sys.argv
for pre in [a for a in sys.argv[2:] if a != '-v']:
    err = {r['image']: r for r in csv.DictReader(open(pre + '.csv'))}
    n = reg = ok = wrong = 0; lines = []
    for line in open(pre + '.jsonl'):
        j = json.loads(line); n += 1
        name = j['image']; e = err.get(name)
        if not j['registered']:
            lines.append(f"  {name} not registered: {j.get('reason')}"); continue
        t, r = float(e['t_m']), float(e['r_deg'])
        v = j.get('verification', {}); s = v.get('scores', {})
        desc = (f"{t:.2f} m {r:.1f} deg conf {j['confidence']:.2f} inl {j['inliers']}/{j['matches']} "
                f"spread {v.get('spread',0):.2f} comp {v.get('competitor_inliers')}/{v.get('competitor_pose_inliers', v.get('pose_inliers_first'))} {v.get('competitor_distance_m',0):.2f}m "
                f"cov {j.get('translation_sigma_m',0):.3f} render {v.get('render_agreement',-1):.2f} "
                f"as {j['active_search_rounds']} fb {'y' if 'fallback_reason' in j else 'n'}")
        if j['confidence'] < minc:
            lines.append(f"  {name} REFUSED {desc}"); continue
        reg += 1; ok += t <= 0.1 and r <= 1.0
        bad = t > 0.5 or r > 5.0; wrong += bad
        if bad: lines.append(f"  {name} WRONG {desc}")
        elif verbose: lines.append(f"  {name} ok {desc}")
    print(f"{pre}: {reg}/{n} registered, recall {ok/n:.3f}, wrong {wrong}")
    for l in lines: print(l)
    tot = [tot[0]+reg, tot[1]+n, tot[2]+ok, tot[3]+wrong]
print(f"TOTAL: {tot[0]}/{tot[1]} registered, recall {tot[2]/max(1,tot[1]):.3f}, wrong {tot[3]}")
