"""Settings: the records of the scenario tables, below everything that reads them.

Nothing here imports a planner, a controller or an arm's kinematics: the planner
(:mod:`vsplan.planning`), the controllers (:mod:`vsplan.controllers`) and the scenario reader
(:mod:`vsplan.scenario`) import the settings, never the other way round.

- :mod:`~vsplan.settings.controllers`: the ``[cbf]`` and ``[vpc]`` tables;
- :mod:`~vsplan.settings.limits`: bounds on settings that the planner enforces too.
"""
