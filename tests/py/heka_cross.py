#!/usr/bin/env python3
"""Cross-read of a Patchmaster bundle by pyheka (PyPI, an independent reader), against what
wormtouch's reader read from it.

    heka_cross.py BUNDLE.dat TREE.json SAMPLES.f64

TREE.json: groups -> series (label, series_resistance_mohm, c_slow_pf, holding_mv) -> sweeps
-> traces (label, unit, points, x_interval_s), as wormtouch read them. SAMPLES.f64: every
sample wormtouch read (float64, little-endian), in group, series, sweep, trace order.

Checks, for every trace: label, unit, point count and sample interval; for every series the
label, the sweep count, the amplifier state (R-series = 1/GSeries, C-slow, V-hold of the
state pyheka reads from the series record) and the .pgf stimulation with the same running
index (its name, and the fixture's channel layout: channel 1 the amplifier's holding channel
with stimulus scaling, channel 2 a DA channel in volts without it); and every sample after
scaling (pyheka: raw * TrDataScaler) within float tolerance. Prints one summary line;
exits 1 naming the first difference.

Run by tests/heka/trn_fixture.rs. Nothing here imports wormtouch code.
"""
import json
import sys

import numpy as np
from pyheka.pyheka import Bundle


def fail(msg):
    print("MISMATCH: " + msg)
    sys.exit(1)


def close(a, b, rel=1e-12):
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= rel * max(abs(a), abs(b)) + 1e-300


def main(bundle_path, tree_path, samples_path):
    expect = json.load(open(tree_path))
    ours = np.fromfile(samples_path, dtype="<f8")
    b = Bundle(bundle_path)
    pul = b.pul
    pgf = b.pgf
    if len(pul) != len(expect["groups"]):
        fail("groups: pyheka %d, wormtouch %d" % (len(pul), len(expect["groups"])))
    pos = 0
    n_traces = 0
    max_diff = 0.0
    exact = True
    running = 0
    for gi, (g, eg) in enumerate(zip(pul, expect["groups"])):
        where = "group %d" % (gi + 1)
        if g.Label != eg["label"]:
            fail("%s: label %r vs %r" % (where, g.Label, eg["label"]))
        if len(g) != len(eg["series"]):
            fail("%s: %d series vs %d" % (where, len(g), len(eg["series"])))
        for si, (s, es) in enumerate(zip(g, eg["series"])):
            where = "group %d series %d" % (gi + 1, si + 1)
            if s.Label != es["label"]:
                fail("%s: label %r vs %r" % (where, s.Label, es["label"]))
            if len(s) != len(es["sweeps"]):
                fail("%s: %d sweeps vs %d" % (where, len(s), len(es["sweeps"])))
            a = s.AmplifierState
            rs = 1e-6 / a.GSeries if a.GSeries > 0 else None
            if not close(rs, es["series_resistance_mohm"]):
                fail("%s: R-series %r vs %r MOhm" % (where, rs, es["series_resistance_mohm"]))
            if not close(a.CSlow * 1e12, es["c_slow_pf"]):
                fail("%s: C-slow %r vs %r pF" % (where, a.CSlow * 1e12, es["c_slow_pf"]))
            if not close(a.VHold * 1e3, es["holding_mv"]):
                fail("%s: V-hold %r vs %r mV" % (where, a.VHold * 1e3, es["holding_mv"]))
            if a.Mode != "VCMode":
                fail("%s: amplifier mode %r" % (where, a.Mode))
            st = pgf[running]
            running += 1
            if st.EntryName != s.Label:
                fail("%s: pgf stimulation %r" % (where, st.EntryName))
            ch = st.children
            if len(ch) != 3:
                fail("%s: pgf has %d channels, the fixture 3" % (where, len(ch)))
            if not (ch[0].StimToDacID["UseStimScale"] and ch[0].AmplMode == "VCMode"
                    and abs(ch[0].Holding + 0.06) < 1e-15):
                fail("%s: pgf channel 1 is not the VC holding channel at -60 mV" % where)
            if ch[1].DacUnit != "V" or ch[1].StimToDacID["UseStimScale"]:
                fail("%s: pgf channel 2 is not a DA channel in V without stimulus scaling" % where)
            for wi, (w, ew) in enumerate(zip(s, es["sweeps"])):
                if len(w) != len(ew["traces"]):
                    fail("%s sweep %d: %d traces vs %d" % (where, wi + 1, len(w), len(ew["traces"])))
                for ti, (t, et) in enumerate(zip(w, ew["traces"])):
                    at = "%s sweep %d trace %d" % (where, wi + 1, ti + 1)
                    for ours_v, theirs, what in [(et["label"], t.Label, "label"), (et["unit"], t.YUnit, "unit"),
                                                 (et["points"], t.DataPoints, "points")]:
                        if ours_v != theirs:
                            fail("%s: %s pyheka %r, wormtouch %r" % (at, what, theirs, ours_v))
                    if not close(t.XInterval, et["x_interval_s"]):
                        fail("%s: interval %r vs %r" % (at, t.XInterval, et["x_interval_s"]))
                    if not close(1e-6 / t.GSeries, es["series_resistance_mohm"]):
                        fail("%s: trace G-series gives %r MOhm" % (at, 1e-6 / t.GSeries))
                    theirs = np.asarray(b.data[gi, si, wi, ti], dtype=np.float64)
                    mine = ours[pos:pos + et["points"]]
                    pos += et["points"]
                    if len(theirs) != len(mine):
                        fail("%s: %d samples vs %d" % (at, len(theirs), len(mine)))
                    d = np.abs(theirs - mine)
                    tol = 1e-12 * max(np.max(np.abs(theirs)), 1e-300)
                    if np.any(d > tol):
                        k = int(np.argmax(d > tol))
                        fail("%s: sample %d pyheka %r, wormtouch %r" % (at, k, theirs[k], mine[k]))
                    max_diff = max(max_diff, float(np.max(d)) if len(d) else 0.0)
                    exact = exact and bool(np.array_equal(theirs, mine))
                    n_traces += 1
    if pos != len(ours):
        fail("wormtouch has %d samples, pyheka's tree %d" % (len(ours), pos))
    if running != len(pgf):
        fail("pgf has %d stimulations for %d series" % (len(pgf), running))
    print("ok: %s (%s, endian %s): groups %d traces %d samples %d max_abs_diff %g exact %s"
          % (bundle_path.split("/")[-1], b.file_format, b.endian, len(pul), n_traces, pos, max_diff, exact))


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
