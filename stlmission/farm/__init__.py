"""A wind farm in one mission: many turbines, battery sorties, a day's schedule.

:mod:`~stlmission.farm.mission` (the farm file's dataclasses) and
:mod:`~stlmission.farm.parsing` (reading it), :mod:`~stlmission.farm.sorties` (which
drone flies which turbine's tasks when: sorties per turbine, the day's schedule, the
lower bound), :mod:`~stlmission.farm.planning` (every sortie planned and certified as a
mission, in a process pool; the farm plan artefact), :mod:`~stlmission.farm.certificate`
(the farm's own clauses), :mod:`~stlmission.farm.replan` (the rest of the day after a
lost drone or a late sortie) and :mod:`~stlmission.farm.figures` (Gantt chart and map).
``docs/farm.md`` is the user's guide.
"""
