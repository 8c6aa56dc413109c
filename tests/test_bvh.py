"""BVH reading and writing: layouts, round trips and malformed files."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import format_bvh, parse_bvh, read_bvh, write_bvh

from tests.helpers import CHAIN_BVH

MB_ORDER = ("Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LeftToeBase RHipJoint RightUpLeg RightLeg "
            "RightFoot RightToeBase LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm "
            "LeftForeArm LeftHand LeftFingerBase LeftHandIndex1 LThumb RightShoulder RightArm "
            "RightForeArm RightHand RightFingerBase RightHandIndex1 RThumb").split()


def test_reads_every_shared_file_in_both_layouts(cmu_dir):
    mb, daz = sorted(cmu_dir.glob("*.bvh")), sorted((cmu_dir / "daz").glob("*.bvh"))
    assert len(mb) >= 40 and len(daz) >= 40
    for path in mb:
        m = read_bvh(path)
        assert list(m.skeleton.names) == MB_ORDER
        assert m.skeleton.n_channels == 96 and len(m.skeleton.end_sites) == 7
        assert m.skeleton.rotation_order(1) == "ZYX" and m.skeleton.rotation_order(0) == "ZYX"
        assert m.values.shape == (m.n_frames, 96) and m.fps == pytest.approx(120, abs=0.01)
    for path in daz:
        m = read_bvh(path)
        assert m.skeleton.n_joints == 43 and m.skeleton.n_channels == 132
        assert m.skeleton.rotation_order(1) == "ZXY" and len(m.skeleton.end_sites) == 14


def _roundtrip(motion, tmp_path):
    path = tmp_path / "out.bvh"
    write_bvh(motion, path)
    back = read_bvh(path)
    assert back.skeleton.names == motion.skeleton.names
    assert back.skeleton.channels == motion.skeleton.channels
    np.testing.assert_allclose(back.skeleton.offsets, motion.skeleton.offsets, atol=1e-6)
    np.testing.assert_allclose(back.values, motion.values, atol=1e-6, rtol=0)
    assert back.frame_time == motion.frame_time
    assert len(back.skeleton.end_sites) == len(motion.skeleton.end_sites)
    return back


def test_roundtrip_keeps_every_channel(cmu_dir, tmp_path):
    for path in [cmu_dir / "07_01.bvh", cmu_dir / "daz" / "07_01.bvh", cmu_dir / "09_12.bvh"]:
        _roundtrip(read_bvh(path), tmp_path)


def test_roundtrip_of_unusual_hierarchy_and_precise_values(tmp_path):
    m = parse_bvh(CHAIN_BVH)
    m.values[:] = np.random.default_rng(0).uniform(-180, 180, m.values.shape) * np.pi
    _roundtrip(m, tmp_path)


def test_crlf_and_spaces_parse_like_lf_and_tabs():
    a = parse_bvh(CHAIN_BVH)
    b = parse_bvh(CHAIN_BVH.replace("\t", "    ").replace("\n", "\r\n"))
    np.testing.assert_array_equal(a.values, b.values)
    assert a.skeleton.channels == b.skeleton.channels
    assert a.skeleton.channels[1] == ("Xrotation", "Zposition", "Xposition", "Yposition",
                                      "Zrotation", "Yrotation")


def _line_of(text: str, needle: str) -> int:
    return next(n + 1 for n, line in enumerate(text.splitlines()) if needle in line)


@pytest.mark.parametrize("case", ["truncated", "wrong_count", "bad_number", "unbalanced", "empty",
                                  "bad_channel", "no_motion"])
def test_malformed_files_name_file_and_line(tmp_path, case):
    text = CHAIN_BVH
    rows = text.splitlines()
    if case == "truncated":
        text, line = "\n".join(rows[:-1]) + "\n", len(rows)
    elif case == "wrong_count":
        text, line = text.replace("1 2 3 90 0 0", "1 2 3 90 0"), len(rows)
    elif case == "bad_number":
        text, line = text.replace("1 2 3 90", "1 2 x3 90"), len(rows)
    elif case == "unbalanced":
        text = text.replace("\t\t\t\tOFFSET 0 1 0\n\t\t\t}\n", "\t\t\t\tOFFSET 0 1 0\n")
        line = _line_of(text, "MOTION")  # where the hierarchy ends unclosed
    elif case == "empty":
        text, line = "", 1
    elif case == "bad_channel":
        text, line = text.replace("Yrotation Xrotation Zrotation", "Yrotation Wrotation Zrotation"), \
            _line_of(text, "CHANNELS 3 Yrotation")
    else:
        text, line = text[:text.index("MOTION")], None
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(DualgaitInputError) as err:
        read_bvh(path)
    assert str(err.value).startswith(str(path))
    assert "\n" not in str(err.value)
    if line is not None:
        assert err.value.line == line, str(err.value)


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(DualgaitInputError, match="nope.bvh"):
        read_bvh(tmp_path / "nope.bvh")


def test_writer_output_reads_in_blender_style_layout():
    text = format_bvh(parse_bvh(CHAIN_BVH))
    assert text.startswith("HIERARCHY\nROOT Root\n{")
    assert "\tEnd Site\n" in text and "Frames: 2\nFrame Time: 0.04\n" in text
