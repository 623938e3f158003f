"""The real-time step (issue 16): the same physics as Simulator.step, nothing allocated per call,
a bounded slack search, clear errors."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pantogym.simulator import SimulationError, Simulator

CASE = dict(catenary="benchmark-2015", pantograph="benchmark-2015", speed_kmh=320.0)


@pytest.mark.parametrize("model", ["modal", "exact"])
def test_realtime_step_is_simulator_step_bit_for_bit(model):
    # the default world (nominal disturbances) with a command that changes at every call
    reference = Simulator(**CASE, model=model, disturbances="nominal", rng=3, record=False)
    realtime = Simulator(**CASE, model=model, disturbances="nominal", rng=3, record=False)
    stepper = realtime.realtime(0.005)
    commands = np.random.default_rng(0).uniform(-150.0, 150.0, 400)
    for command in commands:
        expected = reference.step(command, stepper.n_steps)
        stepper.actuator_force_n.fill(command)
        force = stepper.step()
        assert force is stepper.contact_force_n
        np.testing.assert_array_equal(force, expected)
    assert reference.diagnostics == realtime.diagnostics and reference.diagnostics["refactorisations"] > 0
    for a, b in zip(reference.catenary_state + reference.pantograph_state, realtime.catenary_state + realtime.pantograph_state):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(stepper.step_forces_n[:, -1], stepper.contact_force_n)


def test_realtime_step_allocates_nothing():
    # numba's allocation counters exist only when the process starts with NUMBA_NRT_STATS=1
    script = textwrap.dedent(
        """
        from numba.core.runtime import rtsys
        from pantogym.simulator import Simulator
        sim = Simulator("benchmark-2015", "benchmark-2015", 320.0, disturbances="nominal", rng=1, record=False)
        stepper = sim.realtime()
        stepper.step()
        before = rtsys.get_allocation_stats()
        for _ in range(300):
            stepper.step()
        after = rtsys.get_allocation_stats()
        sim.step(0.0, 5)
        once = rtsys.get_allocation_stats()
        print(after.alloc - before.alloc, once.alloc - after.alloc)
        """
    )
    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True).stdout.split()
    realtime, plain = int(out[0]), int(out[1])
    assert realtime == 0
    assert plain > 0  # the check sees them where there are some: Simulator.step unboxes every kernel array, a wrapper each


def test_the_slack_bound_is_kept_and_counted():
    sim = Simulator(**CASE, record=False)
    stepper = sim.realtime(max_slack_iterations=1)
    while sim.steps_left >= stepper.n_steps:
        stepper.step()
    diagnostics = sim.diagnostics
    assert diagnostics["max_slack_iterations"] == 1
    assert diagnostics["unconverged_steps"] > 0  # droppers do go slack on this line: one round cannot settle them


def test_realtime_errors_name_the_problem():
    sim = Simulator(**CASE, disturbances="nominal", rng=2, record=False)
    for bad in (0.0015, 0.0, -0.005, float("nan")):
        with pytest.raises(ValueError, match="control_period_s"):
            sim.realtime(bad)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="max_slack_iterations"):
            sim.realtime(max_slack_iterations=bad)
    stepper = sim.realtime(0.005)
    while sim.steps_left >= stepper.n_steps:
        stepper.step()
    at_end = sim.step_index
    with pytest.raises(SimulationError, match="section's end"):
        stepper.step()
    assert sim.step_index == at_end  # nothing was done
    sim.reset()
    stepper.step()
    assert sim.step_index == stepper.n_steps
    sim.redraw(5)
    with pytest.raises(SimulationError, match="make a new real-time stepper"):
        stepper.step()


def test_realtime_step_refuses_a_recording_simulator_and_keeps_the_other_train_passive():
    with pytest.raises(ValueError, match="record=False"):
        Simulator(**CASE).realtime()
    sim = Simulator(**CASE, neighbour="headspan", record=False)
    stepper = sim.realtime()
    assert stepper.actuator_force_n.shape == (stepper.n_steps, 1)  # the own pantograph only
    reference = Simulator(**CASE, neighbour="headspan", record=False)
    for _ in range(50):
        stepper.actuator_force_n.fill(40.0)
        np.testing.assert_array_equal(stepper.step(), reference.step(40.0, stepper.n_steps))
