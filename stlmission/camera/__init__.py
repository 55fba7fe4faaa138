"""The camera of an inspection flight: heading, gimbal, photo triggers and coverage.

- :mod:`~stlmission.camera.heading`: reading a plan's yaw (:func:`heading_at`);
- :mod:`~stlmission.camera.planning`: the heading LP after the position refinement,
  and :func:`~stlmission.camera.planning.with_camera`, which completes a plan with its
  camera and certifies the pointing clauses.

The aim paths and the gimbal pitch (:mod:`stlmission.model.aiming`) and the pointing
clauses (:mod:`stlmission.spec`) are part of the specification; the camera itself is in
the mission (:class:`stlmission.model.camera.Camera`).
"""
