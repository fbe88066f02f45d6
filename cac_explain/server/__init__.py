"""The dashboard server: ``create_app(run_paths)`` and ``cac-explain serve`` (see docs/server.md).

It reads runs only through ``cac_explain.open_run`` and never imports the trainer. ``create_app``
is imported on first use, so that a light module of the package (``limits``) loads alone.
"""

from cac_explain.lazy import lazy_attributes

__all__ = ["create_app"]
__getattr__ = lazy_attributes(__name__, {"create_app": "app"})
