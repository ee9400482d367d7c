#!/usr/bin/env python3
"""Bus schedules on the simulated RS-485 bus: how the firmware's State replies fare when a
host asks three nodes (GetState each) every cycle

  b2b    the three requests back to back in one write
  fill   in one write, SPACING bytes from one request's delimiter to the next (0x00 idle
         fill, the shared-return-line schedule of docs/protocol.md section 7)
  poll   one request at a time, each reply awaited (what `anat run --shared-bus` does)

It starts build/anat_sim (--plant anat --joints 5 --speed 1 --rt), runs CYCLES cycles of
PERIOD_MS and prints the simulator's reply timing and bus collision lines (and, for poll,
the exchange and cycle times the host saw). Run from firmware/:

  python3 test/bus_schedules.py b2b
  python3 test/bus_schedules.py fill --spacing 36
  python3 test/bus_schedules.py poll --period-ms 3

Only the standard library; the frames are built here (CRC-32C, COBS) as docs/protocol.md
says. Not part of `make check`: it backs the numbers in firmware/README.md.
"""
import argparse
import os
import select
import struct
import subprocess
import sys
import time
import tty


def crc32c(data):
    c = 0xFFFFFFFF
    for b in data:
        c ^= b
        for _ in range(8):
            c = (c >> 1) ^ (0x82F63B78 if c & 1 else 0)
    return c ^ 0xFFFFFFFF


def cobs(raw):
    out, blk = bytearray(), bytearray()
    for b in raw:
        if b == 0:
            out.append(len(blk) + 1)
            out += blk
            blk = bytearray()
        else:
            blk.append(b)
    out.append(len(blk) + 1)
    out += blk
    return bytes(out) + b"\0"


def get_state(addr, seq):
    raw = bytes([addr, 0x07, seq])
    return cobs(raw + struct.pack("<I", crc32c(raw)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=["b2b", "fill", "poll"])
    ap.add_argument("--spacing", type=int, default=36, help="fill: bytes, delimiter to delimiter")
    ap.add_argument("--cycles", type=int, default=300)
    ap.add_argument("--period-ms", type=float, default=2.0)
    ap.add_argument("--sim", default="build/anat_sim")
    a = ap.parse_args()

    sim = subprocess.Popen(
        [a.sim, "--plant", "anat", "--joints", "5", "--speed", "1", "--rt"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    pty = sim.stdout.readline().decode().split()[1]
    fd = os.open(pty, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    time.sleep(0.3)  # the nodes boot (ADC calibration)
    seq, exchanges, cycles, missing = 0, [], [], 0
    t0 = time.monotonic()
    for k in range(a.cycles):
        now = time.monotonic()
        if now < t0 + k * a.period_ms * 1e-3:
            time.sleep(t0 + k * a.period_ms * 1e-3 - now)
        tc = time.monotonic()
        frames = []
        for addr in (1, 2, 3):
            seq = (seq + 1) & 255
            frames.append(get_state(addr, seq))
        if a.mode == "poll":
            for f in frames:
                ts = time.monotonic()
                os.write(fd, b"\0" + f)
                buf = b""
                while True:  # until a whole State (27 bytes with its delimiter) is in
                    r, _, _ = select.select([fd], [], [], 0.005)
                    if not r:
                        missing += 1
                        break
                    buf += os.read(fd, 256)
                    if len(buf.strip(b"\0")) >= 26 and buf.endswith(b"\0"):
                        break
                exchanges.append(time.monotonic() - ts)
            cycles.append(time.monotonic() - tc)
        else:
            out = b"\0" + frames[0]
            for f in frames[1:]:
                if a.mode == "fill":
                    out += b"\0" * max(0, a.spacing - len(f))
                out += f
            os.write(fd, out)
            while select.select([fd], [], [], 0)[0]:
                os.read(fd, 4096)
    time.sleep(0.05)
    os.close(fd)
    sim.send_signal(2)
    report = sim.communicate()[1].decode()
    if exchanges:
        q = lambda v, p: sorted(v)[min(len(v) - 1, int(p * len(v)))] * 1e6
        print(
            f"poll: exchange p50 {q(exchanges, .5):.0f} us, p99 {q(exchanges, .99):.0f} us; "
            f"cycle p50 {q(cycles, .5):.0f} us, p99 {q(cycles, .99):.0f} us; "
            f"{missing} replies missing"
        )
    for line in report.splitlines():
        if "frame starts" in line or "bus:" in line or "real time" in line:
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
