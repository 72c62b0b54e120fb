"""Where a study's stages meet when their nodes share no disk: ``--storage=URI`` (docs/study.md, "On a
cluster").

Each stage runs in a working copy of the output folder on its own node. Before it starts, it fetches
from the storage the folders of the stages it needs (and its own, when an earlier attempt left one);
when it ends it puts its folder and its log there. The driver fetches each ended stage into its own
output folder, where the report, the archive and a rerun find it as if the stages had run there.

The storage mirrors the output folder (``runs/<name>/``, ``variants/<name>/``, ``logs/<name>.log``)
and keeps one manifest per stage (``manifests/<name>.json``), written after its files: a folder
without a manifest is half-uploaded and is never fetched. The manifest records the output folder the
stage ran in, so that fetching into another one rewrites the paths its JSON files recorded, as
restoring an archived run does; and it records LeRobot's ``last`` links, which not every storage
keeps. A working copy notes which upload it came from (``.storage.json``), so a folder is fetched
again only when the storage holds a newer one.

A URI is a local directory, an fsspec URL (``file://``, ``s3://``, ``gs://``, with that protocol's
fsspec package installed), or a Hugging Face dataset repo, ``hf://datasets/USER/NAME``, which is
written one commit per stage through ``huggingface_hub``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
import time
import uuid
from pathlib import Path
from typing import Protocol

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.plan import Stage, StudyLayout, build_plan

MANIFESTS = "manifests"
# A working copy's note of the upload it came from (left out of uploads).
FETCHED_FILE = ".storage.json"
# Where a node keeps its working copies (default: the driver's --output_dir, at the same path).
NODE_DIR_ENV = "LEROBOT_SIRIUS_NODE_DIR"
HF_PREFIX = "hf://datasets/"


class Backend(Protocol):
    """Files of one storage, by relative path."""

    def read(self, path: str) -> bytes | None: ...

    def put_folder(self, local: Path, files: list[str], prefix: str) -> None: ...

    def get_folder(self, prefix: str, local: Path) -> None: ...

    def write(self, path: str, data: bytes) -> None: ...


class FsspecBackend:
    """A local directory or any fsspec file system."""

    def __init__(self, uri: str):
        import fsspec

        try:
            self.fs, self.root = fsspec.core.url_to_fs(uri)
        except (ValueError, ImportError) as error:
            raise SiriusDataError(f"--storage={uri}: {error}") from None
        self.root = self.root.rstrip("/")

    def _path(self, path: str) -> str:
        return f"{self.root}/{path}"

    def read(self, path: str) -> bytes | None:
        try:
            return self.fs.cat_file(self._path(path))
        except FileNotFoundError:
            return None

    def put_folder(self, local: Path, files: list[str], prefix: str) -> None:
        target = self._path(prefix)
        if self.fs.exists(target):
            self.fs.rm(target, recursive=True)
        for name in files:
            path = f"{target}/{name}"
            self.fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
            self.fs.put_file(str(local / name), path)

    def get_folder(self, prefix: str, local: Path) -> None:
        source = self._path(prefix)
        for path in self.fs.find(source):
            target = local / Path(path).relative_to(source)
            target.parent.mkdir(parents=True, exist_ok=True)
            self.fs.get_file(path, str(target))

    def write(self, path: str, data: bytes) -> None:
        self.fs.makedirs(self._path(path).rsplit("/", 1)[0], exist_ok=True)
        self.fs.pipe_file(self._path(path), data)


class HubBackend:
    """A dataset repo on the Hugging Face Hub (``hf://datasets/USER/NAME``): one commit per upload."""

    def __init__(self, uri: str):
        from huggingface_hub import HfApi

        self.repo_id = hub_repo(uri)
        self.api = HfApi()
        self.api.create_repo(self.repo_id, repo_type="dataset", private=True, exist_ok=True)

    def read(self, path: str) -> bytes | None:
        from huggingface_hub import hf_hub_download
        from huggingface_hub.errors import EntryNotFoundError

        # Into a folder of its own each time: a cache shared between reads could answer with a
        # manifest an upload has since replaced.
        with tempfile.TemporaryDirectory() as tmp:
            try:
                return Path(
                    hf_hub_download(self.repo_id, path, repo_type="dataset", local_dir=tmp)
                ).read_bytes()
            except EntryNotFoundError:
                return None

    def put_folder(self, local: Path, files: list[str], prefix: str) -> None:
        self.api.upload_folder(
            repo_id=self.repo_id,
            repo_type="dataset",
            folder_path=local,
            path_in_repo=prefix,
            allow_patterns=files,
            delete_patterns=["*"],
            commit_message=f"lerobot-sirius study: {prefix}",
        )

    def get_folder(self, prefix: str, local: Path) -> None:
        from huggingface_hub import snapshot_download

        with tempfile.TemporaryDirectory() as tmp:
            snapshot_download(
                self.repo_id, repo_type="dataset", allow_patterns=[f"{prefix}/*"], local_dir=tmp
            )
            shutil.copytree(Path(tmp) / prefix, local, dirs_exist_ok=True)

    def write(self, path: str, data: bytes) -> None:
        self.api.upload_file(
            path_or_fileobj=data, path_in_repo=path, repo_id=self.repo_id, repo_type="dataset",
            commit_message=f"lerobot-sirius study: {path}",
        )  # fmt: skip


def hub_repo(uri: str) -> str:
    """The dataset repo of an ``hf://datasets/USER/NAME`` URI, or a one-line error."""
    repo_id = uri.removeprefix(HF_PREFIX).strip("/")
    if not uri.startswith(HF_PREFIX) or repo_id.count("/") != 1:
        raise SiriusDataError(f"--storage={uri}: give a dataset repo, hf://datasets/USER/NAME")
    return repo_id


def check_storage(uri: str) -> None:
    """A one-line error for a URI no backend takes (an unknown protocol, a missing fsspec package, an
    ``hf://`` address that is not a dataset repo), before anything runs."""
    if uri.startswith("hf://"):
        hub_repo(uri)
    else:
        FsspecBackend(uri)


def open_backend(uri: str) -> Backend:
    return HubBackend(uri) if uri.startswith(HF_PREFIX) else FsspecBackend(uri)


def _files_and_links(folder: Path) -> tuple[list[str], dict[str, str]]:
    """The regular files under ``folder`` (relative, the fetch note left out) and its links."""
    files, links = [], {}
    for here, dirs, names in os.walk(folder):
        for name in [*dirs, *names]:
            path = Path(here) / name
            relative = str(path.relative_to(folder))
            if path.is_symlink():
                links[relative] = os.readlink(path)
            elif path.is_file() and relative != FETCHED_FILE:
                files.append(relative)
        dirs[:] = [d for d in dirs if not (Path(here) / d).is_symlink()]
    return sorted(files), links


def _rewrite_paths(folder: Path, recorded: str, here: str) -> None:
    """Paths under the output folder ``recorded`` in the JSON (and JSON lines) files of ``folder``
    point to ``here``."""
    if recorded == here:
        return
    for path in [*folder.rglob("*.json"), *folder.rglob("*.jsonl")]:
        text = path.read_text()
        if recorded in text:
            path.write_text(text.replace(recorded, here))


class StageStorage:
    """The stages' folders in ``--storage``, fetched into and put from the output folder ``root``."""

    def __init__(self, uri: str, root: Path):
        self.backend = open_backend(uri)
        self.root = root

    def manifest(self, stage: Stage) -> dict | None:
        data = self.backend.read(f"{MANIFESTS}/{stage.name}.json")
        return None if data is None else json.loads(data)

    def put(self, stage: Stage) -> None:
        """Upload the stage's folder and log, then its manifest."""
        folder = StudyLayout(self.root).folder(stage)
        if not folder.is_dir():
            return
        files, links = _files_and_links(folder)
        relative = str(folder.relative_to(self.root))
        self.backend.put_folder(folder, files, relative)
        log = StudyLayout(self.root).log(stage.name)
        if log.is_file():
            self.backend.write(str(log.relative_to(self.root)), log.read_bytes())
        manifest = {
            "stage": stage.name,
            "folder": relative,
            "root": str(self.root),
            "links": links,
            "files": len(files),
            "upload": f"{time.strftime('%Y-%m-%dT%H:%M:%S')}-{uuid.uuid4().hex[:8]}",
        }
        self.backend.write(f"{MANIFESTS}/{stage.name}.json", json.dumps(manifest, indent=2).encode())
        (folder / FETCHED_FILE).write_text(json.dumps({"upload": manifest["upload"]}))

    def fetch(self, stage: Stage) -> dict | None:
        """Bring the stage's uploaded folder (and log) here unless this copy is that upload already;
        returns its manifest (None: the storage holds none)."""
        manifest = self.manifest(stage)
        if manifest is None:
            return None
        folder = StudyLayout(self.root).folder(stage)
        note = folder / FETCHED_FILE
        if note.is_file() and json.loads(note.read_text())["upload"] == manifest["upload"]:
            return manifest
        aside = folder.with_name(f".{folder.name}.fetch")
        shutil.rmtree(aside, ignore_errors=True)
        aside.mkdir(parents=True)
        self.backend.get_folder(manifest["folder"], aside)
        for link, target in manifest["links"].items():
            (aside / link).parent.mkdir(parents=True, exist_ok=True)
            (aside / link).symlink_to(target.replace(manifest["root"], str(self.root)))
        _rewrite_paths(aside, manifest["root"], str(self.root))
        (aside / FETCHED_FILE).write_text(json.dumps({"upload": manifest["upload"]}))
        shutil.rmtree(folder, ignore_errors=True)
        aside.rename(folder)
        log = self.backend.read(f"logs/{stage.name}.log")
        if log is not None:
            path = StudyLayout(self.root).log(stage.name)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(log)
        return manifest


def node_config(cfg: StudyConfig) -> StudyConfig:
    """The study config as a stage runs it on its node: with ``--storage``, in the node's working copy
    (``$LEROBOT_SIRIUS_NODE_DIR/<output folder's name>``, else the output folder's own path)."""
    node_dir = os.environ.get(NODE_DIR_ENV)
    if cfg.storage is None or not node_dir:
        return cfg
    return dataclasses.replace(cfg, output_dir=Path(node_dir) / cfg.output_dir.name)


def stages_by_name(cfg: StudyConfig) -> dict[str, Stage]:
    return {stage.name: stage for stage in build_plan(dataclasses.replace(cfg, only=None))}


def fetch_inputs(cfg: StudyConfig, stage: Stage) -> None:
    """On a stage's node: the folders of the stages it needs, and its own from an earlier attempt."""
    storage = StageStorage(cfg.storage, cfg.output_dir)
    by_name = stages_by_name(cfg)
    for name in stage.deps:
        if storage.fetch(by_name[name]) is None:
            raise SiriusDataError(
                f"--storage={cfg.storage}: it holds no finished {name}, which {stage.name} needs"
            )
    storage.fetch(stage)


def put_inputs(storage: StageStorage, stage: Stage, by_name: dict[str, Stage]) -> None:
    """On the driver, before a stage starts: the stages it needs that the storage lacks (finished in an
    earlier sitting without it, or restored from the archive) are uploaded from the output folder."""
    for name in stage.deps:
        if storage.manifest(by_name[name]) is None:
            storage.put(by_name[name])
