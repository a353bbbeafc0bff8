"""The campaign directory: what it holds and how it is written (docs/campaign.md).

    DIR/
      campaign.json          the campaign: family, envelope, seed, count, duration, ...
      scenes/scene-0007.toml every scene, an ordinary scenario file (escort run FILE)
      scenes/scene-0007.csv  files a scene needs beside it (a recorded trajectory)
      scenes/scene-0007.json its parameters and the names of those files
      results/scene-0007.json one record per finished scene (escort.campaign.worker)
      runs/scene-0007/       run directories of the failures and the worst scenes
      results.csv, results.jsonl, report.html   the tables and the page

Every file goes through :func:`escort.run_dir.write_atomic`, so an interrupted campaign
leaves whole files only; a scene with a record is finished, and a rerun skips it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from escort import run_dir as files
from escort.errors import RunDirError

__all__ = ["CampaignStore"]

#: What marks a directory as a campaign escort wrote.
CAMPAIGN_FILE = "campaign.json"

#: Keys of campaign.json that say how a campaign is run, not which scenes it holds: a rerun
#: may change them (the count may grow; the runs kept and the timeout do not change a run;
#: a new ``code`` digest is allowed but reported, escort.campaign.execute).
EXECUTION_KEYS = (
    "n",
    "escort",
    "code",
    "timeout_s",
    "keep_worst",
    "keep_per_class",
    "max_kept_runs",
)


def _read_json(path: Path, what: str, keys: tuple[str, ...] = ()) -> dict[str, Any]:
    """The JSON object in ``path`` (``what`` it is, for the error), with ``keys``; a
    :class:`RunDirError` naming the file (and the missing key) otherwise."""
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise RunDirError(f"{path}: cannot read the {what}: {exc.strerror}") from exc
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise RunDirError(f"{path}: the {what} is not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise RunDirError(f"{path}: the {what} must be a JSON object")
    for key in keys:
        if key not in data:
            raise RunDirError(f"{path}: the {what} has no {key!r}")
    return data


class CampaignStore:
    """A campaign directory ``root`` (module docstring)."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.scenes = self.root / "scenes"
        self.results = self.root / "results"
        self.runs = self.root / "runs"

    def open(self, campaign: dict) -> None:
        """Create the directory for ``campaign`` (a dict, JSON-able), or check that the one
        there is the same campaign (same family, envelope, seed and duration; the count may
        grow, and :data:`EXECUTION_KEYS` change). Raises :class:`RunDirError` naming the
        directory otherwise."""
        if self.root.exists() and not self.root.is_dir():
            raise RunDirError(f"{self.root}: not a directory")
        marker = self.root / CAMPAIGN_FILE
        if self.root.is_dir() and any(self.root.iterdir()) and not marker.is_file():
            raise RunDirError(
                f"{self.root}: holds files but no {CAMPAIGN_FILE}; not a campaign directory "
                "(give a new or empty one)"
            )
        if marker.is_file():
            old = self.campaign()
            same = {k: v for k, v in old.items() if k not in EXECUTION_KEYS}
            new = {k: v for k, v in campaign.items() if k not in EXECUTION_KEYS}
            if same != new:
                changed = sorted(k for k in set(same) | set(new) if same.get(k) != new.get(k))
                raise RunDirError(
                    f"{self.root}: holds another campaign (differs in {', '.join(changed)}); "
                    "give a new directory to run this one"
                )
            campaign = campaign | {"n": max(int(old["n"]), int(campaign["n"]))}
        for d in (self.root, self.scenes, self.results, self.runs):
            d.mkdir(parents=True, exist_ok=True)
        files.save_json(marker, campaign)

    def campaign(self) -> dict:
        marker = self.root / CAMPAIGN_FILE
        if not marker.is_file():
            raise RunDirError(f"{self.root}: not a campaign directory (no {CAMPAIGN_FILE})")
        return _read_json(marker, "campaign description", ("family", "seed", "n"))

    def scene_path(self, stem: str) -> Path:
        return self.scenes / f"{stem}.toml"

    def has_scene(self, stem: str) -> bool:
        return self.scene_path(stem).is_file()

    def write_scene(self, stem: str, text: str, extra: dict[str, str], params: dict) -> None:
        for name, content in extra.items():
            files.write_atomic(self.scenes / name, content)
        files.save_json(self.scenes / f"{stem}.json", {"params": params, "files": sorted(extra)})
        files.write_atomic(self.scene_path(stem), text)  # last: the scene is whole

    def read_scene(self, stem: str) -> tuple[str, dict[str, str], dict]:
        """(text, extra files, params) of a written scene."""
        text = self.scene_path(stem).read_text()
        sidecar = _read_json(self.scenes / f"{stem}.json", "scene's sidecar", ("params", "files"))
        extra = {name: (self.scenes / name).read_text() for name in sidecar["files"]}
        return text, extra, sidecar["params"]

    def result_path(self, stem: str) -> Path:
        return self.results / f"{stem}.json"

    def has_result(self, stem: str) -> bool:
        return self.result_path(stem).is_file()

    def write_result(self, record: dict) -> None:
        files.save_json(self.result_path(record["stem"]), record)

    def records(self) -> list[dict]:
        """Every finished scene's record, by stem."""
        return [
            _read_json(p, "scene's record", ("stem", "status"))
            for p in sorted(self.results.glob("*.json"))
        ]
