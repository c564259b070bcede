"""Study: the cascaded PID (default and tuned gains) against the linear and nonlinear MPC.

    python studies/pid_vs_mpc.py [--full] [--out DIR] [--quiet] [--only SCENARIO ...]

The same as ``rotoropt compare``; the code lives in ``studies/comparison/``
(scenarios, controllers, runs, report) and uses rotoropt's public API only. The short
setting (default) flies the 2 m step, the acceptance circle and the hexacopter rotor
failure with every controller in well under a minute and writes to
``./comparison-short``; ``--full`` flies all eight scenarios and writes
``docs/comparison.md``, ``docs/comparison.json`` and ``docs/figures/comparison_*.png``.
Tuned gains come from ``studies/gains/<preset>-tuned.toml`` (``studies/tune_pid.py``);
without that file the full setting tunes here with a modest setting, the short one
leaves the tuned PID out and says so.
"""

import sys

from comparison import main

if __name__ == "__main__":
    sys.exit(main())
