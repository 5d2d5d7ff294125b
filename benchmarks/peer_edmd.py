#!/usr/bin/env python3
"""Time a checkout of FSmallenburg/EDMD (not part of granmix) for md_bench.py.

Builds its VARIANT (Single, Cell or Multi) with N, the packing fraction and an
fcc start set in a copy of the source under PEER/build/, runs it for about
COLLISIONS collisions and prints collisions per second of wall time between
its first and last progress lines (set-up excluded); "nan" for mixtures
(RATIO != 1: its fcc start has one species).  Usage, with the checkout in PEER:

    python peer_edmd.py PEER VARIANT PARTICLES PACKING RATIO COLLISIONS

and for md_bench.py:
GRANMIX_PEER_EDMD="python benchmarks/peer_edmd.py PEER Single {particles} {packing} {ratio} {collisions}"
"""
import math, os, re, subprocess, sys, time
here = os.path.abspath(sys.argv[1])
variant, n, phi = sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
ratio, coll = float(sys.argv[5]), float(sys.argv[6])
if ratio != 1.0:
    print("nan"); sys.exit(0)
src = {"Single": "Single/mdSingle.c", "Cell": "Cell/mdCell.c", "Multi": "Multi/mdMulti.c"}[variant]
build = os.path.join(here, "build", f"{variant}_{n}_{phi}")
os.makedirs(build, exist_ok=True)
exe = os.path.join(build, "md")
chi = (1 - phi / 2) / (1 - phi) ** 3
nu = 4 * math.sqrt(math.pi) * (6 * phi / math.pi) * chi  # per particle, T = 1
maxtime = 2 * coll / (n * nu)
if not os.path.exists(exe):
    text = open(os.path.join(here, src)).read()
    text = re.sub(r"double maxtime = [^;]*;", "double maxtime = 1e300;", text)
    text = re.sub(r"int initialconfig = [^;]*;", "int initialconfig = 1;", text)
    text = re.sub(r"double packfrac = [^;]*;", f"double packfrac = {phi};", text)
    text = re.sub(r"int N = [^;]*;", f"int N = {n};", text)
    text = re.sub(r"double writeinterval = [^;]*;", "double writeinterval = WRITEINT;", text)
    open(os.path.join(build, "md.c"), "w").write(text)
    hdr = os.path.splitext(os.path.basename(src))[0] + ".h"
    for f in (hdr, "mt19937ar.c"):
        open(os.path.join(build, f), "w").write(open(os.path.join(here, os.path.dirname(src), f)).read())
    subprocess.run(["gcc", "-Ofast", "-funroll-loops", "-march=native", 
                    "-o", exe, os.path.join(build, "md.c"), "-lm", "-w", "-DWRITEINT=0.5"], check=True)
p = subprocess.Popen(["stdbuf", "-oL", exe], stdout=subprocess.PIPE, text=True, cwd=build, bufsize=1)
first = None
target = None
for line in p.stdout:
    m = re.search(r"Simtime: ([0-9.]+), Collisions: (\d+)", line)
    if not m:
        continue
    now = time.perf_counter(); c = int(m.group(2))
    if first is None:
        first = (now, c); target = c + coll
        continue
    if c >= target:
        p.kill(); break
p.wait()
print(f"{(c - first[1]) / (now - first[0]):.1f}")
