"""``python -m eval``: the ``pam-eval`` command line (:mod:`eval.cli`)."""

from eval.cli import main

raise SystemExit(main())
