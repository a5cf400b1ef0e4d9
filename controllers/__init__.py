"""Driver and gear-shift controllers (no MuJoCo imports).

Import them through `twin` code; the package name is generic, so its public names live here.
"""

from controllers.pi_driver import PIDriver, PIDriverGains

__all__ = ["PIDriver", "PIDriverGains"]
