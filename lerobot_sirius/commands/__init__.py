"""One module per ``lerobot-sirius`` command, each with ``main(argv) -> int``."""

from lerobot_sirius.draccus_help_cache import cache_help_sources

cache_help_sources()
