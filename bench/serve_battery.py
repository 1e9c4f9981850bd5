#!/usr/bin/env python3
"""The malformed-request battery (issue 23) against a running `dnd serve`, from outside.

2,000+ malformed requests of the kinds tests/tools/server_battery_test.cc sends (request
lines, headers, query strings and camera ids, bodies, declared sizes, methods), from 4
clients at once, seeded; then 100 slow connections (a header byte every 2 s) while
/v1/health is asked every 100 ms; then valid queries, the raw image and curl's two form
uploads (multipart, form-encoded). The server's RSS is sampled from /proc/PID/status
throughout. Prints one JSON object; exit 0 when every check holds:
  no 5xx but 503, every request answered or closed within 5 s, RSS under --max-rss-mb,
  health within 1 s with the slow connections open, valid queries 200 afterwards, the
  server process alive.
Only the standard library.
  serve_battery.py --port P --pid PID --camera ID --image FRAME.png [--width W --height H]
"""
import argparse
import json
import os
import random
import socket
import struct
import threading
import time
import zlib


def rss_kb(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return -1


def alive(pid):
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    try:  # a zombie (exited, not yet reaped) is not alive
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[1].split()[0] != "Z"
    except OSError:
        return False


def send(port, request, timeout_s=5.0):
    """Sends `request`, half-closes, returns the answer's status: 0 when the server
    closed without one, -1 when nothing came within `timeout_s`, -2 when the connect
    failed."""
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=2.0)
    except OSError:
        return -2
    try:
        s.settimeout(0.5)
        try:
            s.sendall(request)
        except OSError:
            pass  # refused early: the answer may be there
        try:
            s.shutdown(socket.SHUT_WR)
        except OSError:
            pass
        answer = b""
        end = time.monotonic() + timeout_s
        s.settimeout(0.2)
        while time.monotonic() < end and len(answer) < 12:
            try:
                chunk = s.recv(4096)
            except socket.timeout:
                continue
            except OSError:
                break
            if not chunk:
                break
            answer += chunk
        if len(answer) >= 12 and answer.startswith(b"HTTP/1."):
            return int(answer[9:12])
        return 0 if time.monotonic() < end else -1
    finally:
        s.close()


def png(width, height, rgb=(90, 120, 200)):
    raw = b"".join(b"\0" + bytes(rgb) * width for _ in range(height))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def png_size(data):
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return struct.unpack(">II", data[16:24])
    return None


def post(target, body, extra=b"", content_type=b"image/png"):
    return (b"POST " + target + b" HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: " + content_type + b"\r\n" + extra +
            b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n" + body)


def battery(camera, valid, wrong_size):
    rng = random.Random(23)
    rb = lambda n: bytes(rng.getrandbits(8) for _ in range(n))
    q = b"/v1/query?camera=" + camera
    out = []
    lines = [b"GET", b"GET /v1/health", b"GET /v1/health HTTP/9.9", b"GET  /v1/health  HTTP/1.1",
             b"get /v1/health HTTP/1.1", b"GET v1/health HTTP/1.1", b"GET /v1/health HTTP/1.1 extra", b"\x01\x02\x03",
             b"GET /%00 HTTP/1.1", b"GET /v1/health\0 HTTP/1.1", b"GET /" + b"a" * 9000 + b" HTTP/1.1",
             b"HTTP/1.1 200 OK", b"GET http://127.0.0.1/v1/health HTTP/1.1", b"GET * HTTP/1.1",
             b"GET /v1/health?" + b"&" * 5000 + b" HTTP/1.1"]
    for i in range(300):
        if i % 3 == 0:
            out.append(("request line: random bytes", rb(1 + rng.randrange(300))))
        else:
            out.append(("request line", rng.choice(lines) + b"\r\nHost: x\r\n\r\n"))
    headers = [b"NoColonHere\r\n", b": empty name\r\n", b"X-Long: " + b"h" * 9000 + b"\r\n", b"Content-Length: -5\r\n",
               b"Content-Length: 12abc\r\n", b"Content-Length: 99999999999999999999\r\n",
               b"Content-Length: 10\r\nContent-Length: 20\r\n", b"Transfer-Encoding: chunked\r\n",
               b"Transfer-Encoding: gzip, chunked\r\n", b"Content-Encoding: gzip\r\n", b"Content-Encoding: br\r\n",
               b"Expect: 100-continue\r\n", b"Range: bytes=0-1,5-\r\n", b"Connection: upgrade\r\nUpgrade: h2c\r\n",
               b" folded: header\r\n", b"X-Nul: a\0b\r\n", b"Host: \xff\xfe\r\n"]
    for i in range(400):
        if i % 10 == 0:
            extra = b"".join(b"X-Many-%d: 1\r\n" % k for k in range(150))
        elif i % 10 == 1:
            extra = b"X-Huge: " + b"z" * 70000 + b"\r\n"
        else:
            extra = rng.choice(headers)
        body = valid if i % 2 else b""
        out.append(("headers", b"POST " + q + b" HTTP/1.1\r\nHost: x\r\n" + extra + b"\r\n" + body))
    targets = [b"/v1/query", b"/v1/query?", b"/v1/query?camera", b"/v1/query?camera=", b"/v1/query?camera=nope",
               b"/v1/query?camera=%ff%fe", b"/v1/query?camera=%zz", b"/v1/query?camera=%", b"/v1/query?&&&&",
               q + b"&depth=2", q + b"&depth=", q + b"&depth=yes", b"/v1/query?camera=" + b"c" * 4000, q + b"%00",
               b"/v1/query?camera=../../etc/passwd", b"/v1/query?camera=%c3%28", q + b"&camera=other",
               b"/v1/query?=" + camera, b"/v1/query?camera=\xe2\x82", b"/v1/query#camera=" + camera]
    for i in range(400):
        out.append(("query string", post(rng.choice(targets), valid)))
    for i in range(500):
        k = i % 10
        if k == 0:
            body = b""
        elif k == 1:
            body = rb(1 + rng.randrange(2000))
        elif k == 2:
            body = valid[:1 + rng.randrange(len(valid) - 1)]  # truncated
        elif k == 3:
            body = wrong_size
        elif k == 4:
            body = valid[:8]
        elif k == 5:  # IHDR declaring 32768x32767
            body = valid[:16] + bytes([0, 0, 0x80, 0, 0, 0, 0x7f, 0xff]) + valid[24:]
        elif k == 6:
            body = b"\xff\xd8\xff\xe0" + rb(200)
        elif k == 7:
            body = b"BM" + rb(100)
        elif k == 8:
            b = bytearray(valid)
            for _ in range(5):
                b[rng.randrange(len(b))] ^= 1 + rng.randrange(255)
            body = bytes(b)
        else:
            body = b"\0" * 1000
        out.append(("body", post(q, body)))
    for i in range(100):
        length = b"40000000" if i % 2 else str(len(valid) + 1000).encode()
        out.append(("declared size", b"POST " + q + b" HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
                    b"Content-Length: " + length + b"\r\n\r\n" + valid[:len(valid) // 2]))
    methods = [b"PUT", b"DELETE", b"PATCH", b"OPTIONS", b"HEAD", b"TRACE", b"CONNECT", b"PRI", b"GET", b"POST", b"BREW"]
    paths = [q, b"/v1/health", b"/", b"/v1", b"/v2/query", b"/v1/health/../query", b"/../../etc/passwd",
             b"/v1/health?x=1"]
    for i in range(350):
        m, p = rng.choice(methods), rng.choice(paths)
        if (m == b"GET" and p.startswith(b"/v1/health")) or (m == b"POST" and p == paths[0]):
            continue
        body = valid if i % 2 else b""
        out.append(("method", m + b" " + p + b" HTTP/1.1\r\nHost: x\r\nContent-Length: " + str(len(body)).encode() +
                    b"\r\n\r\n" + body))
    # Multipart forms with no usable part, or a broken boundary.
    for i in range(60):
        boundary = b"XyZ%d" % i
        k = i % 3
        if k == 0:
            body = b"--" + boundary + b"\r\nContent-Disposition: form-data; name=\"a\"\r\n\r\nx\r\n--" + boundary + b"--\r\n"
        elif k == 1:
            body = b"--" + boundary + b"\r\nContent-Disposition: form-data; name=\"image\"; filename=\"f.png\"\r\n\r\n" + \
                valid[:len(valid) // 3]  # no closing boundary
        else:
            body = rb(300)
        out.append(("multipart", post(q, body, content_type=b"multipart/form-data; boundary=" + boundary)))
    return out


def http(port, method, target, body=b"", content_type=b"image/png", timeout_s=60.0):
    """A well-formed request; returns (status, body bytes)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
    try:
        head = method + b" " + target + b" HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n"
        if method == b"POST":
            head += b"Content-Type: " + content_type + b"\r\nContent-Length: " + str(len(body)).encode() + b"\r\n"
        s.sendall(head + b"\r\n" + body)
        data = b""
        while True:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        status = int(data[9:12]) if data.startswith(b"HTTP/1.") else 0
        return status, data.partition(b"\r\n\r\n")[2]
    finally:
        s.close()


def multipart(name, filename, data):
    boundary = b"------------------------dndbattery"
    body = (b"--" + boundary + b"\r\nContent-Disposition: form-data; name=\"" + name + b"\"; filename=\"" + filename +
            b"\"\r\nContent-Type: application/octet-stream\r\n\r\n" + data + b"\r\n--" + boundary + b"--\r\n")
    return body, b"multipart/form-data; boundary=" + boundary


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--pid", type=int, required=True, help="the server process (RSS, alive)")
    ap.add_argument("--camera", required=True)
    ap.add_argument("--image", required=True, help="a valid query image (PNG) of the camera")
    ap.add_argument("--max-rss-mb", type=float, default=1024)
    ap.add_argument("--slow", type=int, default=100)
    ap.add_argument("--slow-seconds", type=float, default=8.0)
    args = ap.parse_args()
    valid = open(args.image, "rb").read()
    size = png_size(valid)
    if not size:
        raise SystemExit("serve_battery: --image must be a PNG")
    wrong = png(size[0], size[1] + 1)
    camera = args.camera.encode()

    rss_start = rss_kb(args.pid)
    peak = [rss_start]
    sampling = [True]

    def sample():
        while sampling[0]:
            peak[0] = max(peak[0], rss_kb(args.pid))
            time.sleep(0.1)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()

    requests = battery(camera, valid, wrong)
    statuses = {}  # kind -> status -> count
    bad = []
    lock = threading.Lock()
    cursor = [0]
    t0 = time.monotonic()

    def client():
        while True:
            with lock:
                i = cursor[0]
                cursor[0] += 1
            if i >= len(requests):
                return
            kind, request = requests[i]
            status = send(args.port, request)
            with lock:
                by = statuses.setdefault(kind, {})
                by[status] = by.get(status, 0) + 1
                if (status >= 500 and status != 503) or status < 0:
                    bad.append({"kind": kind, "index": i, "status": status, "request": request[:100].decode("latin-1")})

    clients = [threading.Thread(target=client) for _ in range(4)]
    for c in clients:
        c.start()
    for c in clients:
        c.join()
    battery_s = time.monotonic() - t0
    alive_after_battery = alive(args.pid)

    # Slow connections, health meanwhile.
    slow = []
    for _ in range(args.slow):
        try:
            slow.append(socket.create_connection(("127.0.0.1", args.port), timeout=2.0))
        except OSError:
            pass
    head = b"GET /v1/health HTTP/1.1\r\nHost: x\r\n"
    health = []  # (status, seconds)
    start = time.monotonic()
    k = 0
    last_byte = start - 2
    while time.monotonic() - start < args.slow_seconds:
        if time.monotonic() - last_byte >= 2 and k < len(head):
            for s in slow:
                try:
                    s.send(head[k:k + 1])
                except OSError:
                    pass
            k += 1
            last_byte = time.monotonic()
        h0 = time.monotonic()
        status = send(args.port, b"GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n", 2.0)
        health.append((status, time.monotonic() - h0))
        time.sleep(0.1)
    # The server's own count: the slow connections are still open (not cut early).
    try:
        server_connections = json.loads(http(args.port, b"GET", b"/v1/health", timeout_s=5)[1]).get("connections", -1)
    except (OSError, ValueError):
        server_connections = -1

    # Valid queries afterwards: the raw image, then curl's two form uploads.
    valid_after = []
    target = b"/v1/query?camera=" + camera
    for _ in range(3):
        valid_after.append(http(args.port, b"POST", target, valid)[0])
    form, form_type = multipart(b"image", b"frame.png", valid)
    multipart_status, multipart_body = http(args.port, b"POST", target, form, form_type)
    form_encoded_status = http(args.port, b"POST", target, valid, b"application/x-www-form-urlencoded")[0]
    for s in slow:
        s.close()
    sampling[0] = False
    sampler.join()
    rss_end = rss_kb(args.pid)
    peak[0] = max(peak[0], rss_end)

    sent = sum(n for by in statuses.values() for n in by.values())
    server_5xx = sum(n for by in statuses.values() for st, n in by.items() if st >= 500 and st != 503)
    health_ok = [t for st, t in health if st == 200]
    result = {
        "requests": sent,
        "battery_s": round(battery_s, 1),
        "by_kind": {kind: {str(st): n for st, n in sorted(by.items())} for kind, by in sorted(statuses.items())},
        "answered_5xx_not_503": server_5xx,
        "no_answer_within_5s": sum(n for by in statuses.values() for st, n in by.items() if st < 0),
        "bad_examples": bad[:5],
        "server_alive": alive_after_battery and alive(args.pid),
        "rss_mb": {"start": round(rss_start / 1024, 1), "peak": round(peak[0] / 1024, 1),
                   "end": round(rss_end / 1024, 1)},
        "slow_connections": len(slow),
        "server_connections_during_slow": server_connections,
        "health_during_slow": {"asked": len(health), "ok": len(health_ok),
                               "slowest_ms": round(max((t for _, t in health), default=0) * 1e3, 1)},
        "valid_after": valid_after,
        "multipart_upload": multipart_status,
        "multipart_registered": json.loads(multipart_body or b"{}").get("registered") if multipart_status == 200 else None,
        "form_encoded_upload": form_encoded_status,
    }
    checks = {
        "at_least_2000": sent >= 2000,
        "no_5xx_but_503": server_5xx == 0,
        "all_answered_or_closed": result["no_answer_within_5s"] == 0,
        "alive": result["server_alive"],
        "rss_under_limit": peak[0] < args.max_rss_mb * 1024,
        "health_within_1s": bool(health) and len(health_ok) == len(health) and
                            result["health_during_slow"]["slowest_ms"] < 1000,
        "slow_connections_open": len(slow) == args.slow and server_connections >= args.slow,
        "valid_after_200": valid_after == [200] * 3,
        "forms_200": multipart_status == 200 and form_encoded_status == 200,
    }
    result["checks"] = checks
    result["ok"] = all(checks.values())
    print(json.dumps(result))
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
