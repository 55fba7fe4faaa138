"""Application layer: every stage the command line runs, as library functions.

:mod:`.stages` computes each stage's typed result and its validated artefact (targets,
allocate, refine, report, replan, simulate, fly) and reads the inputs the commands take;
:mod:`.api` holds the public entry points that had no function of the right shape
elsewhere; :mod:`.validation` checks files against their schemas. Above every algorithm
package, below only the CLI and the package root.
"""
