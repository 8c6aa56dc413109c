"""The settings' shared range checks (track/checks.py) and the settings classes that use them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from dualgait.track.association import AssociationSettings, MultiPersonTracker
from dualgait.track.checks import check_at_least, check_integers, check_positive, check_share
from dualgait.track.horizon import HorizonSettings
from dualgait.track.imagemotion import MotionViewSettings
from dualgait.track.refine import RefineSettings
from dualgait.track.settings import TrackerSettings
from dualgait.track.viewscan import ViewScanSettings


@dataclass
class _S:
    x: object
    y: object = 1  # every check passes it


@pytest.mark.parametrize("check, args, good, bad", [
    (check_positive, (), [1e-9, 3, np.float32(2.0)], [0.0, -1.0, np.nan, np.inf, "1", True, None]),
    (check_at_least, (0,), [0.0, 5, np.int64(0)], [-1e-9, np.nan, "0", False]),
    (check_at_least, (1,), [1.0, 1], [0.999]),
    (check_share, (), [0.0, 1.0, 0.5], [-0.1, 1.1, np.nan, True]),
    (check_integers, (1,), [1, np.int32(7)], [0, 1.0, True, "2", None]),
])
def test_each_check_names_the_first_setting_out_of_range(check, args, good, bad):
    for value in good:
        check(_S(value), *args, "y", "x")
    for value in bad:
        with pytest.raises(ValueError, match=r"^x must be ") as err:
            check(_S(value), *args, "y", "x")
        assert str(err.value).endswith(f"not {value!r}")


@pytest.mark.parametrize("settings, name, value", [
    (TrackerSettings, "mcmc_steps", True), (TrackerSettings, "gait_memory", 1.5),
    (TrackerSettings, "sigma", np.nan), (HorizonSettings, "min_people", 2.0),
    (HorizonSettings, "focal_factor", 0.5), (MotionViewSettings, "min_frames", 2),
    (RefineSettings, "noise_step", True), (RefineSettings, "min_share", -0.1),
    (ViewScanSettings, "chunk_frames", 0), (AssociationSettings, "min_hits", 2.5),
])
def test_the_settings_classes_refuse_out_of_range_values_by_name(settings, name, value):
    settings().validate()  # the defaults hold
    with pytest.raises(ValueError, match=name):
        settings(**{name: value}).validate()


def test_the_association_validates_when_it_starts():
    with pytest.raises(ValueError, match="min_hits"):
        MultiPersonTracker(10.0, AssociationSettings(min_hits=0))
