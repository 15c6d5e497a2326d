"""Pictures and videos of robots and runs (:mod:`orchid_jax.viz.render`), re-exported;
``python -m orchid_jax.render RUN_DIR`` runs its command line (:mod:`orchid_jax.cli.render`)."""

import sys

from orchid_jax.viz.render import *  # noqa: F401,F403
from orchid_jax.viz.render import __all__  # noqa: F401

if __name__ == "__main__":
    from orchid_jax.cli.render import main  # the command line only when run as one

    sys.exit(main())
