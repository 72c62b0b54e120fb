"""A saved policy's files as one value, for workers that cannot read the driver's disk.

``eval --eval.backend=ray`` puts the policy (a ``pretrained_model`` folder, or a robomimic ``.pth``
file) in Ray's object store once; each actor writes it to its node's temporary directory and loads
it from there, so an actor on a node without the driver's files evaluates the same policy. Copies
on a node are named by their content's sha256, so the actors of one node share one copy.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

NODE_COPIES = "lerobot-sirius-policies"
DIGEST_CHARS = 16


@dataclass(frozen=True)
class PolicyFiles:
    """The files of a policy folder (relative path to bytes), or of one file (its name to bytes)."""

    name: str
    files: dict[str, bytes]
    is_file: bool

    @property
    def digest(self) -> str:
        sha = hashlib.sha256()
        for relative, data in sorted(self.files.items()):
            sha.update(relative.encode())
            sha.update(hashlib.sha256(data).digest())
        return sha.hexdigest()[:DIGEST_CHARS]

    def unpack(self) -> Path:
        """The policy written under this node's temporary directory (once per content); its path."""
        home = Path(tempfile.gettempdir()) / NODE_COPIES / self.digest
        if not home.is_dir():
            home.parent.mkdir(parents=True, exist_ok=True)
            aside = Path(tempfile.mkdtemp(prefix=f".{self.digest}.", dir=home.parent))
            for relative, data in self.files.items():
                (aside / relative).parent.mkdir(parents=True, exist_ok=True)
                (aside / relative).write_bytes(data)
            try:
                os.rename(aside, home)
            except OSError:  # another actor of this node wrote it first
                shutil.rmtree(aside, ignore_errors=True)
        return home / self.name if self.is_file else home


def pack_policy(path: Path) -> PolicyFiles:
    """Read the policy at ``path`` (a folder, or one checkpoint file) into memory."""
    if path.is_file():
        return PolicyFiles(path.name, {path.name: path.read_bytes()}, True)
    files = {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}
    return PolicyFiles(path.name, files, False)
