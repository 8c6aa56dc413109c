"""Kill dualgait commands at random moments; what a re-run makes of the remains.

    python bench/kill.py [--seeds N] [--commands training,sequence,fit,track,demo] [--work DIR]
                         [--base REV]

Each command runs as ``dualgait`` in a session of its own, first cleanly (the
reference, and its time T), then once per seed and per way of killing it, with
SIGKILL sent at a seeded moment in (0.05 T, 0.9 T) to the whole process group or
to the main process alone. A case is *clean* when 5 s after the kill no process
of the run is alive (the pool workers die with the main process), the folder
left is either refused by its reader in one line or read as exactly the folder
it was before the kill or the reference (never a mixture of the two), and the
same command run again (without ``--force``) either finishes with the reference's files (array for
array, frame for frame, no temporaries left) or refuses in one
``dualgait: error:`` line with status 2. ``render training`` and ``render
sequence`` are killed over a finished folder of other settings (another
elevation, another motion), as in the issue; the others into a fresh folder.
``--base REV`` runs the same cases with that revision's code (unpacked as bench/fuzz.py
does), for a before/after count. ``tests/test_kill.py`` runs a few of these cases.
"""

from __future__ import annotations

import argparse
import importlib.util
import io
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CLI = "import sys; from dualgait.cli import main; sys.exit(main(sys.argv[1:]))"
ORPHAN_WAIT_S = 5.0
COMMANDS = ("training", "sequence", "fit", "track", "demo")
TEMP_MARK = ".dualgait-tmp"
_spec = importlib.util.spec_from_file_location("dualgait_compare_results",
                                               REPO / "bench" / "compare_results.py")
compare_results = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare_results)


@dataclass
class Scenario:
    """A command killed and re-run (``argv``, writing ``out``), its clean reference folder and,
    where given, the finished folder it is killed over (``start``, copied to ``out`` first)."""

    name: str
    argv: Callable[[Path], list[str]]  # out -> the command line
    reference: Path
    seconds: float  # the clean run's time
    start: Path | None = None
    reader: Callable[[Path], str] | None = None  # reads a folder: a digest of what it read
    ignore: set[str] = field(default_factory=set)  # JSON keys that differ between runs
    rerun: Callable[[Path], list[str]] | None = None  # the command run again (default: argv)


def run_cli(argv: list[str], timeout: float = 600.0) -> tuple[int, str, float]:
    """``dualgait ARGV`` in its own session: status, stderr and seconds."""
    t0 = time.monotonic()
    with tempfile.TemporaryFile() as err:
        proc = subprocess.run([sys.executable, "-c", CLI, *argv], stdout=subprocess.DEVNULL, stderr=err,
                              start_new_session=True, timeout=timeout)
        err.seek(0)
        text = err.read().decode(errors="replace")
    return proc.returncode, text, time.monotonic() - t0


def kill_at(argv: list[str], delay: float, group: bool) -> int:
    """Start ``dualgait ARGV`` in its own session, SIGKILL it (its group, or the main process
    alone) ``delay`` seconds later, reap it and return its pid (= its process group)."""
    proc = subprocess.Popen([sys.executable, "-c", CLI, *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        proc.wait(delay)
    except subprocess.TimeoutExpired:
        pass
    try:
        os.killpg(proc.pid, signal.SIGKILL) if group else proc.kill()
    except ProcessLookupError:
        pass
    proc.wait()
    return proc.pid


def alive_in_group(pgid: int) -> list[int]:
    """Pids of the live (not zombie) processes in process group ``pgid``, from /proc."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
        if fields[0] != "Z" and int(fields[2]) == pgid:
            out.append(int(entry.name))
    return out


def orphans_after(pgid: int, within: float = ORPHAN_WAIT_S) -> list[int]:
    """The processes of the group still alive ``within`` seconds from now (empty as soon as none)."""
    deadline = time.monotonic() + within
    while (alive := alive_in_group(pgid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return alive


def temporaries(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(f"*{TEMP_MARK}*"))


def differences(reference: Path, new: Path, ignore: set[str] = frozenset()) -> list[str]:
    """What differs between two output folders: their files, arrays and JSON (less times and
    paths, bench/compare_results.py) and every other file byte for byte (PNG frames...)."""
    def files(root: Path) -> set[str]:
        return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}

    ref, got = files(reference), files(new)
    out = [f"only in the reference: {n}" for n in sorted(ref - got)]
    out += [f"only in the new: {n}" for n in sorted(got - ref)]
    with redirect_stdout(io.StringIO()) as log:
        compare_results.compare_folders(reference, new, compare_results.TIMING_KEYS | set(ignore))
    out += [line for line in log.getvalue().splitlines() if line.startswith("DIFF")]
    for name in sorted(ref & got):
        if Path(name).suffix not in (".npz", ".json", ".bvh", ".csv", ".md", ".html") and \
                (reference / name).read_bytes() != (new / name).read_bytes():
            out.append(f"bytes differ: {name}")
    return out


def one_line_refusal(code: int, err: str) -> bool:
    lines = [line for line in err.splitlines() if line.strip()]
    return code == 2 and len(lines) == 1 and lines[0].startswith("dualgait: error: ")


def kill_case(sc: Scenario, out: Path, seed: int, group: bool) -> str:
    """One case: "" when clean, else what was wrong. ``out`` must not exist yet."""
    rng = np.random.default_rng(seed)
    delay = float(rng.uniform(0.05, 0.9)) * sc.seconds
    if sc.start is not None:
        shutil.copytree(sc.start, out)
    pgid = kill_at(sc.argv(out), delay, group)
    if left := orphans_after(pgid):
        for pid in left:  # do not leave them to the next case
            os.kill(pid, signal.SIGKILL)
        return f"processes {left} alive {ORPHAN_WAIT_S:.0f} s after the kill at {delay:.2f} s"
    if sc.reader is not None and out.exists():
        try:
            read = sc.reader(out)
        except ValueError as err:  # DualgaitInputError: refused, in a line naming the folder
            if "\n" in str(err) or str(out) not in str(err):
                return f"reader's refusal is not one line naming the folder: {err}"
        except Exception as err:  # noqa: BLE001 -- a crash of the reader is the finding
            return f"reader crashed on the killed folder: {type(err).__name__}: {err}"
        else:
            if read not in {sc.reader(sc.reference), sc.reader(sc.start or sc.reference)}:
                return f"reader accepted a folder killed at {delay:.2f} s that is neither the one " \
                       "before nor a finished one (a mixture)"
    code, err, _ = run_cli((sc.rerun or sc.argv)(out))
    if code != 0:
        return "" if one_line_refusal(code, err) else f"re-run: status {code}: {err.strip()[-300:]}"
    if temps := temporaries(out):
        return f"temporaries left after the re-run: {temps[:3]}"
    diff = differences(sc.reference, out, sc.ignore)
    return f"re-run differs from a clean run (kill at {delay:.2f} s): {diff[:3]}" if diff else ""


# ---------------------------------------------------------------- the scenarios


def _tiny_inputs(work: Path) -> tuple[list[str], list[str]]:
    """Four short synthesized walks and two shipped characters (folders for the demo)."""
    from dualgait.render.characters import default_characters

    motions, chars = work / "motions", work / "characters"
    if not motions.is_dir():
        code, err, _ = run_cli(["motions", "synth", "--out", str(motions), "--count", "4", "--cycles",
                                "2", "--seed", "3"])
        assert code == 0, err
        chars.mkdir()
        for c in default_characters()[:2]:
            shutil.copy(c, chars / c.name)
    return [str(p) for p in sorted(motions.glob("*.bvh"))], [str(p) for p in sorted(chars.iterdir())]


def _clean(work: Path, name: str, argv: Callable[[Path], list[str]]) -> tuple[Path, float]:
    out = work / "ref" / name
    if out.exists():
        shutil.rmtree(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    code, err, secs = run_cli(argv(out))
    assert code == 0, f"clean {name}: {err[-500:]}"
    return out, secs


def _digest(*arrays: np.ndarray) -> str:
    import hashlib

    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _read_training(folder: Path) -> str:
    """What ``fit`` reads of a training set."""
    from dualgait.render.dataset import load_training

    data = load_training(folder)
    return _digest(data.masks, data.hip2d, data.kinematics["positions"])


def _read_sequence(folder: Path) -> str:
    """What ``track --camera truth`` reads of a sequence folder."""
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import load_observation

    obs = load_observation(folder)
    cam = load_camera(folder / "truth.npz", len(obs.masks))
    return _digest(obs.masks, cam.K, cam.R, cam.t)


def scenarios(work: Path, commands: tuple[str, ...] = COMMANDS) -> list[Scenario]:
    """The clean runs (made here, in ``work/ref``; the demo's beside the others, in a thread)
    and the scenarios built on them."""
    from concurrent.futures import ThreadPoolExecutor

    motions, chars = _tiny_inputs(work)
    demo = lambda o: ["demo", "--quick", "--motions", str(Path(motions[0]).parent), "--characters",  # noqa: E731
                      str(Path(chars[0]).parent), "--out", str(o)]
    with ThreadPoolExecutor(1) as aside:
        demo_ref = aside.submit(_clean, work, "demo", demo) if "demo" in commands else None
        out = _scenarios(work, commands, motions, chars)
        if demo_ref is not None:
            out.append(Scenario("demo", demo, *demo_ref.result(), ignore={"reused"}))
    return out


def _scenarios(work: Path, commands: tuple[str, ...], motions: list[str], chars: list[str]
               ) -> list[Scenario]:
    train = ["render", "training", "--motions", *motions[:3], "--characters", chars[0], "--views", "4",
             "--poses", "10", "--workers", "2"]
    seq = ["render", "sequence", "--character", chars[1], "--fps", "15", "--size", "320", "240",
           "--distance", "7", "--orbit", "30:20"]
    out: list[Scenario] = []
    wanted = set(commands)
    if not wanted & {"training", "sequence", "fit", "track"}:
        return out
    base, _ = _clean(work, "train0", lambda o: [*train, "--out", str(o)]) \
        if wanted & {"training", "fit", "track"} else (None, 0.0)
    if "training" in wanted:
        again = lambda o: [*train, "--elevation", "30", "--out", str(o)]  # noqa: E731
        ref, secs = _clean(work, "train30", again)
        out.append(Scenario("render training --force --elevation 30 over another",
                            lambda o: [*again(o), "--force"], ref, secs, start=base,
                            reader=_read_training, rerun=again))
    seq0, _ = _clean(work, "seq0", lambda o: [*seq, "--motion", motions[0], "--out", str(o)]) \
        if wanted & {"sequence", "track"} else (None, 0.0)
    if "sequence" in wanted:
        argv = lambda o: [*seq, "--motion", motions[3], "--out", str(o)]  # noqa: E731
        ref, secs = _clean(work, "seq3", argv)
        out.append(Scenario("render sequence of another motion over another", argv, ref, secs,
                            start=seq0, reader=_read_sequence))
    if not wanted & {"fit", "track"}:
        return out
    fit = lambda o: ["fit", str(base), "--out", str(o / "model.npz"), "--plots", str(o / "plots"),  # noqa: E731
                     "--kernels", "6", "8", "--pixel-rank", "50"]
    model, secs = _clean(work, "fit", fit)
    if "fit" in wanted:
        out.append(Scenario("fit", fit, model, secs))
    if "track" in wanted:
        argv = lambda o: ["track", str(model / "model.npz"), str(seq0), "--camera", "truth", "--out",  # noqa: E731
                          str(o / "result"), "--particles", "40", "--quiet"]
        ref, secs = _clean(work, "track", argv)
        out.append(Scenario("track --camera truth", argv, ref, secs))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="kill moments per command and way (default 5)")
    ap.add_argument("--commands", default=",".join(COMMANDS))
    ap.add_argument("--work", default=None, help="work folder (default: a temporary one)")
    ap.add_argument("--base", default=None, help="run with this revision's code instead")
    args = ap.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="dualgait-kill-"))
    work.mkdir(parents=True, exist_ok=True)
    if args.base:  # this process's readers and every command it starts
        spec = importlib.util.spec_from_file_location("dualgait_fuzz", REPO / "bench" / "fuzz.py")
        fuzz = importlib.util.module_from_spec(spec)
        sys.modules["dualgait_fuzz"] = fuzz
        spec.loader.exec_module(fuzz)
        source = str(fuzz.base_source(args.base, work / f"base-{args.base[:10]}"))
        sys.path.insert(0, source)
        os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [source, os.environ.get("PYTHONPATH")]))
    rows = ["| command | cases | clean |", "|---|---:|---:|"]
    for k, sc in enumerate(scenarios(work, tuple(args.commands.split(",")))):
        clean = 0
        for seed in range(args.seeds):
            for group in (True, False):
                out = work / "cases" / f"{k}_{seed}_{'group' if group else 'main'}"
                if out.exists():
                    shutil.rmtree(out)
                why = kill_case(sc, out, seed, group)
                clean += not why
                print(f"{'ok ' if not why else 'BAD'} {sc.name} seed {seed} "
                      f"{'group' if group else 'main alone'}: {why or 'clean'}", file=sys.stderr, flush=True)
        rows.append(f"| {sc.name} | {2 * args.seeds} | {clean} |")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
