"""Long runs stream their reference in blocks: the same result as one precomputed block, and
memory that does not grow with the run beyond its log."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from biofish_pin.control import TDEController
from biofish_pin.sim.backends import compiled
from biofish_pin.sim.backends.compiled import BatchMember, runs, simulate_batch
from biofish_pin.tasks.paper.scenario import PaperScenario, build

pytestmark = pytest.mark.skipif(not compiled.available(), reason="compiled core not built")


@pytest.fixture(scope="module")
def setup():
    return build(PaperScenario(duration=2.0))


def _close(a, b):
    for name in ("q", "v", "tau", "q_ref", "error"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-10, err_msg=name)


def _streamed(monkeypatch, fn, block=333):
    whole = fn()
    monkeypatch.setattr(runs, "REFERENCE_BLOCK", block)
    return whole, fn()


def test_a_streamed_reference_gives_the_whole_loop(setup, monkeypatch):
    sim = setup.simulator("tde", backend="compiled", log_every=7)
    whole, streamed = _streamed(monkeypatch, lambda: sim.run(setup.q0, setup.v0, 2.0))
    _close(whole, streamed)
    assert whole.info["backend"] == streamed.info["backend"] == "compiled"


def test_a_streamed_reference_under_a_python_law(setup, monkeypatch):
    class MyTDE(TDEController):  # a subclass: the law runs in Python over the compiled plant
        pass

    law = setup.controller("tde")
    law.__class__ = MyTDE
    sim = setup.simulator(law, backend="compiled", log_every=3)
    whole, streamed = _streamed(monkeypatch, lambda: sim.run(setup.q0, setup.v0, 2.0))
    assert streamed.info["backend"] == "compiled+python-controller"
    _close(whole, streamed)


def test_a_streamed_batch(setup, monkeypatch):
    sim = setup.simulator("tde", backend="compiled", log_every=4)
    members = [
        BatchMember(setup.q0, setup.v0),
        BatchMember(setup.q0, setup.v0, disturbance_scale=3.0),
    ]
    whole, streamed = _streamed(monkeypatch, lambda: simulate_batch(sim, members, 2.0))
    for i in range(2):
        _close(whole[i], streamed[i])
        assert whole.status[i] == streamed.status[i]


def test_a_broken_stream_fails_the_twin_test(setup, monkeypatch):
    """The equality above can fail: a stream whose later blocks are off by a millimetre."""
    sim = setup.simulator("tde", backend="compiled", log_every=7)
    whole = sim.run(setup.q0, setup.v0, 2.0)
    monkeypatch.setattr(runs, "REFERENCE_BLOCK", 333)
    real = runs.ReferenceStream.segment

    def shifted(self, p0, q, v):
        qr, vr, ar = real(self, p0, q, v)
        return (qr + 1e-3 if p0 else qr), vr, ar

    monkeypatch.setattr(runs.ReferenceStream, "segment", shifted)
    with pytest.raises(AssertionError):
        _close(whole, sim.run(setup.q0, setup.v0, 2.0))


def test_memory_of_a_long_run_is_its_log(setup, monkeypatch):
    """Decimated 20 s run: what it allocates stays near its (tiny) log, not 3·nv floats per
    control step of reference (3.8 MB), with the reference streamed in blocks of 1000."""
    monkeypatch.setattr(runs, "REFERENCE_BLOCK", 1000)
    sim = setup.simulator("tde", backend="compiled", log_every=1000)
    sim.run(setup.q0, setup.v0, 0.5)  # warm caches
    tracemalloc.start()
    try:
        sim.run(setup.q0, setup.v0, 20.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1.5e6, peak
    monkeypatch.setattr(runs, "REFERENCE_BLOCK", 1 << 16)
    tracemalloc.start()
    try:
        sim.run(setup.q0, setup.v0, 20.0)  # one precomputed block: 20001 steps of reference
        _, whole = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert whole > 3.5e6, whole  # the measurement sees the reference arrays


def test_admission_counts_what_the_run_allocates(setup):
    sim = setup.simulator("tde", backend="compiled", log_every=100)
    hour = sim.log_bytes(3600.0)
    rows = 3600 * 1000 // 100 + 1
    assert hour == 8 * rows * (2 * 8 + 8 * 8 + 2) + 8 * (1 << 16) * 3 * 8
    assert sim.log_bytes(36000.0) < 300e6  # 10 hours at log_every=100: a bounded log
