"""Where nfblocks caches what it builds (compiled loops, built FMUs)."""

import os
from pathlib import Path

__all__ = ['cache_root']


def cache_root():
    """``$NFBLOCKS_CACHE_DIR``, else ``$XDG_CACHE_HOME/nfblocks``, else
    ``~/.cache/nfblocks``."""
    env = os.environ.get('NFBLOCKS_CACHE_DIR')
    if env:
        return Path(env).expanduser().resolve()
    xdg = os.environ.get('XDG_CACHE_HOME')
    base = Path(xdg) if xdg else Path.home() / '.cache'
    return base / 'nfblocks'
