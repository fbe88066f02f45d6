"""The server's default limits, in a module of their own so that `cac-explain serve --help` can
state them without importing the web stack."""

# A rendered checkpoint of a 500-step Meta-World episode is about 25 MB of frames: the default
# holds about a dozen checkpoints per run.
DEFAULT_RENDER_CACHE_MB = 300.0
