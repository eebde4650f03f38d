"""The robot and the problem as a user writes them: TOML and URDF in, checked.

* :mod:`~flexitraj.description.types`: the frozen dataclasses (``Robot``, ``Joint``,
  ``Task``, ``Control``, ``Problem``, ...);
* :mod:`~flexitraj.description.tables`: TOML tables with located errors, ``--set``
  overrides;
* :mod:`~flexitraj.description.validate`: the meaning of every field, ``load_robot``,
  ``load_problem``;
* :mod:`~flexitraj.description.write`: a problem file written again with changed fields
  (``write_problem``, e.g. identified springs);
* :mod:`~flexitraj.description.urdf_parse`, :mod:`~flexitraj.description.urdf_robot`:
  a URDF file as written, and the flexitraj robot re-rooted at its stance sole.
"""
