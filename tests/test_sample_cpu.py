"""heli_sil.ros.common.SampleCpu: CPU per sample, and runs absorbed into the process's."""

from heli_sil.ros import common
from heli_sil.ros.common import SampleCpu

READINGS = [10.0 + 0.002 * k + 0.0001 * k * k for k in range(12)]  # CPU s at each sample


def _clock(monkeypatch):
    readings = iter(READINGS)
    monkeypatch.setattr(common.time, "process_time", lambda: next(readings))


def test_runs_absorbed_are_one_window_ticked_throughout(monkeypatch):
    _clock(monkeypatch)
    process = SampleCpu()
    for samples in (5, 0, 7):  # three runs, one of them stopped before its first sample
        run = SampleCpu()
        for _ in range(samples):
            run.tick()
        process.absorb(run)
    _clock(monkeypatch)
    throughout = SampleCpu()
    for _ in READINGS:
        throughout.tick()
    assert process.samples == throughout.samples == 12
    assert process.per_sample_us() == throughout.per_sample_us() == (
        (READINGS[-1] - READINGS[0]) / 11 * 1e6)
    assert process.line("heli_plant") == throughout.line("heli_plant")


def test_nothing_absorbed_is_nothing_measured():
    empty = SampleCpu()
    empty.absorb(SampleCpu())
    assert empty.samples == 0 and empty.per_sample_us() is None
    assert empty.line("heli_plant") == "cpu per sample: heli_plant nan us over 0 samples"
