"""``python -m pam_gym.eval``: the ``pam-eval`` command line (:mod:`pam_gym.eval.cli`)."""

from pam_gym.eval.cli import main

raise SystemExit(main())
