"""A wind farm in one mission: sorties, the day's schedule and the farm's certificate.

The farm file's data is in :mod:`stlmission.model.farm` (read by
:mod:`stlmission.model.farm_parsing`). Here: :mod:`~stlmission.farm.sorties` (which
drone flies which turbine's tasks when: sorties per turbine, the day's schedule, the
lower bound), :mod:`~stlmission.farm.scenes` (a sortie as a one-drone mission and the
obstacles of its way), :mod:`~stlmission.farm.certificate` (the farm's own clauses and
the separation repair), :mod:`~stlmission.farm.results` (the planned day and its
artefact body), :mod:`~stlmission.farm.replan` (the rest of the day after a lost drone
or a late sortie) and :mod:`~stlmission.farm.figures` (Gantt chart and map). The
application runs the sorties' stages (:mod:`stlmission.application.farm`);
``docs/farm.md`` is the user's guide.
"""
