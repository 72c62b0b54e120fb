"""Share Sirius datasets and trained policies through a Hugging Face Hub (or any hub-compatible server).

Datasets follow ``LeRobotDataset.push_to_hub`` step by step (create the repo, upload the folder
without the raw ``images/``, write the LeRobot dataset card, tag the codebase version so that
``LeRobotDataset`` finds the revision again) but upload the card as a plain file: LeRobot's way goes
through ``DatasetCard.push_to_hub``, whose YAML check always calls huggingface.co and so fails on any
other endpoint. The card adds what Sirius readers need: rounds, class shares and workload per round.
Pulling a dataset is ``LeRobotDataset(repo_id, root, revision)`` itself. Policies are LeRobot
``pretrained_model`` folders (``config.json`` + ``model.safetensors``), uploaded and downloaded as
folders, so any policy type works. Hub failures become one-line errors that say what to do.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from huggingface_hub import HfApi, constants, get_token, snapshot_download
from huggingface_hub.errors import (
    HfHubHTTPError,
    LocalEntryNotFoundError,
    OfflineModeIsEnabled,
    RepositoryNotFoundError,
    RevisionNotFoundError,
)
from lerobot.datasets.lerobot_dataset import CODEBASE_VERSION, LeRobotDataset
from lerobot.datasets.utils import create_lerobot_dataset_card

from lerobot_sirius.compat import HUB_LOGIN_COMMAND, hub_connection_errors, info_dict, lerobot_info
from lerobot_sirius.data.frames import EpisodeTable
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import check_label_features, load_info, read_labels
from lerobot_sirius.data.workload import workload_by_round
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.formatting import fmt

PAPER_URL = "https://arxiv.org/abs/2211.08416"
CARD_TAGS = ["sirius", "human-in-the-loop"]
POLICY_FILES = ("config.json", "model.safetensors")
README = "README.md"


OFFLINE_MESSAGE = "HF_HUB_OFFLINE is set: unset it (or set HF_HUB_OFFLINE=0) to reach the hub"


def endpoint() -> str:
    """The hub the client talks to (``HF_ENDPOINT``, read by huggingface_hub at import)."""
    return constants.ENDPOINT


@contextlib.contextmanager
def hub_errors(repo_id: str, kind: str, revision: str | None = None) -> Iterator[None]:
    """Turn huggingface_hub and connection failures into one-line errors that say what to do."""
    try:
        yield
    except OfflineModeIsEnabled as err:
        raise SiriusDataError(OFFLINE_MESSAGE) from err
    except RevisionNotFoundError as err:
        raise SiriusDataError(
            f"{kind} {repo_id} has no revision {revision!r} on {endpoint()}; "
            "give --revision=<branch, tag or commit> that exists"
        ) from err
    except RepositoryNotFoundError as err:
        raise SiriusDataError(
            f"{kind} {repo_id} not found on {endpoint()}: check the repo id and that your token can read it "
            "(push it first if it does not exist)"
        ) from err
    except (*hub_connection_errors(), LocalEntryNotFoundError) as err:
        raise SiriusDataError(
            f"cannot reach {endpoint()}: check the network connection or HF_ENDPOINT"
        ) from err
    except HfHubHTTPError as err:
        status = err.response.status_code if err.response is not None else None
        if status in (401, 403):
            raise SiriusDataError(
                f"{endpoint()} refused the token for {kind} {repo_id} (HTTP {status}): "
                f"use a token with write access (`{HUB_LOGIN_COMMAND}` or HF_TOKEN)"
            ) from err
        first_line = str(err).strip().splitlines()[0]
        raise SiriusDataError(f"{kind} {repo_id}: hub error on {endpoint()}: {first_line}") from err


def require_online() -> None:
    """Fail early, before any upload or download starts, when huggingface_hub is in offline mode."""
    if constants.HF_HUB_OFFLINE:
        raise SiriusDataError(OFFLINE_MESSAGE)


def require_token() -> str:
    """The user's hub token, or an error saying how to provide one."""
    token = get_token()
    if not token:
        raise SiriusDataError(
            f"no Hugging Face token: run `{HUB_LOGIN_COMMAND}` or set HF_TOKEN (write access)"
        )
    return token


def _share_rows(data_class: np.ndarray) -> list[str]:
    counts = np.bincount(data_class, minlength=len(DataClass))
    total = max(int(counts.sum()), 1)
    return [f"| {c.name} | {int(counts[c])} | {counts[c] / total:.3f} |" for c in DataClass]


def sirius_card_description(root: Path) -> str:
    """Markdown for the card: rounds, class shares (overall) and workload metrics per round."""
    labels = read_labels(root)
    episodes = EpisodeTable.from_labels(labels)
    rounds = sorted(np.unique(labels.round).tolist())
    lines = [
        "A [Sirius](" + PAPER_URL + ") human-in-the-loop dataset: every frame has a `class` "
        f"({', '.join(f'{c.name}={int(c)}' for c in DataClass)}) and a `round` (0 = warm-start demos).",
        "",
        f"- **Frames:** {len(labels)}; **episodes:** {len(episodes)}; "
        f"**rounds:** {', '.join(map(str, rounds))}",
        "",
        "| class | frames | share |",
        "|---|---|---|",
        *_share_rows(labels.data_class),
        "",
        "Workload per round (deployment episodes only):",
        "",
        "| round | episodes | intervention ratio | intervention frequency | "
        "mean intervention length | team success |",
        "|---|---|---|---|---|---|",
    ]
    for r, w in workload_by_round(episodes).items():
        lines.append(
            f"| {r} | {w.episodes} | {fmt(w.intervention_ratio)} | {fmt(w.intervention_frequency)} | "
            f"{fmt(w.mean_intervention_length)} | {fmt(w.team_success_rate)} |"
        )
    return "\n".join(lines)


def push_dataset(
    root: Path, repo_id: str, branch: str | None = None, private: bool = False, push_videos: bool = True
) -> str:
    """Upload the labelled dataset at ``root`` to ``repo_id``; returns the repo URL."""
    require_online()
    token = require_token()
    info = load_info(root)
    check_label_features(info, root)
    card = create_lerobot_dataset_card(
        tags=CARD_TAGS,
        dataset_info=lerobot_info(info),
        license="apache-2.0",
        repo_id=repo_id,
        dataset_description=sirius_card_description(root),
        paper=PAPER_URL,
    )
    api = HfApi(token=token)
    ignore = ["images/", *([] if push_videos else ["videos/"])]
    with hub_errors(repo_id, "dataset", branch):
        url = upload(api, repo_id, "dataset", root, private, branch, ignore)
        api.upload_file(
            path_or_fileobj=str(card).encode(),
            path_in_repo=README,
            repo_id=repo_id,
            repo_type="dataset",
            revision=branch,
            commit_message="Dataset card",
        )
        with contextlib.suppress(RevisionNotFoundError):
            api.delete_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        api.create_tag(repo_id, tag=CODEBASE_VERSION, revision=branch, repo_type="dataset")
    return url


def _require_empty(path: Path, flag: str) -> None:
    if path.exists() and any(path.iterdir()):
        raise SiriusDataError(f"{path}: already exists and is not empty; choose another {flag}")


def pull_dataset(repo_id: str, root: Path, revision: str | None = None) -> LeRobotDataset:
    """Download ``repo_id`` (at ``revision``; default: LeRobot's codebase-version tag) into ``root``."""
    require_online()
    _require_empty(root, "--dataset.root")
    with hub_errors(repo_id, "dataset", revision):
        dataset = LeRobotDataset(repo_id, root=root, revision=revision)
    check_label_features(info_dict(dataset.meta), root)
    return dataset


def check_policy_folder(path: Path) -> None:
    """A LeRobot ``pretrained_model`` folder has ``config.json`` and ``model.safetensors``."""
    if not path.is_dir():
        raise SiriusDataError(f"--policy.path: {path} is not a directory (give a pretrained_model folder)")
    missing = [name for name in POLICY_FILES if not (path / name).is_file()]
    if missing:
        raise SiriusDataError(
            f"--policy.path: {path} has no {', '.join(missing)}; is it a pretrained_model folder?"
        )


def upload(
    api: HfApi,
    repo_id: str,
    repo_type: str,
    folder: Path,
    private: bool,
    branch: str | None,
    ignore: list[str] | None = None,
) -> str:
    """Create the repo (and ``branch``) unless they exist, upload ``folder``; returns the repo URL."""
    url = api.create_repo(repo_id, repo_type=repo_type, private=private, exist_ok=True)
    if branch:
        api.create_branch(repo_id, branch=branch, repo_type=repo_type, exist_ok=True)
    api.upload_folder(
        repo_id=repo_id,
        folder_path=folder,
        repo_type=repo_type,
        revision=branch,
        ignore_patterns=ignore,
        commit_message=f"Upload {repo_type} from lerobot-sirius",
    )
    return str(url)


def push_policy(path: Path, repo_id: str, branch: str | None = None, private: bool = False) -> str:
    """Upload a ``pretrained_model`` folder to the model repo ``repo_id``; returns the repo URL."""
    require_online()
    token = require_token()
    check_policy_folder(path)
    api = HfApi(token=token)
    with hub_errors(repo_id, "policy", branch):
        return upload(api, repo_id, "model", path, private, branch)


def pull_policy(repo_id: str, path: Path, revision: str | None = None) -> Path:
    """Download the policy repo ``repo_id`` (at ``revision``, default main) into the folder ``path``."""
    require_online()
    _require_empty(path, "--policy.path")
    with hub_errors(repo_id, "policy", revision):
        snapshot_download(repo_id, repo_type="model", revision=revision, local_dir=path)
    check_policy_folder(path)
    return path
