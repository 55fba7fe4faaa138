"""The camera of an inspection flight: heading, gimbal, photo triggers and coverage.

- :mod:`~stlmission.camera.heading`: reading a plan's yaw (:func:`heading_at`);
- :mod:`~stlmission.camera.planning`: the heading LP after the position refinement,
  and :func:`~stlmission.camera.planning.with_camera`, which completes a plan with its
  camera and certifies the pointing clauses.

The aim paths, the gimbal pitch and the pointing clauses are part of the specification
(:mod:`stlmission.spec`); the camera itself is in the mission (:class:`stlmission.mission.Camera`).
"""
