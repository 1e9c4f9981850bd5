#!/usr/bin/env python3
"""Bounded concurrent load on a running query service (a `dnd serve`, or HAProxy in front
of replicas: bench/serve_replicas_bench.sh), from outside, standard library only.

--clients threads, each on its own keep-alive connection, send --requests POST
/v1/query?camera=ID[&depth=1] in all, cycling through the query images of a kapture
folder (client c starts at image 4c). Prints one JSON object: requests, seconds,
requests_per_s, latency_ms {p50, p95, max} of the 200s, statuses {code: n}, and
registered. --warmup requests are sent first and not counted.
  replica_load.py --port P --query DATA/query [--host H] [--clients 4] [--requests 80]
                  [--warmup 4] [--depth 1]
"""
import argparse
import http.client
import json
import os
import threading
import time


def query_images(query_dir):
    """(camera id, [image bytes]) of the first camera's records, in order."""
    records = os.path.join(query_dir, "sensors", "records_camera.txt")
    camera, paths = None, []
    with open(records) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            _, sensor, path = [part.strip() for part in line.split(",", 2)]
            camera = camera or sensor
            if sensor == camera:
                paths.append(os.path.join(query_dir, "sensors", "records_data", path))
    if not paths:
        raise SystemExit(f"replica_load: no camera records in {records}")
    images = []
    for p in paths:
        with open(p, "rb") as f:
            images.append(f.read())
    return camera, images


def percentile(values, p):
    if not values:
        return None
    values = sorted(values)
    return values[min(len(values) - 1, int(p * len(values)))]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--query", required=True, help="kapture folder of query images (DATA/query)")
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--requests", type=int, default=80)
    ap.add_argument("--warmup", type=int, default=4)
    ap.add_argument("--depth", type=int, choices=(0, 1), default=1)
    args = ap.parse_args()
    if args.clients < 1 or args.requests < 1 or args.warmup < 0:
        raise SystemExit("replica_load: --clients and --requests must be positive, --warmup >= 0")
    camera, images = query_images(args.query)
    target = f"/v1/query?camera={camera}" + ("&depth=1" if args.depth else "")
    headers = {"Content-Type": "image/png"}

    def post(conn, image):
        conn.request("POST", target, body=image, headers=headers)
        res = conn.getresponse()
        body = res.read()
        return res.status, body

    conn = http.client.HTTPConnection(args.host, args.port, timeout=120)
    for i in range(args.warmup):
        post(conn, images[i % len(images)])
    conn.close()

    lock = threading.Lock()
    next_index = [0]
    results = []  # (status, ms, registered)

    def client(c):
        conn = http.client.HTTPConnection(args.host, args.port, timeout=120)
        k = 0
        while True:
            with lock:
                if next_index[0] >= args.requests:
                    break
                next_index[0] += 1
            image = images[(4 * c + k) % len(images)]
            k += 1
            t0 = time.perf_counter()
            try:
                status, body = post(conn, image)
            except (OSError, http.client.HTTPException):
                status, body = -1, b""
                conn.close()
                conn = http.client.HTTPConnection(args.host, args.port, timeout=120)
            ms = (time.perf_counter() - t0) * 1e3
            registered = False
            if status == 200:
                try:
                    registered = bool(json.loads(body).get("registered"))
                except ValueError:
                    pass
            with lock:
                results.append((status, ms, registered))
        conn.close()

    start = time.perf_counter()
    threads = [threading.Thread(target=client, args=(c,)) for c in range(args.clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seconds = time.perf_counter() - start
    ok_ms = [ms for status, ms, _ in results if status == 200]
    statuses = {}
    for status, _, _ in results:
        statuses[str(status)] = statuses.get(str(status), 0) + 1
    print(json.dumps({
        "requests": len(results), "clients": args.clients, "seconds": round(seconds, 3),
        "requests_per_s": round(len(results) / seconds, 2),
        "latency_ms": {"p50": round(percentile(ok_ms, 0.5), 1), "p95": round(percentile(ok_ms, 0.95), 1),
                       "max": round(max(ok_ms), 1)} if ok_ms else None,
        "statuses": statuses, "registered": sum(1 for _, _, r in results if r),
    }))


if __name__ == "__main__":
    main()
