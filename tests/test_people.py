"""People in real scenes: foreground, a moving camera refused, identities, `people`, track --person."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from dualgait.cli import main
from dualgait.render.errors import DualgaitInputError
from dualgait.track.association import FLAG_EDGE, FLAG_MERGED, FLAG_OCCLUDED, MultiPersonTracker
from dualgait.track.observe import from_folder, from_video
from dualgait.track.people import (
    PeopleSettings,
    candidates,
    find_people,
    select_people,
    split_merged,
    stacked,
)

W, H, FPS = 480, 320, 20


def _scene(rng, w=W, h=H):
    """A static textured scene: blurred noise with a few edges, like a street."""
    img = cv2.GaussianBlur(rng.integers(60, 190, (h, w, 3), dtype=np.uint8), (15, 15), 0)
    cv2.rectangle(img, (0, 0), (w, h // 4), (150, 120, 90), -1)  # a wall
    for x in range(20, w, 60):
        cv2.rectangle(img, (x, 10), (x + 25, h // 4 - 10), (60, 70, 80), -1)  # its windows
    return img


def _walker(img, x, foot, height, phase, colour):
    """A person-like figure: head, torso and two swinging legs, ``height`` pixels tall."""
    x, foot, h = int(x), int(foot), height
    head = max(2, h // 14)
    hip = foot - int(0.47 * h)
    cv2.circle(img, (x, foot - h + head), head, colour, -1)
    cv2.rectangle(img, (x - h // 10, foot - h + 2 * head), (x + h // 10, hip), colour, -1)
    swing = int(0.22 * h * np.sin(phase))
    for s in (swing, -swing):
        cv2.line(img, (x, hip), (x + s, foot), colour, max(2, h // 12))


def _write(path, frames, fps=FPS):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, frames[0].shape[1::-1])
    for f in frames:
        writer.write(f)
    writer.release()
    return path


def _crossing(tmp_path, n=90, lighting_at=None, drift=0.0, noise=0.0):
    """Two walkers crossing in opposite directions, the nearer one in front; optional light change,
    optional slow drift of the exposure (a gain from 1 - drift to 1 + drift over the clip), optional
    sensor noise (its sigma in levels)."""
    rng = np.random.default_rng(0)
    scene = _scene(rng)
    frames = []
    for i in range(n):
        f = scene.copy()
        if lighting_at is not None and i >= lighting_at:
            f = cv2.convertScaleAbs(f, alpha=1.35, beta=10)
        t = i / n
        _walker(f, 40 + t * 400, 250, 110, i * 0.6, (40, 40, 200))  # red, left to right, behind
        _walker(f, 440 - t * 400, 262, 118, i * 0.6 + 1, (200, 80, 30))  # blue, right to left, in front
        if drift:
            f = cv2.convertScaleAbs(f, alpha=1 - drift + 2 * drift * t)
        if noise:
            f = np.clip(f + rng.normal(0, noise, f.shape), 0, 255).astype(np.uint8)
        frames.append(f)
    return _write(tmp_path / "crossing.avi", frames)


@pytest.fixture(scope="module")
def crossing(tmp_path_factory):
    path = _crossing(tmp_path_factory.mktemp("crossing"))
    return path, find_people(path, progress=False)


def test_two_walkers_keep_their_identities_through_a_crossing(crossing):
    _, people = crossing
    assert len(people.people) == 2, [(p.id, p.frames[0], p.frames[-1]) for p in people.people]
    directions = sorted(p.image_motion(people.fps)["direction"] for p in people.people)
    assert directions == ["left to right", "right to left"]
    for p in people.people:
        foot_x = p.boxes[:, 0] + p.boxes[:, 2] / 2
        # one identity from one side to the other: it starts and ends where that walker does
        assert len(p.frames) >= 80 and abs(foot_x[-1] - foot_x[0]) > 300
        left_to_right = p.image_motion(people.fps)["direction"] == "left to right"
        assert (foot_x[-1] > foot_x[0]) == left_to_right
        flagged = [i for i, f in enumerate(p.flags) if FLAG_MERGED in f or FLAG_OCCLUDED in f]
        # they meet in the middle: those frames are flagged, the rest usable
        assert flagged and all(25 <= p.frames[i] <= 65 for i in flagged)
        assert p.usable.sum() >= 60
        assert 95 <= p.pixel_height <= 130


def test_a_person_s_observation_is_their_silhouettes_with_flags(crossing):
    _, people = crossing
    p = people.people[0]
    obs = people.observation(p.id)
    assert len(obs.masks) == len(p.frames) and obs.fps == pytest.approx(FPS)
    assert {i for i, f in enumerate(p.flags) if f} <= set(obs.flags)
    ok = obs.valid
    assert ok.sum() >= 55 and not obs.masks[~ok].any()
    heights = np.array([np.ptp(np.flatnonzero(m.any(axis=1))) + 1 for m in obs.masks[ok]])
    assert np.median(heights) == pytest.approx(p.pixel_height, rel=0.1)


def test_whom_to_track(crossing):
    _, people = crossing
    default = select_people(people)[0]
    assert default.usable.sum() == max(p.usable.sum() for p in people.people)
    right = max(people.people, key=lambda p: p.boxes[0, 0])
    x, y, w, h = right.boxes[np.flatnonzero(right.usable)[0]]
    assert select_people(people, roi=(x - 10, y - 10, w + 20, h + 20))[0].id == right.id
    assert len(select_people(people, all_people=True)) == 2
    with pytest.raises(DualgaitInputError, match="no person 7"):
        select_people(people, person_id=7)
    with pytest.raises(DualgaitInputError, match="no person in the region"):
        people.person_in((0, 0, 20, 20))
    # a region drawn on one frame picks whoever is there then, even where the two cross later
    for p in people.people:
        f = int(p.frames[len(p.frames) // 4])
        i = int(np.flatnonzero(p.frames == f)[0])
        bx, by, bw, bh = p.boxes[i]
        assert select_people(people, roi=(bx, by, bw, bh), roi_frame=f)[0].id == p.id
        with pytest.raises(DualgaitInputError, match=f"at frame {f + 200}"):
            people.person_in((bx, by, bw, bh), f + 200)  # nobody there seconds after the video


def test_a_region_picks_a_track_not_taken_for_a_person():
    """A region is the user's word: a followed track the checks left out (``others``) is found
    there, while the default choice and --all-people only take listed people."""
    import dataclasses

    from dualgait.track.people import People, Person

    def person(pid, x):
        n = 40
        boxes = np.column_stack([np.full(n, x), np.full(n, 50.0), np.full(n, 30.0), np.full(n, 90.0)])
        return Person(pid, np.arange(n), boxes, np.zeros((n, 2)), [[] for _ in range(n)], 0.0)

    people = People("v.avi", 20.0, (320, 240), 40, 1.0, [person(1, 20.0)], [], (90.0, 0.0))
    people = dataclasses.replace(people, others=[person(2, 200.0)])
    assert people.person_in((195, 45, 40, 100)).id == 2
    assert people.person_in((195, 45, 40, 100), frame=10).id == 2
    assert [p.id for p in select_people(people, all_people=True)] == [1]
    assert select_people(people)[0].id == 1


def test_people_command_writes_json_and_contact_sheet(crossing, tmp_path, capsys):
    path, _ = crossing
    assert main(["people", str(path), "--out", str(tmp_path / "p"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "person 1:" in printed and "person 2:" in printed
    data = json.loads((tmp_path / "p" / "people.json").read_text())
    assert [p["id"] for p in data["people"]] == [1, 2]
    rec = data["people"][0]
    assert {"first_frame", "last_frame", "usable_frames", "pixel_height", "image_motion"} <= set(rec)
    assert len(rec["frames"]) == rec["last_frame"] - rec["first_frame"] + 1
    assert {"box", "flags", "foot", "velocity_px_s", "height_rate_px_s"} <= set(rec["frames"][0])
    speeds = [f["velocity_px_s"][0] for f in rec["frames"][10:-10]]
    direction = rec["image_motion"]["direction"]
    assert np.median(speeds) * (1 if direction == "left to right" else -1) > 50  # ~90 px/s synthetic
    sheet = cv2.imread(str(tmp_path / "p" / "people.png"))
    assert sheet is not None and sheet.shape[0] > H  # frames and one strip per person


def test_people_measure_the_camera_elevation_and_track_uses_it(tracking_model, tmp_path, capsys):
    """Three walkers at different distances from a camera whose horizon lies at row 40: their
    heights fall with their feet's rows as (foot - 40) x 0.6, which the people path reads as the
    camera's elevation (atan(120 / f), 19 deg at the assumed focal length); ``track`` tracks at it
    and says that the 0 deg model is not made for it; the level crossing measures none."""
    from dualgait.track.placement import default_focal

    rng = np.random.default_rng(1)
    scene, frames = _scene(rng), []
    for i in range(60):
        f = scene.copy()
        for k, foot in enumerate((150, 220, 300)):
            _walker(f, 30 + 150 * k + 2.5 * i, foot, int(0.6 * (foot - 40)), i * 0.6 + k,
                    (40 + 70 * k, 40, 200 - 60 * k))
        frames.append(f)
    path = _write(tmp_path / "elevated.avi", frames)
    _, model_path = tracking_model
    out = tmp_path / "all"
    assert main(["track", str(model_path), str(path), "--out", str(out), "--all-people",
                 "--particles", "20", "--algorithm", "alg1", "--quiet"]) == 0
    said = capsys.readouterr()
    expected = np.degrees(np.arctan((H / 2 - 40) / default_focal((W, H))))
    measured = json.loads((out / "people.json").read_text())["camera_elevation"]
    # the boxes of drawn figures are a few pixels off the formula: within 3 deg of it
    assert measured["elevation_deg"] == pytest.approx(expected, abs=3.0) and measured["people"] == 3
    assert f"camera elevation {round(measured['elevation_deg'], 1):g} deg" in said.out
    assert "trained at 0 deg elevation" in said.err
    from dualgait.track.result import load_result
    result = load_result(out / "person_1")
    assert result.meta["elevation_deg"] == pytest.approx(measured["elevation_deg"], abs=0.06)
    assert main(["track", str(model_path), str(path), "--out", str(tmp_path / "level"), "--person", "1",
                 "--elevation", "0", "--particles", "20", "--algorithm", "alg1", "--quiet"]) == 0
    level = load_result(tmp_path / "level")
    assert level.meta["elevation_deg"] == 0.0  # the user's word wins, for the tracker ...
    # ... and for the camera fitted to place the estimate: pulled towards level (6 deg against 13
    # with the measured 19 as its prior, on a smaller model)
    assert abs(level.meta["placement"]["pitch_deg"]) < abs(result.meta["placement"]["pitch_deg"]) - 5
    assert "camera elevation" not in capsys.readouterr().out


def test_a_level_crossing_measures_no_elevation(crossing, tmp_path, capsys):
    path, people = crossing
    assert people.camera_elevation is None  # two walkers' feet on rows 12 px apart
    assert main(["people", str(path), "--out", str(tmp_path / "p"), "--quiet"]) == 0
    assert "the people do not measure it" in capsys.readouterr().out
    assert json.loads((tmp_path / "p" / "people.json").read_text())["camera_elevation"] is None


def test_lighting_change_is_flagged_and_no_person(tmp_path):
    path = _crossing(tmp_path, lighting_at=30)
    people = find_people(path, progress=False)
    assert people.lighting_frames and min(people.lighting_frames) == 30
    assert len(people.people) == 2  # the lit wall and windows are not people
    for p in people.people:
        lit = [f for f, fl in zip(p.frames, p.flags) if any("lighting" in x for x in fl)]
        assert 30 in lit


def test_a_slow_drift_of_the_exposure_is_no_lighting_change(tmp_path):
    """A camera's exposure drifting over a clip (here -10 % to +10 %, a frame-to-frame change of
    0.2 %) puts the first frames' light 10 % off the background's (a median over the clip): no
    frame is a lighting change, and both walkers, in view from the first frame, are followed from
    it, not re-learnt into the background."""
    people = find_people(_crossing(tmp_path, drift=0.1), progress=False)
    assert not people.lighting_frames
    assert len(people.people) == 2
    assert all(p.frames[0] <= 2 and p.usable[:10].all() for p in people.people)


def test_a_noisy_camera_is_learnt_from_its_own_frames(tmp_path):
    """Sensor noise (12 levels, before the codec smooths some) is more than a background seeded by
    one image allows (MOG2's least variance): the first frame would be foreground everywhere, "a
    lighting change", and the walkers in it re-learnt into the background. Seeded by the frames
    themselves, neither."""
    people = find_people(_crossing(tmp_path, noise=12.0), progress=False)
    assert not people.lighting_frames
    assert len(people.people) == 2
    assert all(p.frames[0] <= 2 and p.usable[:10].all() for p in people.people)


def test_a_slow_walker_in_a_short_clip_is_not_taught_as_background(tmp_path):
    """A walker crossing 80 pixels in two seconds covers the pixels of their torso in a quarter of
    the frames the background's seed is the median of: taught by those frames as they are, MOG2
    takes the clothes for a mode of the background there and the body comes out with holes (a
    third of it lost in the worst frame). The passer is kept out of what the frames teach."""
    rng = np.random.default_rng(0)
    scene = _scene(rng)
    frames, truth = [], []
    for i in range(40):
        frame, drawn = scene.copy(), np.zeros((H, W), np.uint8)
        for img, colour in ((frame, (40, 40, 200)), (drawn, 255)):
            _walker(img, 200 + 2 * i, 250, 110, 0.3 * i, colour)
        frames.append(frame)
        truth.append(drawn > 0)
    people = find_people(_write(tmp_path / "slow.avi", frames), progress=False)
    assert len(people.people) == 1
    p = people.people[0]
    assert p.usable.all()
    recall = [(p.frame_mask(i, (W, H)) & truth[f]).sum() / truth[f].sum() for i, f in enumerate(p.frames)]
    assert min(recall) >= 0.95


def test_panning_camera_is_refused_in_one_line_and_masks_still_work(tmp_path, capsys):
    rng = np.random.default_rng(1)
    still = _scene(rng, 900, H)
    frames = []
    for i in range(60):  # the crop window slides 6 px a frame across the photo; a walker in it
        f = still[:, i * 6: i * 6 + W].copy()
        _walker(f, 100 + i * 3, 260, 110, i * 0.6, (40, 40, 200))
        frames.append(np.ascontiguousarray(f))
    path = _write(tmp_path / "pan.avi", frames)
    assert main(["people", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "camera moves" in err and "folder of masks" in err
    assert not (tmp_path / "out").exists()
    with pytest.raises(DualgaitInputError, match="camera moves"):  # the single-silhouette video path too
        from_video(path)
    masks = tmp_path / "masks"
    masks.mkdir()
    for i in range(5):  # the same walk, segmented by something else: accepted as a folder
        m = np.zeros((H, W), np.uint8)
        _walker(m, 100 + i * 3, 260, 110, i * 0.6, 255)
        cv2.imwrite(str(masks / f"{i:03d}.png"), m)
    assert from_folder(masks).valid.all()


def test_video_without_people_says_so(tmp_path, capsys, tracking_model):
    rng = np.random.default_rng(2)
    scene = _scene(rng)
    frames = [cv2.add(scene, rng.integers(0, 6, scene.shape, dtype=np.uint8)) for _ in range(40)]
    path = _write(tmp_path / "empty.avi", frames)
    assert main(["people", str(path), "--out", str(tmp_path / "p"), "--quiet"]) == 0
    assert "no person found" in capsys.readouterr().out
    assert json.loads((tmp_path / "p" / "people.json").read_text())["people"] == []
    _, model_path = tracking_model
    assert main(["track", str(model_path), str(path), "--out", str(tmp_path / "t"), "--quiet"]) == 2
    assert "no person found" in capsys.readouterr().err
    assert main(["track", str(model_path), str(path), "--out", str(tmp_path / "t"), "--quiet",
                 "--roi-frame", "3"]) == 2
    err = capsys.readouterr().err
    assert "--roi-frame goes with --roi" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()


def test_track_all_people_one_result_each(tracking_model, tmp_path, capsys):
    path = _crossing(tmp_path, n=36)
    _, model_path = tracking_model
    out = tmp_path / "all"
    assert main(["track", str(model_path), str(path), "--out", str(out), "--all-people",
                 "--particles", "20", "--algorithm", "alg1", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["people.json", "person_1", "person_2", "report.html"]
    for pid in (1, 2):
        assert (out / f"person_{pid}" / "result.npz").is_file()
    assert "person_1" in capsys.readouterr().out
    assert main(["track", str(model_path), str(path), "--out", str(tmp_path / "x"), "--person", "9",
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no person 9 (people: 1, 2)" in err[0]
    assert main(["track", str(model_path), str(out / "person_1" / "silhouettes"), "--out",
                 str(tmp_path / "x"), "--person", "1", "--quiet"]) == 2
    assert "need a video input" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["track", str(model_path), str(path), "--out", str(out / "x"), "--person", "1",
                 "--roi", "0", "0", "9", "9"]) == 2  # one way of choosing at a time
    assert "not allowed with argument --person" in capsys.readouterr().err


def _side_by_side(gap: float, h: int = 110) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[float]]:
    """Two walkers, their centres ``gap`` heights apart, joined by a hand at arm height: the
    candidate's box (x, y, w, h) and crop, each walker's own mask in that crop, and their
    centre columns."""
    xs, own = [70.0, 70.0 + gap * h], []
    for x, phase in zip(xs, (0.3, 1.9)):
        img = np.zeros((160, 260), np.uint8)
        _walker(img, x, 140, h, phase, 255)
        own.append(img > 0)
    hand = np.zeros((160, 260), np.uint8)
    cv2.line(hand, (int(xs[0]), 140 - int(0.6 * h)), (int(xs[1]), 140 - int(0.6 * h)), 255, 3)
    mask = own[0] | own[1] | (hand > 0)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    box = np.array([cols[0], rows[0], cols[-1] + 1 - cols[0], rows[-1] + 1 - rows[0]], float)
    window = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    return box, mask[window], [m[window] for m in own], xs


def _in_crop(part: tuple[np.ndarray, np.ndarray], box: np.ndarray) -> np.ndarray:
    """A part's mask placed back in the candidate's crop of ``box``."""
    b, c = part
    out = np.zeros((int(box[3]), int(box[2])), bool)
    x, y = int(b[0] - box[0]), int(b[1] - box[1])
    out[y:y + c.shape[0], x:x + c.shape[1]] = c
    return out


def test_two_people_side_by_side_in_one_candidate_are_cut_apart():
    """A candidate holding two followed people hand in hand is cut at the empty column between
    them: each part holds all of one walker and nothing of the other, its box trimmed to it."""
    s, h = PeopleSettings(), 110
    box, crop, own, xs = _side_by_side(0.55)
    predicted = np.array([[x - 0.25 * h, box[1], 0.5 * h, h] for x in xs])
    parts = split_merged([(box, crop)], predicted, s)
    assert len(parts) == 2
    for k, (b, c) in enumerate(parts):
        assert c.shape == (b[3], b[2]) and c.any(axis=0)[[0, -1]].all() and c.any(axis=1)[[0, -1]].all()
        back = _in_crop((b, c), box)
        assert (back & own[k]).sum() == own[k].sum() and not (back & own[1 - k]).any()
    assert sum(c.sum() for _, c in parts) == crop.sum()  # every pixel in one part or the other
    # one person predicted there, or none of the same size: left whole
    for pred in (predicted[:1], np.array([predicted[0], [xs[1] - 10, box[1] + 80, 20, 0.3 * h]])):
        assert len(split_merged([(box, crop)], pred, s)) == 1


def test_one_in_front_of_the_other_stays_one_candidate():
    """Where the two overlap (one walks in front of the other) no column between them is empty:
    no cut, the association flags the merge."""
    h = 110
    box, crop, _, xs = _side_by_side(0.2)
    predicted = np.array([[x - 0.25 * h, box[1], 0.5 * h, h] for x in xs])
    assert len(split_merged([(box, crop)], predicted, PeopleSettings())) == 1


def test_one_behind_the_other_seen_from_above_stays_two():
    """Seen from above, a person behind another stands just above them in the image: parts one
    above the other join as one body (split by a railing) unless two followed people are
    predicted there, one in each."""
    img = np.zeros((320, 240), np.uint8)
    _walker(img, 120, 150, 90, 0.5, 255)  # the one behind: feet at row 150
    _walker(img, 110, 290, 120, 1.5, 255)  # the nearer one: head from row 170
    fg = img > 0
    s = PeopleSettings()
    assert len(candidates(fg, s)) == 1  # 20 rows apart: within the join gap
    predicted = np.array([[95, 60, 50, 90], [80, 170, 60, 120]], float)
    found = candidates(fg, s, predicted=predicted)
    assert len(found) == 2
    tops = sorted(int(b[1]) for b, _ in found)
    assert abs(tops[0] - 60) <= 3 and abs(tops[1] - 170) <= 3
    assert len(candidates(fg, s, predicted=predicted[:1])) == 1  # one person followed there


def test_one_behind_the_other_touching_is_cut_at_a_row():
    """Seen from above, the feet of the one behind touch the head of the nearer one: one
    foreground part, no empty column. Two followed people predicted there, one above the other,
    cut it at the row between them, each part all of its own walker; where the nearer one's head
    is over the other's legs no row between them is empty, and it stays whole (a merge)."""
    s = PeopleSettings()
    for feet, parts in ((160, 2), (190, 1), (215, 1)):
        behind, nearer = np.zeros((320, 240), np.uint8), np.zeros((320, 240), np.uint8)
        _walker(behind, 120, feet, 90, 0.5, 255)
        _walker(nearer, 110, 290, 120, 1.5, 255)  # head from row 170
        fg = (behind > 0) | (nearer > 0)
        found = candidates(fg, s)
        assert len(found) == 1
        predicted = np.array([[95, feet - 90, 50, 90], [80, 170, 60, 120]], float)
        assert stacked(predicted, s.stack_overlap)
        cut = split_merged(found, predicted, s)
        assert len(cut) == parts, feet
        if parts == 2:
            (top_box, top), (low_box, low) = sorted(cut, key=lambda p: p[0][1])
            box = found[0][0]
            mine = [_in_crop(part, box) for part in ((top_box, top), (low_box, low))]
            own = [m[int(box[1]):int(box[1] + box[3]), int(box[0]):int(box[0] + box[2])] > 0
                   for m in (behind, nearer)]
            for k in range(2):  # each walker's pixels in its own part, but for the rows they share
                assert (mine[k] & own[k]).sum() >= 0.97 * own[k].sum()
                assert (mine[k] & own[1 - k] & ~own[k]).sum() <= 0.03 * own[1 - k].sum()
            assert top_box[1] + top_box[3] <= low_box[1]
    side = np.array([[40, 170, 60, 120], [85, 172, 60, 118]], float)  # side by side, a quarter shared
    assert not stacked(side, s.stack_overlap)


def test_walkers_side_by_side_keep_their_frames(tmp_path):
    """Two people who walk apart, then side by side hand in hand, then apart again: each keeps
    one identity, and the frames they walk joined are theirs, not flagged as merged."""
    rng = np.random.default_rng(1)
    scene, frames, n = _scene(rng), [], 80
    lead = 150 + 3.5 * np.arange(n)
    gap = np.interp(np.arange(n), [0, 15, 25, 55, 65, n], [130, 130, 70, 70, 130, 130])
    for i in range(n):
        f = scene.copy()
        _walker(f, lead[i], 262, 110, i * 0.6, (40, 40, 200))
        _walker(f, lead[i] - gap[i], 262, 110, i * 0.6 + 2, (200, 80, 30))
        if gap[i] <= 75:  # 0.64 of a height apart or closer: hand in hand
            cv2.line(f, (int(lead[i] - gap[i]), 196), (int(lead[i]), 196), (120, 60, 120), 4)
        frames.append(f)
    people = find_people(_write(tmp_path / "together.avi", frames), progress=False)
    assert len(people.people) == 2
    for p in people.people:
        assert p.frames[0] <= 3 and p.frames[-1] >= n - 3
        joined = (p.frames >= 25) & (p.frames < 55)
        assert p.usable[joined].mean() >= 0.9, [f for f, fl in zip(p.frames, p.flags) if fl]
        # one walker wide (legs 0.44 heights apart at most, and half the hand), not two (0.84)
        assert np.median(p.boxes[joined, 2]) <= 0.75 * 110
    first = max(people.people, key=lambda p: p.boxes[0, 0])
    x0, x1 = first.boxes[:, 0], first.boxes[:, 0] + first.boxes[:, 2]
    ahead, behind = lead[first.frames], lead[first.frames] - gap[first.frames]
    assert np.all((x0 < ahead) & (ahead < x1) & (x0 > behind))  # the leader stays the leader


def test_forecast_is_where_established_people_are_expected_next():
    """The association's forecast: the next frame's predicted boxes of the people matched at
    least ``min_hits`` times, the filters unchanged by asking."""
    mot = MultiPersonTracker(10.0)
    hist = np.full((1, 48), 1 / 48, np.float32)
    for i in range(4):  # one walker moving 5 px a frame to the right
        mot.step(i, np.array([[100.0 + 5 * i, 50, 20, 60]]), hist, [[]])
        if i == 1:
            assert mot.forecast().shape == (0, 4)  # two matches: not yet established
    state = mot.active_[0].x.copy()
    (x, y, w, h), = mot.forecast()
    assert x == pytest.approx(120.0, abs=2.0) and y == pytest.approx(50, abs=1.0)
    assert (w, h) == (pytest.approx(20, abs=1.0), pytest.approx(60, abs=1.0))
    assert np.array_equal(mot.active_[0].x, state)


def test_tracker_rejects_a_bad_rate():
    with pytest.raises(ValueError, match="fps"):
        MultiPersonTracker(0)


@pytest.fixture(scope="module")
def vtest(shared_data):
    return find_people(shared_data / "real" / "video" / "vtest.avi", progress=False)


# Hand-checked on frames of vtest.avi (10 fps): the centre (x, y, full-size pixels) of one person in
# two frames at least 3 s apart, looked at side by side (same clothes, the walk in between); all four
# pass each other and two people standing at the lamp post between frames 140 and 180.
VTEST_IDENTITIES = {
    "white hat, light blue jacket, right to left": [(120, 707, 259), (200, 98, 182)],
    "brown jacket, jeans, from the lamp post down": [(150, 406, 235), (230, 523, 328)],
    "striped navy jumper, right to left": [(150, 607, 274), (220, 112, 217)],
    "black leather jacket, paper in hand, left to right": [(170, 536, 252), (200, 722, 302)],
}


def _who(people, frame, x, y):
    """The id of the person whose box holds (x, y) in ``frame`` (the nearest centre if several)."""
    best = None
    for p in people.people:
        hit = np.flatnonzero(p.frames == frame)
        if len(hit):
            bx, by, bw, bh = p.boxes[hit[0]]
            if bx - 5 <= x <= bx + bw + 5 and by - 5 <= y <= by + bh + 5:
                d = np.hypot(bx + bw / 2 - x, by + bh / 2 - y)
                best = min(best or (d, p.id), (d, p.id))
    return best and best[1]


# Hand-marked centres of everyone in view in three frames of vtest.avi (full-size pixels), among them
# in frame 600 a man standing still beside the tripod (655, 360) from frame 540 to 615; left out: a
# head entering at the bottom edge.
VTEST_EVERYONE = {
    200: [(95, 185), (233, 230), (500, 180), (687, 125), (712, 128), (632, 315), (722, 300)],
    400: [(287, 240), (603, 170), (715, 360)],
    600: [(197, 178), (582, 242), (686, 255), (475, 365), (655, 360)],
}


def test_vtest_everyone_in_view_is_listed_and_nobody_else(vtest):
    for frame, marks in VTEST_EVERYONE.items():
        ids = [_who(vtest, frame, x, y) for x, y in marks]
        assert None not in ids and len(set(ids)) == len(ids), (frame, ids)
        present = [p.id for p in vtest.people if frame in p.frames and
                   FLAG_EDGE not in p.flags[int(np.flatnonzero(p.frames == frame)[0])]]
        assert len(present) <= len(marks) + 1, (frame, present, ids)


def test_vtest_hand_checked_identities_survive_crossings(vtest):
    ids = {name: [_who(vtest, *pt) for pt in pts] for name, pts in VTEST_IDENTITIES.items()}
    for name, (a, b) in ids.items():
        assert a is not None and a == b, (name, a, b)
    assert len({a for a, _ in ids.values()}) == len(ids)  # four people, four identities


def test_vtest_people_are_on_the_ground_not_the_building(vtest):
    assert 8 <= len(vtest.people) <= 40
    assert not vtest.lighting_frames
    for p in vtest.people:
        foot = p.boxes[:, 1] + p.boxes[:, 3]
        cx = p.boxes[:, 0] + p.boxes[:, 2] / 2
        # the building's facade: feet above its base row, between its corners
        on_facade = (np.median(foot) < 95) & (310 < np.median(cx) < 600)
        assert not on_facade, p.id
        assert 25 <= p.pixel_height <= 180


def test_vtest_people_measure_a_camera_looking_down(vtest):
    """vtest.avi looks down at a plaza from a first floor: the horizon lies above the farthest
    ground it sees (the facade's base, row 95), and the people measure 10-45 deg with a spread
    that the assumed focal length dominates."""
    e = vtest.camera_elevation
    assert e is not None and e.n_people == len(vtest.people)
    assert 10 <= e.elevation_deg <= 45 and e.horizon_row < 95
    assert e.jackknife_deg < 2.0 < e.focal_spread_deg <= e.spread_deg <= 12.0


def test_demo_videos(shared_data):
    video = shared_data / "real" / "video"
    one = find_people(video / "demo1.mp4", progress=False)
    assert len(one.people) == 1 and one.people[0].usable.sum() >= 0.4 * one.n_frames
    assert one.people[0].image_motion(one.fps)["direction"] == "left to right"
    two = find_people(video / "demo4.mp4", progress=False)
    assert len(two.people) == 2
    first, second = sorted(two.people, key=lambda p: p.frames[0])
    assert first.frames[0] < 40 and second.frames[-1] > 190 and first.frames[-1] < second.frames[-1]
    assert all(p.usable.sum() >= 40 for p in two.people)
