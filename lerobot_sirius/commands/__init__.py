"""One module per ``lerobot-sirius`` command, each with ``main(argv) -> int``."""

from lerobot_sirius.help_texts import cache_help_sources

cache_help_sources()
