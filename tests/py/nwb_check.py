"""Reads an NWB file `wormtouch export` wrote with pynwb and checks it against what
wormtouch's own readers read from the input (written by tests/nwb.rs).

    nwb_check.py OUT.nwb EXPECT.json SAMPLES.f64

EXPECT.json names every sweep's TimeSeries (docs/nwb.md, "Names"), their rates, starting
times and sample counts, the series (protocol, amplifier state, sweeps), the cells, the
subject and the analysis row counts; SAMPLES.f64 holds every trace's samples (float64,
little-endian) at the offsets EXPECT.json gives, as the input's reader produced them.

Checks, each a failure when it does not hold:
* pynwb's validator reports nothing; nwbinspector reports nothing at CRITICAL or
  BEST_PRACTICE_VIOLATION importance, and no check errors out on the file;
* pynwb reads the file: session start, subject, lab;
* every trace: data x conversion + offset equals the input's samples exactly, the rate and
  starting time are the input's (sweep start + trace t0);
* the calibrated photodiode series (um) equals the photodiode volts through the rig keys
  the file stores (computed here, not by wormtouch);
* the icephys tables: each sequential recording is a series with its protocol, its
  simultaneous recordings are its sweeps in order, each intracellular recording's response
  is the sweep's current (a VoltageClampSeries, or CurrentClampSeries in current clamp) on
  the cell's electrode, its stimulus the piezo command;
* where the input stores integers (Patchmaster int16), the TimeSeries stores that type;
* every sample gap of the input is a row of invalid_times: session start and stop, the
  sweep (its region into the simultaneous recordings), lost samples, start in the sweep;
* the analysis tables have the rows expected and each row's region points at the sweep
  (or series) its cell/series/sweep columns name; predicted mean/SD references resolve.
Prints one summary line; exits 1 with the failures listed.
"""

import json
import math
import sys
import warnings

import numpy as np


def main():
    path, expect_path, samples_path = sys.argv[1:4]
    with open(expect_path) as f:
        expect = json.load(f)
    samples = np.fromfile(samples_path, dtype="<f8")
    failures = []

    def check(ok, what):
        if not ok:
            failures.append(what)
        return ok

    # --- schema and best practice -------------------------------------------------------
    from pynwb import NWBHDF5IO, validate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        errors = validate(path=path)
    check(len(errors) == 0, f"pynwb validator: {errors}")

    from nwbinspector import Importance, inspect_nwbfile

    messages = list(inspect_nwbfile(nwbfile_path=path))
    bad = [
        m
        for m in messages
        if m.importance
        in (Importance.CRITICAL, Importance.BEST_PRACTICE_VIOLATION, Importance.ERROR)
    ]
    for m in bad:
        failures.append(f"nwbinspector {m.importance.name}: {m.check_function_name} at {m.location}: {m.message}")
    suggestions = len(messages) - len(bad)

    io = NWBHDF5IO(path, "r")
    nwb = io.read()

    # --- metadata -----------------------------------------------------------------------
    from datetime import datetime, timezone

    want_start = datetime.fromtimestamp(expect["session_start_unix_s"], tz=timezone.utc)
    # Both sides are rounded to the microsecond (the file's ISO 8601 resolution): ours from
    # unix_s * 1e6, Python's from the float's exact value, so they may differ by one
    # microsecond where the time lies within rounding of a half microsecond.
    check(
        abs((nwb.session_start_time - want_start).total_seconds()) < 1.5e-6,
        f"session_start_time {nwb.session_start_time.isoformat()} != {want_start.isoformat()}",
    )
    subj = nwb.subject
    for key, want in expect["subject"].items():
        got = getattr(subj, key)
        check(got == want, f"subject.{key} {got!r} != {want!r}")
    for key in ("lab", "institution"):
        if expect.get(key) is not None:
            check(getattr(nwb, key) == expect[key], f"{key} {getattr(nwb, key)!r} != {expect[key]!r}")
    import h5py

    with h5py.File(path, "r") as raw:
        metadata = json.loads(raw.attrs["wormtouch_metadata"])

    # --- every trace's samples ----------------------------------------------------------
    n_traces = n_samples = 0
    for key, sweep in expect["sweeps"].items():
        for t in sweep["traces"]:
            group = nwb.acquisition if t["where"] == "acquisition" else nwb.stimulus
            if not check(t["name"] in group, f"sweep {key}: no TimeSeries {t['name']} in {t['where']}"):
                continue
            ts = group[t["name"]]
            data = np.asarray(ts.data[:], dtype="f8") * ts.conversion + ts.offset
            want = samples[t["offset"] : t["offset"] + t["count"]]
            check(ts.unit == t["unit"], f"{t['name']}: unit {ts.unit} != {t['unit']}")
            if t.get("dtype"):
                check(ts.data.dtype == np.dtype(t["dtype"]), f"{t['name']}: stored as {ts.data.dtype}, expected {t['dtype']} (the input's own sample type)")
            check(np.array_equal(data, want), f"{t['name']}: samples differ from the input's (max |d| {np.max(np.abs(data - want)) if data.shape == want.shape else 'shape ' + str(data.shape)})")
            check(ts.rate == t["rate_hz"], f"{t['name']}: rate {ts.rate} != {t['rate_hz']}")
            check(
                abs(ts.starting_time - t["starting_time_s"]) <= 1e-9 * max(1.0, abs(t["starting_time_s"])),
                f"{t['name']}: starting_time {ts.starting_time} != {t['starting_time_s']}",
            )
            check(ts.timestamps is None, f"{t['name']}: timestamps stored beside the rate")
            n_traces += 1
            n_samples += len(want)
            if t.get("photodiode_um"):
                um_name = t["photodiode_um"]
                if check(um_name in nwb.acquisition, f"no calibrated photodiode series {um_name}"):
                    um = nwb.acquisition[um_name]
                    got_um = np.asarray(um.data[:], dtype="f8") * um.conversion * 1e6
                    want_um = photodiode_um(want, ts.rate, metadata)
                    check(um.unit == "meters", f"{um_name}: unit {um.unit}")
                    check(
                        np.allclose(got_um, want_um, rtol=1e-9, atol=1e-9),
                        f"{um_name}: um differ from the volts through the stored calibration "
                        f"(max |d| {np.max(np.abs(got_um - want_um))})",
                    )

    # --- the icephys tables -------------------------------------------------------------
    electrodes = nwb.icephys_electrodes
    for cell in expect["cells"]:
        e = electrodes.get(cell["electrode"])
        if check(e is not None, f"no electrode {cell['electrode']}"):
            check(e.cell_id == cell["cell_id"], f"{cell['electrode']}: cell_id {e.cell_id!r} != {cell['cell_id']!r}")
            check(e.device.name == "amplifier", f"{cell['electrode']}: device {e.device.name}")
    seq = nwb.icephys_sequential_recordings
    sim = nwb.icephys_simultaneous_recordings
    rec = nwb.intracellular_recordings
    check(len(seq) == len(expect["series"]), f"{len(seq)} sequential recordings, expected {len(expect['series'])}")
    sim_sweep = list(sim["sweep"].data[:])
    sim_sweep = [s.decode() if isinstance(s, bytes) else s for s in sim_sweep]
    for i, series in enumerate(expect["series"][: len(seq)]):
        check(seq["stimulus_type"][i] == series["stimulus_type"], f"sequential {i}: stimulus_type {seq['stimulus_type'][i]!r} != {series['stimulus_type']!r}")
        for col, key in (("series_resistance_mohm", "rs_mohm"), ("c_slow_pf", "c_slow_pf"), ("holding_potential_mv", "holding_mv")):
            got, want = seq[col][i], series[key]
            check((want is None and math.isnan(got)) or got == want, f"sequential {i}: {col} {got} != {want}")
        sims = ragged_row(seq["simultaneous_recordings"], i)
        check([sim_sweep[s] for s in sims] == series["sweeps"], f"sequential {i}: sweeps {[sim_sweep[s] for s in sims]} != {series['sweeps']}")
        for s, key in zip(sims, series["sweeps"]):
            rows = ragged_row(sim["recordings"], s)
            if not check(len(rows) == 1, f"sweep {key}: {len(rows)} intracellular recordings"):
                continue
            r = rows[0]
            want = expect["sweeps"][key]
            resp = rec.category_tables["responses"]["response"][r]
            stim = rec.category_tables["stimuli"]["stimulus"][r]
            electrode = rec.category_tables["electrodes"]["electrode"][r]
            check(resp.timeseries.name == want["response"], f"sweep {key}: response {resp.timeseries.name} != {want['response']}")
            check(resp.timeseries.neurodata_type == want["response_type"], f"sweep {key}: response type {resp.timeseries.neurodata_type} != {want['response_type']}")
            check(resp.count == len(resp.timeseries.data), f"sweep {key}: response count {resp.count}")
            check(electrode.name == f"electrode{series['cell']}", f"sweep {key}: electrode {electrode.name}")
            if want["response_type"] != "TimeSeries":
                check(resp.timeseries.electrode.name == electrode.name, f"sweep {key}: response's electrode {resp.timeseries.electrode.name}")
            if want["stimulus"] is None:
                check(stim.idx_start == -1 and stim.count == -1, f"sweep {key}: a stimulus where none was recorded")
            else:
                check(stim.timeseries.name == want["stimulus"], f"sweep {key}: stimulus {stim.timeseries.name} != {want['stimulus']}")

    # --- sample gaps (samples lost inside a sweep) ----------------------------------------
    want_gaps = sorted(expect.get("gaps", []), key=lambda g: g["start_time"])
    gaps = nwb.invalid_times
    if not want_gaps:
        check(gaps is None or len(gaps) == 0, "invalid_times written without gaps")
    elif check(gaps is not None, f"no invalid_times table ({len(want_gaps)} gaps expected)"):
        check(len(gaps) == len(want_gaps), f"invalid_times: {len(gaps)} rows, expected {len(want_gaps)}")
        for k, g in enumerate(want_gaps[: len(gaps)]):
            for col in ("start_time", "stop_time"):
                got = float(gaps[col][k])
                check(abs(got - g[col]) <= 1e-9 * max(1.0, abs(g[col])), f"gap {k}: {col} {got} != {g[col]}")
            check(float(gaps["stop_time"][k]) > float(gaps["start_time"][k]), f"gap {k}: stops before it starts")
            row = int(gaps["simultaneous_recording"].data[k])
            check(sim_sweep[row] == g["sweep"], f"gap {k}: region -> sweep {sim_sweep[row]}, expected {g['sweep']}")
            check(gaps["sweep"][k] == g["sweep"], f"gap {k}: sweep {gaps['sweep'][k]} != {g['sweep']}")
            check(int(gaps["lost_samples"][k]) == g["lost_samples"], f"gap {k}: lost_samples {gaps['lost_samples'][k]} != {g['lost_samples']}")
            check(float(gaps["start_in_sweep_s"][k]) == g["start_in_sweep_s"], f"gap {k}: start_in_sweep_s {gaps['start_in_sweep_s'][k]} != {g['start_in_sweep_s']}")
            check(float(gaps["sample_interval_s"][k]) == g["sample_interval_s"], f"gap {k}: sample_interval_s")

    # --- analyses -----------------------------------------------------------------------
    counts = expect["analyses"]
    tables = {}
    if "icephys" in nwb.processing:
        tables = {name: t for name, t in nwb.processing["icephys"].data_interfaces.items()}
    for table, key, region, target in (
        ("qc_sweeps", "qc_sweeps", "simultaneous_recording", "sweep"),
        ("qc_series", "qc_series", "sequential_recording", "series"),
        ("measured_responses", "measured_responses", "simultaneous_recording", "sweep"),
        ("predicted_currents", "predicted_sweeps", "simultaneous_recording", "sweep"),
    ):
        n = counts[key]
        if n == 0:
            check(table not in tables, f"{table}: written though empty")
            continue
        if not check(table in tables, f"no table {table} ({n} rows expected)"):
            continue
        t = tables[table]
        check(len(t) == n, f"{table}: {len(t)} rows, expected {n}")
        rows = list(t[region].data[:])
        cells, series_no = list(t["cell"].data[:]), list(t["series"].data[:])
        for k, row in enumerate(rows):
            if target == "sweep":
                name = f"{cells[k]}.{series_no[k]}.{t['sweep'].data[k]}"
                check(sim_sweep[row] == name, f"{table} row {k}: region -> sweep {sim_sweep[row]}, columns say {name}")
            else:
                sweeps = expect["series"][row]["sweeps"]
                check(sweeps[0].startswith(f"{cells[k]}.{series_no[k]}."), f"{table} row {k}: region -> series {row} ({sweeps[0]}), columns say {cells[k]}.{series_no[k]}")
        if table == "predicted_currents":
            for k in range(len(t)):
                mean, sd = t["mean"][k], t["sd"][k]
                check(mean.count == len(mean.timeseries.data) == len(sd.timeseries.data), f"predicted row {k}: counts")
                check(mean.timeseries.unit == "amperes" and np.all(np.isfinite(mean.timeseries.data[:])), f"predicted row {k}: mean")
                check(np.all(np.asarray(sd.timeseries.data[:]) >= 0), f"predicted row {k}: negative SD")
            check("prediction_scene" in tables and len(tables["prediction_scene"]) == 1, "no prediction_scene row")
    io.close()

    print(
        f"nwb_check {path}: traces {n_traces} samples {n_samples} equal; series {len(seq)}; "
        f"validator 0 errors; nwbinspector {suggestions} suggestions, {len(bad)} at CRITICAL/"
        f"BEST_PRACTICE_VIOLATION/ERROR; {len(failures)} failures"
    )
    if failures:
        for f in failures[:50]:
            print("FAIL:", f)
        sys.exit(1)


def ragged_row(index, i):
    """Row i of a ragged column, from its VectorIndex (what pynwb returns for it): the
    target's values between the previous end and this one."""
    ends = index.data[:]
    lo = int(ends[i - 1]) if i else 0
    return [int(v) for v in index.target.data[lo : int(ends[i])]]


def photodiode_um(volts, rate_hz, metadata):
    """The probe's axial motion, um, from the photodiode volts and the rig keys."""
    if "rig.photodiode_axial_um_per_volt" in metadata:
        gain = float(metadata["rig.photodiode_axial_um_per_volt"])
        offset = float(metadata["rig.photodiode_offset_v"])
        angle = float(metadata["rig.photodiode_mounting_angle_deg"])
    else:
        # A bare gain, V per um along the probe axis (docs/rig.md).
        gain, offset, angle = 1.0 / float(metadata["rig.photodiode_volts_per_um"]), math.nan, 0.0
    if not math.isfinite(offset):
        # A gain-only calibration is zeroed at the mean of the first 5 ms.
        n = max(1, min(len(volts), int(0.005 / (1.0 / rate_hz))))
        offset = float(np.mean(volts[:n]))
    return (volts - offset) * gain * math.cos(math.radians(angle))


if __name__ == "__main__":
    main()
