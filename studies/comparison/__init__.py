"""The PID-versus-MPC comparison study (a face: it flies, tabulates, draws and writes).

Run it with ``python studies/pid_vs_mpc.py [--full] [--out DIR] [--quiet]`` from the
repository, or ``rotoropt compare`` anywhere the package is installed.

Modules, one role each:

- :mod:`.scenarios`: the flights (vehicle, reference, disturbances, duration).
- :mod:`.controllers`: default PID, tuned PID, linear and nonlinear MPC, and the
  timing of the compiled PID evaluated alone.
- :mod:`.runs`: one scenario x controller flight and its figures of merit.
- :mod:`.report`: figures and the Markdown page.
- :mod:`.main`: the command line (progress lines, outputs).
"""

from .main import main as main
