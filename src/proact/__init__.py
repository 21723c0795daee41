"""PROACT: proactive assistance in human-robot collaborative transport.

Layers (inside out): geometry, workspace, robot, data, learning, planning, control, sim, ros2,
study, bench.
See docs/architecture.md for what exists and how data flows.
"""

__version__ = "0.1.0"

# A worker process started by a `proact` command prints warnings in the CLI's one-line format
# (proact.cli.WORKER_ENV; nothing happens outside a command).
import os as _os

if _os.environ.get("PROACT_WARNINGS") in ("line", "quiet"):
    from proact.cli import install_worker_format as _install

    _install(_os.environ["PROACT_WARNINGS"])
