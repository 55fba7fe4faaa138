# The software of every job of the workflow, for `snakemake --software-deployment-method conda` (a cluster whose
# nodes do not have stlmission installed): Python and stlmission from this repository,
# at the versions of its lock. Paths are relative to this file (conda runs pip here).
# Not tested on the development machine, which has no conda; see docs/studies.md.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -c ../../constraints.txt
      - ../..
