"""Parameters cross the stack in one form: a run's platform is validated once when it is loaded,
each planned change point's parameters once when the schedule is made (the FMU then validates what
it is given: its contract with any host), and nothing is converted between the flat and the
structured form again (tuning.ChangePoint holds the validated set; its flat form is cached)."""

from __future__ import annotations

import numpy as np

from pipelines import runner
from stewart_core import params as P

CHANGES = ("0.3:platform.mass=90", "0.5:leg[1].lower.mass=5", "0.5:leg[2].lower.mass=5", "0.6:variant=no_spin",
           "0.8:friction.prismatic=50")


def _counting(monkeypatch) -> dict[str, list]:
    P.builtin_params.cache_clear()      # read once per process: this run's plan reads the platform afresh
    calls: dict[str, list] = {"make_params": [], "_flatten": []}
    for name, seen in calls.items():
        real = getattr(P, name)
        monkeypatch.setattr(P, name, lambda *a, _real=real, _seen=seen, **k: _seen.append(1) or _real(*a, **k))
    return calls


def test_a_run_validates_each_parameter_set_once_and_converts_it_once(monkeypatch):
    calls = _counting(monkeypatch)
    plan = runner.plan_run(runner.RunConfig(duration=1.0, changes=CHANGES))
    points = plan.schedule.points
    assert [p.step for p in points] == [300, 500, 600, 800]
    # the loaded set and the three points that change platform parameters; the variant's point keeps its set
    assert len(calls["make_params"]) == 4
    assert points[2].params is points[1].params and points[2].variant == "no_spin"
    assert len(calls["_flatten"]) == 1          # the loaded set's flat form (the schedule's start); no other
    assert (points[0].params.platform_mass_kg, points[1].params.platform_mass_kg) == (90.0, 90.0)
    assert [part.mass_kg for part in points[1].params.lower[:3]] == [5.0, 5.0, plan.params.lower[2].mass_kg]
    assert points[3].params.friction_prismatic_N_s_m == 50.0 and points[3].params.lower[1].mass_kg == 5.0
    assert points[3].params.name == plan.params.name
    # the drawing's scales per span use the schedule's sets: no validation, no conversion
    steps = np.arange(0, plan.n_steps, 50)
    _, inputs = plan.inputs_at(steps)
    runner._scales(plan, steps, inputs)
    assert len(calls["make_params"]) == 4 and len(calls["_flatten"]) == 1
