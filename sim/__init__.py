"""sim: the PyBullet layer: scene format, shelf world, camera render, stack generator, checks.

Owns everything that touches PyBullet directly. Imports nothing else of shelfmate;
every other layer may import it.
"""

from sim._quiet import quiet_c_output

with quiet_c_output():
    # pybullet prints its build time on stdout from C at import; that would break
    # `--json` output.
    import pybullet  # noqa: F401
