"""Kernel layer: what every other layer uses and which knows nothing of missions.

The exception hierarchy (:mod:`.errors`), atomic file writes and input reading
(:mod:`._files`), the field-driven validation helpers (:mod:`._fields`), the YAML reader
(:mod:`._yaml`), array type aliases (:mod:`._types`), the package version
(:mod:`._version`) and the artefact codec, documents and schemas (:mod:`.artefacts`).
Imports nothing from the layers above.
"""
