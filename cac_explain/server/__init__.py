"""The dashboard server: ``create_app(run_paths)`` and ``cac-explain serve`` (see docs/server.md).

It reads runs only through ``cac_explain.open_run`` and never imports the trainer.
"""

from cac_explain.server.app import create_app

__all__ = ["create_app"]
