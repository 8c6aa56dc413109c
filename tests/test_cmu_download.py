"""``dualgait data cmu``: real CMU files served from 127.0.0.1, with Range support."""

from __future__ import annotations

import re
import shutil
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from types import SimpleNamespace

import pytest
from dualgait.cli import main
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.download import ALREADY_THERE, DOWNLOADED, FAILED, download_cmu, url_template


def _path(trial: str) -> str:
    """Where the test server keeps a trial: the mirror's data/SSS/TRIAL.bvh layout."""
    return f"/data/{int(trial.split('_')[0]):03d}/{trial}.bvh"


@pytest.fixture
def server():
    """A local HTTP server: ``files`` maps paths to bytes; ``requests`` logs (path, Range)."""
    state = SimpleNamespace(files={}, ranges=True, cut={}, requests=[])

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self):
            asked = self.headers.get("Range")
            state.requests.append((self.path, asked))
            body = state.files.get(self.path)
            if body is None:
                self.send_error(404)
                return
            m = re.fullmatch(r"bytes=(\d+)-", asked or "")
            start = int(m[1]) if m and state.ranges else 0
            if start >= len(body) > 0:
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(body)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            self.send_response(206 if start else 200)
            if start:
                self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
            self.send_header("Content-Length", str(len(body) - start))
            self.end_headers()
            self.wfile.write(body[start:start + state.cut.pop(self.path, len(body))])

        def log_message(self, *args):
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, args=(0.01,), daemon=True)
    thread.start()
    state.url = f"http://127.0.0.1:{httpd.server_address[1]}/data"
    yield state
    httpd.shutdown()
    httpd.server_close()
    thread.join()


def _serve(server, cmu_dir: Path, *trials: str) -> dict[str, bytes]:
    data = {t: (cmu_dir / f"{t}.bvh").read_bytes() for t in trials}
    server.files.update({_path(t): b for t, b in data.items()})
    return data


def _get(server, out: Path, *trials: str, **kw):
    results = download_cmu(trials, out, base_url=server.url, timeout=5, progress=False, **kw)
    return {r.trial: r for r in results}


def test_downloads_exact_bytes_under_the_mirror_layout(server, cmu_dir, tmp_path):
    data = _serve(server, cmu_dir, "02_01", "07_01")
    got = _get(server, tmp_path, "02_01", "7_1")
    assert {t: r.status for t, r in got.items()} == {"02_01": DOWNLOADED, "07_01": DOWNLOADED}
    for t, body in data.items():
        assert (tmp_path / f"{t}.bvh").read_bytes() == body
    assert sorted(p.name for p in tmp_path.iterdir()) == ["02_01.bvh", "07_01.bvh"]
    assert server.requests == [("/data/002/02_01.bvh", None), ("/data/007/07_01.bvh", None)]


def test_url_template_from_the_environment(server, cmu_dir, tmp_path, monkeypatch):
    body = (cmu_dir / "02_01.bvh").read_bytes()
    server.files["/flat/2-02_01.bvh"] = body
    monkeypatch.setenv("DUALGAIT_CMU_URL", server.url.replace("/data", "/flat/{subject}-{trial}.bvh"))
    [r] = download_cmu(["02_01"], tmp_path, timeout=5, progress=False)
    assert r.status == DOWNLOADED and r.path.read_bytes() == body
    assert url_template(None).endswith("/flat/{subject}-{trial}.bvh")
    monkeypatch.delenv("DUALGAIT_CMU_URL")
    assert url_template(None) == \
        "https://raw.githubusercontent.com/una-dinosauria/cmu-mocap/master/data/{subject:03d}/{trial}.bvh"


def test_truncated_file_fails_verification_and_leaves_nothing(server, cmu_dir, tmp_path):
    body = (cmu_dir / "08_01.bvh").read_bytes()
    server.files[_path("08_01")] = body[:len(body) // 2]
    r = _get(server, tmp_path, "08_01")["08_01"]
    assert r.status == FAILED and "not a usable BVH" in r.why and "truncated" in r.why
    assert list(tmp_path.iterdir()) == []


def test_resumes_a_partial_file_with_a_range_request(server, cmu_dir, tmp_path):
    body = _serve(server, cmu_dir, "02_01")["02_01"]
    half = len(body) // 2
    (tmp_path / "02_01.bvh.part").write_bytes(body[:half])
    assert _get(server, tmp_path, "02_01")["02_01"].status == DOWNLOADED
    assert server.requests == [(_path("02_01"), f"bytes={half}-")]
    assert (tmp_path / "02_01.bvh").read_bytes() == body
    assert not (tmp_path / "02_01.bvh.part").exists()


def test_a_dropped_connection_keeps_the_part_and_the_next_run_resumes(server, cmu_dir, tmp_path):
    body = _serve(server, cmu_dir, "07_01")["07_01"]
    server.cut[_path("07_01")] = 100_000
    r = _get(server, tmp_path, "07_01")["07_01"]
    assert r.status == FAILED and f"closed after 100000 of {len(body)} bytes" in r.why
    assert (tmp_path / "07_01.bvh.part").read_bytes() == body[:100_000]
    assert not (tmp_path / "07_01.bvh").exists()
    assert _get(server, tmp_path, "07_01")["07_01"].status == DOWNLOADED
    assert server.requests[-1] == (_path("07_01"), "bytes=100000-")
    assert (tmp_path / "07_01.bvh").read_bytes() == body


def test_a_server_ignoring_range_restarts_from_scratch(server, cmu_dir, tmp_path):
    body = _serve(server, cmu_dir, "02_01")["02_01"]
    server.ranges = False
    (tmp_path / "02_01.bvh.part").write_bytes(b"junk " * 1000)
    assert _get(server, tmp_path, "02_01")["02_01"].status == DOWNLOADED
    assert server.requests == [(_path("02_01"), "bytes=5000-")]
    assert (tmp_path / "02_01.bvh").read_bytes() == body


@pytest.mark.parametrize("extra, requests", [(b"", 1), (b"junk", 2)])
def test_416_finishes_a_complete_part_or_starts_over(server, cmu_dir, tmp_path, extra, requests):
    body = _serve(server, cmu_dir, "02_01")["02_01"]
    (tmp_path / "02_01.bvh.part").write_bytes(body + extra)
    assert _get(server, tmp_path, "02_01")["02_01"].status == DOWNLOADED
    assert [rng for _, rng in server.requests] == [f"bytes={len(body) + len(extra)}-", None][:requests]
    assert (tmp_path / "02_01.bvh").read_bytes() == body


def test_skips_a_file_already_there_and_replaces_a_broken_one(server, cmu_dir, tmp_path):
    data = _serve(server, cmu_dir, "02_01", "07_01")
    shutil.copy(cmu_dir / "02_01.bvh", tmp_path / "02_01.bvh")
    (tmp_path / "07_01.bvh").write_text("HIERARCHY\nbroken\n")
    got = _get(server, tmp_path, "02_01", "07_01")
    assert got["02_01"].status == ALREADY_THERE and got["07_01"].status == DOWNLOADED
    assert [p for p, _ in server.requests] == [_path("07_01")]
    assert (tmp_path / "07_01.bvh").read_bytes() == data["07_01"]


def test_cli_reports_each_failure_and_downloads_the_rest(server, cmu_dir, tmp_path, capsys):
    body = _serve(server, cmu_dir, "02_01")["02_01"]
    server.files[_path("08_01")] = (cmu_dir / "08_01.bvh").read_bytes()[:50_000]
    out = tmp_path / "out"
    argv = ["data", "cmu", "99_99", "02_01", "08_01", "--out", str(out), "--base-url", server.url]
    assert main(argv) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert err == [f"dualgait: error: 99_99: not found (HTTP 404): {server.url}/099/99_99.bvh",
                   err[1]]
    assert err[1].startswith(f"dualgait: error: 08_01: {server.url}/008/08_01.bvh is not a usable BVH")
    assert cap.out.strip() == f"{out}: 1 downloaded, 0 already there, 2 failed"
    assert sorted(p.name for p in out.iterdir()) == ["02_01.bvh"]
    assert (out / "02_01.bvh").read_bytes() == body
    assert main(["data", "cmu", "02_01", *argv[5:]]) == 0
    assert capsys.readouterr().out.strip() == f"{out}: 0 downloaded, 1 already there, 0 failed"


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_server_is_one_line_and_status_2(tmp_path, capsys):
    url = f"http://127.0.0.1:{_closed_port()}/data"
    assert main(["data", "cmu", "02_01", "--out", str(tmp_path), "--base-url", url]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"dualgait: error: 02_01: cannot reach {url}/002/02_01.bvh: ")
    assert list(tmp_path.iterdir()) == []


def test_after_an_unreachable_server_the_rest_are_not_tried(tmp_path):
    url = f"http://127.0.0.1:{_closed_port()}"
    results = download_cmu(["02_01", "07_01"], tmp_path, base_url=url, timeout=5, progress=False)
    assert [r.status for r in results] == [FAILED, FAILED]
    assert "cannot reach" in results[0].why and results[1].why.startswith("not tried: 127.0.0.1:")


def test_a_silent_server_times_out(tmp_path):
    with socket.socket() as s:  # listens, so connecting works, but never answers
        s.bind(("127.0.0.1", 0))
        s.listen()
        url = f"http://127.0.0.1:{s.getsockname()[1]}"
        [r] = download_cmu(["02_01"], tmp_path, base_url=url, timeout=0.3, progress=False)
    assert r.status == FAILED and r.why == f"cannot reach {url}/002/02_01.bvh: timed out"


@pytest.mark.parametrize("argv, needle", [
    (["35-01"], "bad TRIAL '35-01'"),
    (["35_01", "x_1"], "bad TRIAL 'x_1'"),
    (["35_01", "--base-url", "http://h/{subj}.bvh"], "unknown placeholder {subj}"),
    (["35_01", "--base-url", "ftp://h/data"], "must start with http"),
    (["35_01", "--timeout", "0"], "--timeout"),
])
def test_bad_arguments_are_one_line_and_fetch_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    assert main(["data", "cmu", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dualgait: error: ") and needle in err and err.count("\n") == 1
    assert not out.exists()


def test_parse_errors_are_input_errors():
    with pytest.raises(DualgaitInputError, match="bad TRIAL"):
        download_cmu(["1234_01"], "unused", progress=False)


def test_help(capsys):
    for argv in (["data", "--help"], ["data", "cmu", "--help"]):
        with pytest.raises(SystemExit) as ex:
            main(argv)
        assert ex.value.code == 0 and "usage: dualgait data" in capsys.readouterr().out
