"""Process groups of commands a test started in their own session (``start_new_session=True``)."""

import os


def group_gone(pgid: int) -> bool:
    """No process of group ``pgid`` is left: the command and everything it started have ended."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False
