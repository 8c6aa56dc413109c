"""Download CMU motion-capture trials as BVH (B. Hahne's MotionBuilder-friendly conversion).

Each trial goes to ``OUT/TRIAL.bvh`` through ``OUT/TRIAL.bvh.part``: an interrupted
download resumes with an HTTP ``Range`` request, and the file is renamed into place
only once it parses as BVH with a known skeleton layout and capture frames.
"""

from __future__ import annotations

import http.client
import os
import re
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterable

from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import package_version
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.motion.skeletons import detect_layout

MIRROR = "https://raw.githubusercontent.com/una-dinosauria/cmu-mocap/master/data"
TRIAL_PATH = "{subject:03d}/{trial}.bvh"  # appended to a base URL that has no placeholders
DEFAULT_URL = f"{MIRROR}/{TRIAL_PATH}"
URL_ENV = "DUALGAIT_CMU_URL"
CHUNK = 1 << 16

DOWNLOADED, ALREADY_THERE, FAILED = "downloaded", "already there", "failed"

_CONTENT_RANGE = re.compile(r"bytes\s+(?:(\d+)-\d+|\*)/(\d+|\*)")


@dataclass(frozen=True)
class TrialResult:
    """One trial's outcome: ``status`` is DOWNLOADED, ALREADY_THERE or FAILED (then see ``why``)."""

    trial: str
    path: Path
    status: str
    why: str = ""


class _Failed(Exception):
    """This trial could not be downloaded; the message says why."""


class _Unreachable(_Failed):
    """The server gave no HTTP answer at all."""


def parse_trial(text: str) -> str:
    """``"35_01"`` (or ``"35_1"``) as the file stem ``"35_01"``; anything else is an input error."""
    m = re.fullmatch(r"([0-9]{1,3})_([0-9]{1,3})", text)
    if m is None:
        raise DualgaitInputError(None, f"bad TRIAL {text!r}: expected SUBJECT_TRIAL in digits, e.g. 35_01")
    return f"{int(m[1]):02d}_{int(m[2]):02d}"


def url_template(base_url: str | None = None) -> str:
    """The trial URL template: ``base_url``, else ``$DUALGAIT_CMU_URL``, else the GitHub mirror.

    It may use ``{subject}`` (an int: ``{subject:03d}`` works) and ``{trial}`` (``"35_01"``);
    a URL without placeholders gets ``/{subject:03d}/{trial}.bvh`` appended.
    """
    url = base_url or os.environ.get(URL_ENV) or DEFAULT_URL
    if "{" not in url:
        url = f"{url.rstrip('/')}/{TRIAL_PATH}"
    try:
        sample = url.format(subject=35, trial="35_01")
    except KeyError as err:
        raise DualgaitInputError(None, f"bad CMU URL {url!r}: unknown placeholder {{{err.args[0]}}} "
                                 "(use {subject} and {trial})") from None
    except (IndexError, ValueError) as err:
        raise DualgaitInputError(None, f"bad CMU URL {url!r}: {err}") from None
    if urllib.parse.urlsplit(sample).scheme not in ("http", "https"):
        raise DualgaitInputError(None, f"bad CMU URL {url!r}: must start with http:// or https://")
    return url


def trial_url(template: str, trial: str) -> str:
    """The URL of ``trial`` (as returned by :func:`parse_trial`) under ``template``."""
    return template.format(subject=int(trial.split("_")[0]), trial=trial)


def download_cmu(trials: Iterable[str], out: str | os.PathLike, base_url: str | None = None,
                 timeout: float = 30.0, progress: bool | None = True) -> list[TrialResult]:
    """Download each ``SUBJECT_TRIAL`` into ``out``; per-trial failures are returned, not raised.

    Bad trial names or URL raise :class:`DualgaitInputError` before anything is fetched.
    Once a server does not answer, later trials from it are not tried. ``progress=None``
    shows the bar only on a terminal.
    """
    from tqdm import tqdm

    names = list(dict.fromkeys(parse_trial(t) for t in trials))
    template = url_template(base_url)
    folder = Path(out)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DualgaitInputError(folder, f"cannot create folder: {_reason(err)}") from None
    results: list[TrialResult] = []
    dead_hosts: set[str] = set()
    with tqdm(names, desc="cmu", unit="trial", disable=None if progress is None else not progress) as bar:
        for trial in bar:
            bar.set_postfix_str(trial)
            results.append(_get_trial(trial, trial_url(template, trial), folder, timeout, dead_hosts))
    return results


def _get_trial(trial: str, url: str, folder: Path, timeout: float, dead_hosts: set[str]) -> TrialResult:
    """Skip, download or fail one trial; a host that gives no answer is added to ``dead_hosts``."""
    target = folder / f"{trial}.bvh"
    host = urllib.parse.urlsplit(url).netloc
    if target.exists() and _bvh_problem(target) is None:
        return TrialResult(trial, target, ALREADY_THERE)
    if host in dead_hosts:
        return TrialResult(trial, target, FAILED, f"not tried: {host} could not be reached")
    try:
        _download(url, target, timeout)
    except _Unreachable as err:
        dead_hosts.add(host)
        return TrialResult(trial, target, FAILED, str(err))
    except _Failed as err:
        return TrialResult(trial, target, FAILED, str(err))
    except OSError as err:  # network errors are _Failed by now: this is the local disk
        return TrialResult(trial, target, FAILED, f"cannot write {err.filename or target}: {_reason(err)}")
    return TrialResult(trial, target, DOWNLOADED)


def _download(url: str, target: Path, timeout: float) -> None:
    """Fetch ``url`` via ``target.part``, verify it, and rename it to ``target``."""
    part = target.with_name(target.name + ".part")
    _fetch(url, part, timeout)
    problem = _bvh_problem(part)
    if problem is not None:
        part.unlink()
        raise _Failed(f"{url} is not a usable BVH file ({problem}); nothing was kept")
    os.replace(part, target)


def _bvh_problem(path: Path) -> str | None:
    """Why ``path`` is not a usable CMU trial, or None if it parses with a known layout."""
    try:
        motion = read_bvh(path)
        detect_layout(motion.skeleton.names, str(path))
    except DualgaitInputError as err:
        return err.why if err.line is None else f"line {err.line}: {err.why}"
    if motion.n_frames < 2:
        return f"{motion.n_frames} frames; a CMU trial has a T-pose frame and then the capture"
    return None


def _fetch(url: str, part: Path, timeout: float) -> None:
    """Download ``url`` into ``part``, continuing from its current size where the server allows."""
    offset = part.stat().st_size if part.exists() else 0
    try:
        resp = _open(url, offset, timeout)
    except urllib.error.HTTPError as err:
        err.close()
        if err.code == 416 and offset:
            if _content_range(err.headers.get("Content-Range"))[1] == offset:
                return  # the partial file already holds every byte
            part.unlink()  # it is longer than the file, or the server will not say: start over
            return _fetch(url, part, timeout)
        if err.code == 404:
            raise _Failed(f"not found (HTTP 404): {url}") from None
        raise _Failed(f"HTTP {err.code} {err.reason}: {url}") from None
    with resp:
        start, total = _body_range(resp)
        if start not in (0, offset):
            part.unlink()
            raise _Failed(f"{url} answered with a byte range that does not start at {offset}; "
                          "run again to start over")
        with open(part, "ab" if start else "wb") as fh:  # 200 to a Range request: start over
            _copy(resp, fh, url)
    size = part.stat().st_size
    if total is not None and size != total:
        raise _Failed(f"connection to {url} closed after {size} of {total} bytes; run again to resume")


def _open(url: str, offset: int, timeout: float) -> http.client.HTTPResponse:
    """GET ``url`` from byte ``offset``; HTTP error statuses raise urllib's ``HTTPError``."""
    headers = {"User-Agent": f"dualgait/{package_version()}"}
    if offset:
        headers["Range"] = f"bytes={offset}-"
    try:
        return urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=timeout)
    except urllib.error.HTTPError:
        raise
    except urllib.error.URLError as err:
        raise _Unreachable(f"cannot reach {url}: {_reason(err.reason)}") from None
    except (OSError, http.client.HTTPException) as err:  # e.g. a timeout waiting for the answer
        raise _Unreachable(f"cannot reach {url}: {_reason(err)}") from None


def _body_range(resp: http.client.HTTPResponse) -> tuple[int | None, int | None]:
    """(first byte, total file size) of a response body; None where the server does not say."""
    if resp.status == 206:
        return _content_range(resp.headers.get("Content-Range"))
    length = resp.headers.get("Content-Length", "")
    return 0, int(length) if length.isdigit() else None


def _content_range(value: str | None) -> tuple[int | None, int | None]:
    """(first byte, total) of a ``Content-Range`` header such as ``bytes 0-99/1000``."""
    m = _CONTENT_RANGE.fullmatch((value or "").strip())
    if m is None:
        return None, None
    return (None if m[1] is None else int(m[1])), (None if m[2] == "*" else int(m[2]))


def _copy(resp: http.client.HTTPResponse, fh: BinaryIO, url: str) -> None:
    """Append the response body to ``fh``; a network failure keeps what arrived, to resume."""
    while True:
        try:
            chunk = resp.read(CHUNK)
        except (OSError, http.client.HTTPException) as err:
            raise _Failed(f"connection to {url} lost: {_reason(err)}; run again to resume") from None
        if not chunk:
            return
        fh.write(chunk)


def _reason(err: BaseException | str) -> str:
    """A short human reason for a network or file error."""
    if isinstance(err, OSError) and err.strerror:
        return err.strerror
    return str(err) or type(err).__name__
