#!/usr/bin/env bash
# Measures what `supervisor run --foxglove` costs: runs the suspension in
# real time with a bridge, reads the bridge's CPU time (/proc/PID/stat,
# all its threads) for 5 s with no client, then for SECONDS with one
# client subscribed to every channel, and prints the client's messages/s
# and bytes/s and the bridge's CPU use in each window.
# Usage: scripts/foxglove-cost.sh [SECONDS]   (default 10; SUPERVISOR=path
# picks the binary)
set -euo pipefail
secs=${1:-10}
bin=${SUPERVISOR:-$(dirname "$0")/../target/release/supervisor}
name=fgcost-$$
log=$(mktemp)
trap 'rm -f "$log"; "$bin" ctl --name "$name" stop >/dev/null 2>&1 || true' EXIT

"$bin" run --name "$name" --duration $((secs + 20)) --foxglove 127.0.0.1:0 2>"$log" >/dev/null &
for _ in $(seq 300); do
  grep -q 'ws://' "$log" && break
  sleep 0.1
done
addr=$(grep -o 'ws://[^ ]*' "$log" | head -1 | sed 's|ws://||')
pid=$(pgrep -f "supervisor bridge --name $name " | head -1)
echo "bridge pid $pid on $addr"

python3 - "$addr" "$pid" "$secs" <<'PY'
import base64, json, os, socket, struct, sys, time

addr, pid, secs = sys.argv[1], sys.argv[2], float(sys.argv[3])
tick = os.sysconf("SC_CLK_TCK")

def cpu_s():
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / tick  # utime + stime

def window(s):
    c0, t0 = cpu_s(), time.monotonic()
    time.sleep(s)
    return (cpu_s() - c0) / (time.monotonic() - t0)

idle = window(5.0)
host, port = addr.rsplit(":", 1)
s = socket.create_connection((host, int(port)))
key = base64.b64encode(os.urandom(16)).decode()
s.sendall((f"GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\n"
           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
           "Sec-WebSocket-Version: 13\r\n"
           "Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n").encode())
buf = b""
while b"\r\n\r\n" not in buf:
    buf += s.recv(4096)
head, buf = buf.split(b"\r\n\r\n", 1)
assert b" 101 " in head.split(b"\r\n")[0], head

def exact(n):
    global buf
    while len(buf) < n:
        more = s.recv(1 << 16)
        if not more:
            raise EOFError
        buf += more
    out, buf = buf[:n], buf[n:]
    return out

def frame():
    b0, b1 = exact(2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack(">H", exact(2))[0]
    elif n == 127:
        n = struct.unpack(">Q", exact(8))[0]
    return b0 & 0x0F, exact(n)

def send_text(text):
    data, mask = text.encode(), os.urandom(4)
    n = len(data)
    hdr = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
    s.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

json.loads(frame()[1])  # serverInfo
channels = json.loads(frame()[1])["channels"]
send_text(json.dumps({"op": "subscribe",
                      "subscriptions": [{"id": c["id"], "channelId": c["id"]} for c in channels]}))
c0, t0, msgs, size = cpu_s(), time.monotonic(), 0, 0
while time.monotonic() - t0 < secs:
    op, payload = frame()
    if op == 2:
        msgs += 1
        size += len(payload)
dt = time.monotonic() - t0
busy = (cpu_s() - c0) / dt
print(f"{len(channels)} channels; bridge CPU {100 * idle:.2f} % of a core without a client, "
      f"{100 * busy:.2f} % with one client subscribed to all: "
      f"{msgs / dt:.0f} messages/s, {size / dt / 1e3:.0f} kB/s over {dt:.1f} s")
PY
