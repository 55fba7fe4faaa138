"""``python -m stlmission.cli``."""

from stlmission.cli import main

main()
