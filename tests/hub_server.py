"""A small Hugging Face Hub-compatible HTTP server on loopback, for testing push/pull with the real client.

It implements the endpoints that ``huggingface_hub`` uses to create a repo, check a card's YAML,
upload files (preupload answers "regular" for every file, so the commit carries the contents inline
and no LFS storage is needed), manage branches and tags, describe a repo at a revision (info, tree,
refs) and download files (``resolve``). Repos live in memory as immutable commits per repo. Writes need a
bearer token; unknown repos and revisions get the error codes the client turns into
``RepositoryNotFoundError`` and ``RevisionNotFoundError``. The server binds 127.0.0.1 on a free port,
refuses bodies above a size limit and shuts itself down after a lifetime, whatever the test does.
"""

from __future__ import annotations

import base64
import hashlib
import json
import re
import threading
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import unquote, urlsplit

MAX_BODY_BYTES = 256 * 1024 * 1024
LIFETIME_S = 300.0
POLL_INTERVAL_S = 0.05
USER = "sirius-tester"
REPO_TYPES = {"models": "model", "datasets": "dataset", "spaces": "space"}
REPO_ID = r"(?P<repo>[^/]+/[^/]+)"
API = re.compile(rf"^/api/(?P<type>models|datasets|spaces)/{REPO_ID}(?P<rest>/.*)?$")
RESOLVE = re.compile(rf"^/(?:(?P<type>datasets|spaces)/)?{REPO_ID}/resolve/(?P<rev>[^/]+)/(?P<path>.+)$")


@dataclass
class Commit:
    oid: str
    files: dict[str, bytes]
    message: str


@dataclass
class Repo:
    repo_type: str
    repo_id: str
    private: bool
    commits: dict[str, Commit] = field(default_factory=dict)
    branches: dict[str, str] = field(default_factory=dict)
    tags: dict[str, str] = field(default_factory=dict)

    def resolve(self, revision: str) -> Commit | None:
        """The commit a branch, tag or commit id points to."""
        oid = self.branches.get(revision) or self.tags.get(revision) or revision
        return self.commits.get(oid)

    def commit(self, branch: str, files: dict[str, bytes], message: str) -> Commit:
        """A new commit on ``branch`` with ``files`` as its whole tree."""
        oid = hashlib.sha1(f"{self.repo_id}:{len(self.commits)}:{message}".encode()).hexdigest()
        self.commits[oid] = Commit(oid, files, message)
        self.branches[branch] = oid
        return self.commits[oid]


class HubError(Exception):
    def __init__(self, status: HTTPStatus, message: str, code: str | None = None, extra: dict | None = None):
        super().__init__(message)
        self.status, self.message, self.code, self.extra = status, message, code, extra or {}


class HubState:
    """All repos of the server, guarded by one lock."""

    def __init__(self) -> None:
        self.repos: dict[tuple[str, str], Repo] = {}
        self.lock = threading.Lock()

    def repo(self, repo_type: str, repo_id: str) -> Repo:
        repo = self.repos.get((repo_type, repo_id))
        if repo is None:
            raise HubError(HTTPStatus.NOT_FOUND, "Repository not found", "RepoNotFound")
        return repo

    def revision(self, repo: Repo, revision: str) -> Commit:
        commit = repo.resolve(unquote(revision))
        if commit is None:
            raise HubError(HTTPStatus.NOT_FOUND, f"Invalid rev id: {revision}", "RevisionNotFound")
        return commit


def _blob_oid(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


class HubHandler(BaseHTTPRequestHandler):
    server: HubServer

    def log_message(self, format: str, *args: object) -> None:
        self.server.requests.append(f"{self.command} {self.path}")

    def do_GET(self) -> None:
        self._dispatch(head=False)

    def do_HEAD(self) -> None:
        self._dispatch(head=True)

    def do_POST(self) -> None:
        self._dispatch(head=False)

    def do_DELETE(self) -> None:
        self._dispatch(head=False)

    def _dispatch(self, head: bool) -> None:
        try:
            body = self._body()
            with self.server.state.lock:
                status, payload, headers = self._route(body)
        except HubError as err:
            status, payload = err.status, json.dumps({"error": err.message, **err.extra}).encode()
            headers = {"Content-Type": "application/json", **({"X-Error-Code": err.code} if err.code else {})}
            headers["X-Error-Message"] = err.message
        self.send_response(status)
        for key, value in {**headers, "Content-Length": str(len(payload))}.items():
            self.send_header(key, value)
        self.end_headers()
        if not head:
            self.wfile.write(payload)

    def _body(self) -> bytes:
        size = int(self.headers.get("Content-Length") or 0)
        if size > MAX_BODY_BYTES:
            raise HubError(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"body over {MAX_BODY_BYTES} bytes")
        return self.rfile.read(size) if size else b""

    def _authorize(self) -> None:
        if not (self.headers.get("Authorization") or "").startswith("Bearer "):
            raise HubError(HTTPStatus.UNAUTHORIZED, "Invalid username or password.")

    def _route(self, body: bytes) -> tuple[int, bytes, dict[str, str]]:
        path = urlsplit(self.path).path
        if self.command == "POST" and path == "/api/repos/create":
            self._authorize()
            return self._json(self._create_repo(json.loads(body)))
        if self.command == "POST" and path == "/api/validate-yaml":
            return self._json({"errors": [], "warnings": []})
        if path == "/api/whoami-v2":
            self._authorize()
            return self._json({"type": "user", "name": USER, "auth": {"accessToken": {"role": "write"}}})
        if match := RESOLVE.match(path):
            return self._resolve(match)
        if match := API.match(path):
            return self._repo_api(match, body)
        raise HubError(HTTPStatus.NOT_FOUND, f"no route for {self.command} {path}")

    @staticmethod
    def _json(payload: object, status: int = HTTPStatus.OK) -> tuple[int, bytes, dict[str, str]]:
        return status, json.dumps(payload).encode(), {"Content-Type": "application/json"}

    def _url(self, repo: Repo) -> str:
        prefix = "" if repo.repo_type == "model" else f"{repo.repo_type}s/"
        return f"{self.server.url}/{prefix}{repo.repo_id}"

    def _create_repo(self, request: dict) -> dict:
        repo_type = request.get("type") or "model"
        repo_id = f"{request.get('organization') or USER}/{request['name']}"
        key = (repo_type, repo_id)
        state = self.server.state
        if key in state.repos:  # the Hub names the existing repo, which create_repo(exist_ok=True) returns
            raise HubError(
                HTTPStatus.CONFLICT,
                "You already created this repo",
                extra={"url": self._url(state.repos[key])},
            )
        repo = Repo(repo_type, repo_id, bool(request.get("private")))
        repo.commit("main", {".gitattributes": b""}, "initial commit")
        state.repos[key] = repo
        return {"url": self._url(repo), "name": repo_id}

    def _resolve(self, match: re.Match) -> tuple[int, bytes, dict[str, str]]:
        repo_type = REPO_TYPES[f"{match['type']}"] if match["type"] else "model"
        repo = self.server.state.repo(repo_type, match["repo"])
        commit = self.server.state.revision(repo, match["rev"])
        name = unquote(match["path"])
        if name not in commit.files:
            raise HubError(HTTPStatus.NOT_FOUND, f"{name} does not exist at {commit.oid}", "EntryNotFound")
        data = commit.files[name]
        headers = {
            "X-Repo-Commit": commit.oid,
            "ETag": f'"{_blob_oid(data)}"',
            "Content-Type": "application/octet-stream",
        }
        return HTTPStatus.OK, data, headers

    def _repo_api(self, match: re.Match, body: bytes) -> tuple[int, bytes, dict[str, str]]:
        state = self.server.state
        repo = state.repo(REPO_TYPES[match["type"]], match["repo"])
        rest = match["rest"] or ""
        verb = self.command
        if verb == "GET" and (rest == "" or rest.startswith("/revision/")):
            commit = state.revision(repo, rest.removeprefix("/revision/") or "main")
            return self._json(self._info(repo, commit))
        if verb == "GET" and rest == "/refs":
            return self._json(self._refs(repo))
        if verb == "GET" and rest.startswith("/tree/"):
            revision, _, prefix = rest.removeprefix("/tree/").partition("/")
            return self._json(self._tree(state.revision(repo, revision), unquote(prefix)))
        self._authorize()
        if verb == "POST" and rest.startswith("/preupload/"):
            files = json.loads(body)["files"]
            return self._json(
                {
                    "files": [
                        {"path": f["path"], "uploadMode": "regular", "shouldIgnore": False} for f in files
                    ]
                }
            )
        if verb == "POST" and rest.startswith("/commit/"):
            return self._json(self._commit(repo, unquote(rest.removeprefix("/commit/")), body))
        if verb == "POST" and rest.startswith("/branch/"):
            return self._json(
                self._branch(repo, unquote(rest.removeprefix("/branch/")), json.loads(body or b"{}"))
            )
        if verb == "POST" and rest.startswith("/tag/"):
            return self._json(self._tag(repo, unquote(rest.removeprefix("/tag/")), json.loads(body)))
        if verb == "DELETE" and rest.startswith("/tag/"):
            tag = unquote(rest.removeprefix("/tag/"))
            if repo.tags.pop(tag, None) is None:
                raise HubError(HTTPStatus.NOT_FOUND, f"Invalid rev id: {tag}", "RevisionNotFound")
            return self._json({})
        raise HubError(HTTPStatus.NOT_FOUND, f"no route for {verb} {self.path}")

    def _info(self, repo: Repo, commit: Commit) -> dict:
        return {
            "id": repo.repo_id,
            "sha": commit.oid,
            "private": repo.private,
            "siblings": [{"rfilename": name} for name in sorted(commit.files)],
        }

    @staticmethod
    def _refs(repo: Repo) -> dict:
        def refs(kind: str, names: dict[str, str]) -> list[dict]:
            return [{"name": n, "ref": f"refs/{kind}/{n}", "targetCommit": oid} for n, oid in names.items()]

        return {"branches": refs("heads", repo.branches), "tags": refs("tags", repo.tags), "converts": []}

    @staticmethod
    def _tree(commit: Commit, prefix: str) -> list[dict]:
        prefix = prefix.rstrip("/")
        entries = [n for n in sorted(commit.files) if not prefix or n.startswith(prefix + "/")]
        return [
            {"type": "file", "path": n, "size": len(commit.files[n]), "oid": _blob_oid(commit.files[n])}
            for n in entries
        ]

    def _commit(self, repo: Repo, revision: str, body: bytes) -> dict:
        if revision not in repo.branches:
            raise HubError(HTTPStatus.NOT_FOUND, f"Invalid rev id: {revision}", "RevisionNotFound")
        files = dict(repo.commits[repo.branches[revision]].files)
        message = ""
        for line in body.splitlines():
            item = json.loads(line)
            value = item["value"]
            if item["key"] == "header":
                message = value.get("summary", "")
            elif item["key"] == "file":
                files[value["path"]] = base64.b64decode(value["content"])
            elif item["key"] == "deletedFile":
                files.pop(value["path"], None)
            elif item["key"] == "deletedFolder":
                files = {n: d for n, d in files.items() if not n.startswith(value["path"].rstrip("/") + "/")}
            else:
                raise HubError(HTTPStatus.BAD_REQUEST, f"unsupported commit operation {item['key']}")
        commit = repo.commit(revision, files, message)
        return {
            "commitUrl": f"{self._url(repo)}/commit/{commit.oid}",
            "commitOid": commit.oid,
            "success": True,
        }

    def _branch(self, repo: Repo, branch: str, request: dict) -> dict:
        if branch in repo.branches:
            raise HubError(HTTPStatus.CONFLICT, f"Reference already exists: refs/heads/{branch}")
        start = self.server.state.revision(repo, request.get("startingPoint") or "main")
        repo.branches[branch] = start.oid
        return {}

    def _tag(self, repo: Repo, revision: str, request: dict) -> dict:
        tag = request["tag"]
        if tag in repo.tags:
            raise HubError(HTTPStatus.CONFLICT, f"Tag already exists: {tag}")
        repo.tags[tag] = self.server.state.revision(repo, revision).oid
        return {}


class HubServer(ThreadingHTTPServer):
    """The server; ``url`` is what ``HF_ENDPOINT`` should be set to."""

    daemon_threads = True

    def __init__(self, lifetime_s: float = LIFETIME_S) -> None:
        super().__init__(("127.0.0.1", 0), HubHandler)
        self.state = HubState()
        self.requests: list[str] = []
        self.url = f"http://127.0.0.1:{self.server_address[1]}"
        self._thread = threading.Thread(
            target=self.serve_forever, args=(POLL_INTERVAL_S,), name="hub-server", daemon=True
        )
        self._deadline = threading.Timer(lifetime_s, self.stop)
        self._deadline.daemon = True

    def start(self) -> HubServer:
        self._thread.start()
        self._deadline.start()
        return self

    def stop(self) -> None:
        self._deadline.cancel()
        self.shutdown()
        self.server_close()


def point_client_at(monkeypatch, url: str, token: str | None) -> None:
    """Send the unmodified huggingface_hub client to ``url`` for one test (undone by ``monkeypatch``).

    The client reads ``HF_ENDPOINT`` and ``HF_HUB_OFFLINE`` once, at import, into module constants
    (and a URL template copied into ``file_download``), and caches HTTP sessions that may carry an
    offline adapter; all of them are patched and the sessions reset.
    """
    from huggingface_hub import constants, file_download

    monkeypatch.setenv("HF_ENDPOINT", url)
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    if token is None:
        monkeypatch.delenv("HF_TOKEN", raising=False)
        monkeypatch.setattr(constants, "HF_TOKEN_PATH", "/nonexistent/token")
    else:
        monkeypatch.setenv("HF_TOKEN", token)
    template = url + "/{repo_id}/resolve/{revision}/{filename}"
    monkeypatch.setattr(constants, "ENDPOINT", url)
    monkeypatch.setattr(constants, "HUGGINGFACE_CO_URL_TEMPLATE", template)
    monkeypatch.setattr(file_download, "HUGGINGFACE_CO_URL_TEMPLATE", template, raising=False)  # before 1.0
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_TELEMETRY", True)
    reset_sessions()


def reset_sessions() -> None:
    """Drop huggingface_hub's cached HTTP client (requests' sessions before 1.0, httpx's from 1.0)."""
    from huggingface_hub import utils

    if hasattr(utils, "reset_sessions"):
        utils.reset_sessions()
    else:
        utils.close_session()
